"""The mode a person gets first is tested: every notebook runs in the default load mode (no
``GOALPROX_FAST``, no ``GOALPROX_MODE``), as ``jupyter lab notebooks/`` starts it, beside nbval's run
of the notebooks in the fast mode (``conftest.py`` picks it for nbval). And, cheaply: the committed
runs the notebooks load are runs of today's configuration, and each notebook's full mode builds the
configuration of the committed run it retraces."""

from __future__ import annotations

import ast
import json
import os
from pathlib import Path
from typing import Any

import nbformat
import pytest
from ipykernel.kernelspec import RESOURCES, get_kernel_dict
from jupyter_client.kernelspec import KernelSpec, KernelSpecManager
from jupyter_client.manager import AsyncKernelManager
from nbclient import NotebookClient

from goalprox_tutorial import experiments, training
from goalprox_tutorial.config import TrainConfig, setting_name

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
MODE_VARIABLES = ("GOALPROX_FAST", "GOALPROX_MODE")
CELL_TIMEOUT = 1800  # s; notebook 03's longest cell takes about a minute alone on 2 cores


class _CurrentEnvironment(KernelSpecManager):
    """The kernel of the interpreter running the tests (as nbval's --nbval-current-env), not whatever
    kernel called python3 is registered on the machine."""

    def get_kernel_spec(self, kernel_name: str) -> KernelSpec:
        return KernelSpec(resource_dir=RESOURCES, **get_kernel_dict())


def _outputs(cell: dict[str, Any]) -> str:
    return "".join(output.get("text", "") for output in cell.get("outputs", []) if output["output_type"] == "stream")


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_the_notebook_runs_in_the_default_load_mode(path):
    environment = {name: value for name, value in os.environ.items() if name not in MODE_VARIABLES}
    notebook = nbformat.read(path, as_version=4)
    manager = AsyncKernelManager(kernel_name="current-env", kernel_spec_manager=_CurrentEnvironment())
    client = NotebookClient(
        notebook, km=manager, timeout=CELL_TIMEOUT, resources={"metadata": {"path": str(path.parent)}}
    )
    client.execute(env=environment, cleanup_kc=True)  # a failing cell raises CellExecutionError with its traceback
    first = next(cell for cell in notebook.cells if cell.cell_type == "code")
    assert "mode: load" in _outputs(first), f"{path.name} did not run in the load mode: {_outputs(first)!r}"


# --- the committed runs the notebooks load, and those their full mode retraces ------------------

# (notebook, run directory under data/results) of every training.load_trained in the notebooks
LOADED = [
    ("01b_mujoco_tasks", "fetch_pick/noise1.75/goalprox/seed0"),  # its filmstrip
    ("03_online_training", "navigation/cov0.25/goalprox/seed0"),  # COMMITTED_RUN
    ("03b_baselines", "navigation/cov0.25/gaifo-s/seed0"),  # COMMITTED_GAIFO
    ("04_ablations", "navigation/cov0.25/goalprox/seed0"),  # FIGURE11
    ("04_ablations", "maze2d/cov0.5/goalprox/seed0"),
    ("04_ablations", "fetch_push/noise1.75/goalprox/seed0"),
]
# (notebook, the config its full mode trains, the run directory it retraces, the notebook's name for that directory)
RETRACED = [
    ("03_online_training", "config", "navigation/cov0.25/goalprox/seed0", "COMMITTED_RUN"),
    ("03_online_training", "push_config", "fetch_push/noise1.75/goalprox/seed0", None),
    ("03b_baselines", "gaifo_config", "navigation/cov0.25/gaifo-s/seed0", "COMMITTED_GAIFO"),
]


def _committed(run: str) -> TrainConfig:
    return experiments.config_from_json(json.loads((experiments.RESULTS_ROOT / run / "config.json").read_text()))


