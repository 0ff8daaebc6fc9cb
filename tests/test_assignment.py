"""The assignment kit (``assignments/goal_proximity/``): its grader passes the reference solution,
fails every check on the unfilled stubs, and names a learner's typical mistake in the checks of
that part only; the student's copy and the solution share the given code verbatim."""

from __future__ import annotations

import ast
import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
KIT = ROOT / "assignments" / "goal_proximity"
STUDENT, SOLUTION = KIT / "student" / "goalprox_homework.py", KIT / "solution" / "goalprox_homework.py"
GIVEN = "# --- given:"


def grade(homework: Path, tmp_path: Path, marks: str = "", timeout: int = 1800) -> dict[str, str | None]:
    """Run the grader on ``homework``: each check's name -> None where it passed, else its message."""
    report = tmp_path / f"{homework.stem}-{len(list(tmp_path.iterdir()))}.xml"
    command = [sys.executable, "-m", "pytest", str(KIT / "grader"), "-n", "0", "-q", "-p", "no:cacheprovider"]
    command += [f"--junitxml={report}", *(["-m", marks] if marks else [])]
    env = {**os.environ, "GOALPROX_HOMEWORK": str(homework)}
    subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout, check=False)
    results = {}
    for case in ET.parse(report).getroot().iter("testcase"):
        problem = case.find("failure") if case.find("failure") is not None else case.find("error")
        assert case.find("skipped") is None, f"{case.get('name')} was skipped"
        results[case.get("name")] = None if problem is None else problem.get("message", "")
    return results


def test_the_grader_passes_the_solution(tmp_path: Path) -> None:
    results = grade(SOLUTION, tmp_path, marks="not fast_target")  # the fast-mode run: the slow test below
    assert len(results) >= 20 and not {name: m for name, m in results.items() if m is not None}


def test_the_grader_fails_every_check_on_the_stubs(tmp_path: Path) -> None:
    results = grade(STUDENT, tmp_path)  # the fast-mode run fails at once too: the labels raise
    passed = [name for name, message in results.items() if message is None]
    assert len(results) >= 20 and not passed, f"the unfilled stubs pass {passed}"
    parts = {name.split("[")[0] for name in results}
    assert {"test_part1a_labels_are_delta_to_the_steps_left", "test_part2a_eq5_reward"} <= parts
    assert "test_part3_fast_mode_reaches_the_target" in parts
    assert all("NotImplementedError" in message or "not written yet" in message for message in results.values())


# (what the learner wrote in place of a line of the solution, the checks it must fail, their message)
MISTAKES = {
    "labels counted from the start": (
        "    steps_to_goal = length - np.arange(length + 1)  # T - t",
        "    steps_to_goal = np.arange(length + 1)",
        ("test_part1a",),
        "counts the steps from the start",
    ),
    "Eq. 1 averaged over the members": (
        "    return ((predictions - labels) ** 2).mean(dim=1).sum()  # mean over states, sum over members",
        "    return ((predictions - labels) ** 2).mean()",
        ("test_part1b", "test_part2b"),  # the solution's Eq. 2 builds on its Eq. 1
        "averages over the members",
    ),
    "Eq. 5 without the clip": (
        "    return mean_next.clamp(0, 1) - mean_now.clamp(0, 1) - uncertainty_coef * uncertainty",
        "    return mean_next - mean_now - uncertainty_coef * uncertainty",
        ("test_part2a",),
        "not clipped",
    ),
    "Eq. 2 with the agent's term detached": (
        "    return offline_loss(expert_predictions, expert_labels) + (agent_predictions**2).mean(dim=1).sum()",
        "    return offline_loss(expert_predictions, expert_labels) + (agent_predictions.detach() ** 2).mean(1).sum()",
        ("test_part2b_eq2_gradient_flows",),
        "no gradient reaches the agent predictions",
    ),
    "Eq. 2 delegated to the package": (
        "    return offline_loss(expert_predictions, expert_labels) + (agent_predictions**2).mean(dim=1).sum()",
        "    from goalprox_tutorial import proximity\n\n"
        "    return proximity.online_loss(expert_predictions, expert_labels, agent_predictions)",
        ("test_written_not_delegated_to_the_package[online_loss]",),
        "calls the package's goal proximity code",
    ),
}


@pytest.mark.parametrize("mistake", MISTAKES)
def test_the_grader_names_a_mistake_in_its_part_only(mistake: str, tmp_path: Path) -> None:
    line, wrong, failing, message = MISTAKES[mistake]
    source = SOLUTION.read_text()
    assert source.count(line + "\n") == 1, f"the solution no longer has the line {line!r}"
    homework = tmp_path / "goalprox_homework.py"
    homework.write_text(source.replace(line + "\n", wrong + "\n"))
    results = grade(homework, tmp_path, marks="not algorithm1")
    failed = {name: m for name, m in results.items() if m is not None}
    assert failed, f"{mistake}: every check passed"
    assert all(name.startswith(failing) for name in failed), f"{mistake} fails checks of other parts: {sorted(failed)}"
    assert any(message in m for m in failed.values()), f"no check says {message!r}: {json.dumps(failed, indent=1)}"


def test_the_student_copy_and_the_solution_share_the_given_code() -> None:
    student, solution = STUDENT.read_text(), SOLUTION.read_text()
    assert student.count(GIVEN) == solution.count(GIVEN) == 1
    assert student[student.index(GIVEN) :] == solution[solution.index(GIVEN) :]
    imports = [text[text.index("from __future__") : text.index("# --- Part 1")] for text in (student, solution)]
    assert imports[0] == imports[1]
    assert student.count("raise NotImplementedError") == 4 and "NotImplementedError" not in solution


def test_the_student_copy_holds_only_the_handout() -> None:
    assert sorted(p.name for p in (KIT / "student").iterdir() if p.name != "__pycache__") == [
        "goalprox_homework.py",
        "homework.ipynb",
    ]
    notebook = json.loads((KIT / "student" / "homework.ipynb").read_text())
    code = [cell for cell in notebook["cells"] if cell["cell_type"] == "code"]
    assert code and all(not cell["outputs"] and cell["execution_count"] is None for cell in code)
    for cell in code:  # every code cell is Python (IPython's % lines aside)
        compile("".join(line for line in cell["source"] if not line.startswith("%")), "cell", "exec")


@pytest.mark.slow  # the fast-mode run, minutes (CI runs it; pytest -m 'not slow' skips it)
def test_the_solution_reaches_the_fast_mode_target(tmp_path: Path) -> None:
    results = grade(SOLUTION, tmp_path, marks="fast_target", timeout=3600)
    assert results == {"test_part3_fast_mode_reaches_the_target": None}, results


def _grader_constants() -> dict[str, object]:
    """The grader's module-level constants (read, not imported: its markers live in its conftest)."""
    tree = ast.parse((KIT / "grader" / "test_homework.py").read_text())
    return {
        node.targets[0].id: ast.literal_eval(node.value)
        for node in tree.body
        if isinstance(node, ast.Assign)
        and isinstance(node.targets[0], ast.Name)
        and node.targets[0].id.isupper()
        and isinstance(node.value, ast.Constant)
    }


def _module(path: Path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_handout_states_the_grader_s_budget_and_target() -> None:
    grader, solution = _grader_constants(), _module(SOLUTION)
    budget, target = grader["BUDGET"], grader["FAST_TARGET"]
    assert solution.HOMEWORK_STEPS == budget and solution.homework_config().total_steps == budget
    notebook = json.loads((KIT / "student" / "homework.ipynb").read_text())
    text = "".join("".join(cell["source"]) for cell in notebook["cells"])
    assert f"at least {target:.2f}" in text and f"{budget:,} environment steps" in text
    assert f"TARGET = {target}  # the grader's" in text


def test_the_solution_is_the_package_s_method() -> None:
    from helpers import TINY

    from goalprox_tutorial.training import GoalProximityReward, TrainConfig, load_training_demos, train

    config = TrainConfig.for_task("navigation", **{**TINY, "total_steps": 3 * 8 * 16})
    ours = train(config, progress=False, reward_source=_module(SOLUTION).HomeworkReward.for_config(config)).metrics
    with torch.random.fork_rng():  # as HomeworkReward.for_config builds its ensemble
        torch.manual_seed(config.seed)
        package = GoalProximityReward(
            load_training_demos(config), config.proximity, torch.Generator().manual_seed(config.seed), config.max_steps
        )
    theirs = train(config, progress=False, reward_source=package).metrics
    timeless = [[{k: v for k, v in row.items() if "time" not in k} for row in run] for run in (ours, theirs)]
    assert timeless[0] == timeless[1]


def test_the_committed_runs_leave_the_target_a_margin() -> None:
    """The kit's README: at the grader's budget every seed of the committed full runs is well above
    the target, and before learning (the first 122,880 steps) every one well below."""
    from goalprox_tutorial import experiments

    grader = _grader_constants()
    budget, target = grader["BUDGET"], grader["FAST_TARGET"]
    runs = experiments.finished_runs("navigation", "cov0.25", "goalprox")
    assert len(runs) >= 6
    for run in runs:
        curve = experiments.read_metrics(run)
        late = [r["goal_completion"] for r in curve if budget - 3 * 40_960 < r["env_steps"] <= budget]
        early = [r["goal_completion"] for r in curve if r["env_steps"] <= 122_880]
        assert len(late) == 3 and max(late) >= target + 0.1, (run.name, late)
        assert max(early) <= target - 0.05, (run.name, early)


@pytest.mark.slow  # a notebook run of a minute or two (CI runs it)
def test_the_handout_notebook_runs_on_the_solution(tmp_path: Path) -> None:
    import nbformat
    from ipykernel.kernelspec import RESOURCES, get_kernel_dict
    from jupyter_client.kernelspec import KernelSpec, KernelSpecManager
    from jupyter_client.manager import AsyncKernelManager
    from nbclient import NotebookClient

    class CurrentEnvironment(KernelSpecManager):  # the interpreter running the tests, as nbval's
        def get_kernel_spec(self, kernel_name: str) -> KernelSpec:
            return KernelSpec(resource_dir=RESOURCES, **get_kernel_dict())

    shutil.copy(KIT / "student" / "homework.ipynb", tmp_path)
    budget = "HOMEWORK_STEPS = 409_600"
    source = SOLUTION.read_text()
    assert source.count(budget) == 1
    (tmp_path / "goalprox_homework.py").write_text(source.replace(budget, "HOMEWORK_STEPS = 2 * 4096"))  # 2 rollouts
    notebook = nbformat.read(tmp_path / "homework.ipynb", as_version=4)
    manager = AsyncKernelManager(kernel_name="current-env", kernel_spec_manager=CurrentEnvironment())
    client = NotebookClient(notebook, km=manager, timeout=1800, resources={"metadata": {"path": str(tmp_path)}})
    client.execute(env={**os.environ, "MPLBACKEND": "Agg"}, cleanup_kc=True)
    printed = "".join(
        output.get("text", "") for cell in notebook.cells if cell.cell_type == "code" for output in cell.outputs
    )
    assert "[0.25 0.5  1.  ]" in printed and "Eq. 1: 0.1250" in printed and "0.698" in printed
    gap = float(re.search(r"the return minus the telescoped sum, at most (\S+)", printed).group(1))
    assert gap < 1e-4
    assert (tmp_path / "part3_curve.png").is_file()