def _code_cells(notebook: str) -> list[str]:
    cells = json.loads((ROOT / "notebooks" / f"{notebook}.ipynb").read_text())["cells"]
    return ["".join(cell["source"]) for cell in cells if cell["cell_type"] == "code"]


def _meaning(differences: dict[str, tuple[Any, Any]]) -> dict[str, tuple[Any, Any]]:
    """Differences less the thread count: the machine's, not the run's (the sweeps ran one thread a run,
    the full mode keeps torch's default)."""
    return {name: values for name, values in differences.items() if name != "torch_threads"}


@pytest.mark.parametrize("notebook, run", LOADED, ids=[f"{n}-{r}" for n, r in LOADED])
def test_a_run_a_notebook_loads_is_a_run_of_today_s_configuration(notebook, run):
    """Read back with today's code (``config_from_json``), the run's settings are today's defaults of its
    task, method and setting, at the run's own budget: the migration of old files invents no difference."""
    task, setting, method, seed = run.split("/")
    code = "".join(_code_cells(notebook))
    assert task in code and setting in code, f"{notebook} no longer loads {run}: update LOADED"
    committed = _committed(run)
    knob = {committed.knob: getattr(committed, committed.knob)}
    assert setting_name(committed.knob, getattr(committed, committed.knob)) == setting
    today = TrainConfig.for_task(
        task, method=method, seed=int(seed.removeprefix("seed")), total_steps=committed.total_steps, **knob
    )
    differences = _meaning(experiments.config_differences(committed, today))
    assert differences == {}, f"{run} is not a run of today's configuration: setting -> (committed, today's)"
    final = experiments.read_final(experiments.RESULTS_ROOT / run)
    assert final["env_steps"] == training.budget_steps(committed)  # the budget rule: whole rollouts, no more


def _full_mode_values(notebook: str, names: list[str], monkeypatch) -> dict[str, Any]:
    """The notebook's setup cell run in the full mode, then the first top-level assignment to each of
    ``names`` it lacks (a later cell's config, built before anything trains): the values of ``names``."""
    monkeypatch.delenv("GOALPROX_FAST", raising=False)
    monkeypatch.setenv("GOALPROX_MODE", "full")
    cells = _code_cells(notebook)
    namespace: dict[str, Any] = {}
    exec(compile(cells[0], f"{notebook} setup cell", "exec"), namespace)
    assert namespace["MODE"] == "full"
    for name in names:
        if name in namespace:
            continue
        found = [
            statement
            for cell in cells
            for statement in ast.parse(cell).body
            if isinstance(statement, ast.Assign) and any(getattr(t, "id", None) == name for t in statement.targets)
        ]
        assert found, f"{notebook} assigns no {name}"
        exec(compile(ast.Module([found[0]], type_ignores=[]), f"{notebook}: {name}", "exec"), namespace)
    return {name: namespace[name] for name in names}


@pytest.mark.parametrize("notebook, name, run, run_name", RETRACED, ids=[f"{n}-{c}" for n, c, _, _ in RETRACED])
def test_the_full_mode_builds_the_configuration_of_the_committed_run_it_retraces(
    notebook, name, run, run_name, monkeypatch
):
    values = _full_mode_values(notebook, [name] + ([run_name] if run_name else []), monkeypatch)
    if run_name:
        assert Path(values[run_name]) == experiments.RESULTS_ROOT / run
    differences = _meaning(experiments.config_differences(_committed(run), values[name]))
    assert differences == {}, f"{notebook}'s full mode does not retrace {run}: setting -> (committed, full mode)"


def test_config_differences_names_each_setting_that_differs():
    a = TrainConfig.for_task("navigation")
    b = TrainConfig.for_task("navigation", seed=3, policy={"obs_stats_update": "after_update"})
    assert experiments.config_differences(a, a) == {}
    assert experiments.config_differences(a, b) == {
        "seed": (0, 3),
        "policy.obs_stats_update": ("before_update", "after_update"),
    }
