"""The package's shape: no import cycles between its modules, none over ``MAX_MODULE_LINES``
lines, and Algorithm 1 takes a reward source of one's own."""

import ast
import os
import pathlib
import subprocess
import sys

import numpy as np
import torch

from goalprox_tutorial.rollouts import RewardSource, Rollout
from goalprox_tutorial.training import TrainConfig, train

PACKAGE = pathlib.Path(__file__).resolve().parents[1] / "goalprox_tutorial"
MAX_MODULE_LINES = 450  # a module a reader takes in at once; a longer one splits along a seam (issue 52)


def module_name(path: pathlib.Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, set[str]]:
    """module -> the package modules it imports anywhere in its body (function-level too)."""
    modules = {module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, path in modules.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("goalprox_tutorial"):
                for alias in node.names:  # "from pkg import module" is an edge to the module itself
                    target = f"{node.module}.{alias.name}"
                    graph[name].add(target if target in modules else node.module)
            elif isinstance(node, ast.Import):
                graph[name] |= {a.name for a in node.names if a.name in modules}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}  # 1 = on the current path, 2 = done

    def visit(node: str, path: list[str]) -> list[str] | None:
        state[node] = 1
        for nxt in sorted(graph.get(node, ())):
            if nxt == node:
                continue
            if state.get(nxt) == 1:
                return path[path.index(nxt) :] + [nxt]
            if nxt not in state and (cycle := visit(nxt, path + [nxt])):
                return cycle
        state[node] = 2
        return None

    for start in sorted(graph):
        if start not in state and (cycle := visit(start, [start])):
            return cycle
    return None


def test_find_cycle_finds_one():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None


def test_the_package_has_no_import_cycle():
    graph = import_graph()
    assert "goalprox_tutorial.proximity" in graph["goalprox_tutorial.training"]  # the graph is read
    assert find_cycle(graph) is None, f"import cycle: {' -> '.join(find_cycle(graph))}"


def test_no_module_is_over_the_line_limit():
    lengths = {p.relative_to(PACKAGE.parent).as_posix(): len(p.read_text().splitlines()) for p in PACKAGE.rglob("*.py")}
    assert len(lengths) > 40 and lengths["goalprox_tutorial/proximity.py"] > 100  # the modules are read
    over = {name: n for name, n in sorted(lengths.items()) if n > MAX_MODULE_LINES}
    assert not over, f"modules over {MAX_MODULE_LINES} lines (split each along a seam): {over}"


def test_the_method_lives_in_proximity_py():
    from goalprox_tutorial import proximity

    for name in (
        "proximity_labels",
        "offline_loss",
        "online_loss",
        "proximity_rewards",
        "ranking_loss",
        "pretrain_offline",
        "GoalProximityReward",
    ):
        assert getattr(proximity, name).__module__ == "goalprox_tutorial.proximity"


class ConstantStepPenalty(RewardSource):
    """A student's reward source: -1 per step, and a count of the calls Algorithm 1 makes."""

    def __init__(self) -> None:
        self.calls = {"pretrain": 0, "rewards": 0, "update": 0}

    def pretrain(self) -> dict[str, float]:
        self.calls["pretrain"] += 1
        return {}

    def rewards(self, rollout: Rollout) -> tuple[torch.Tensor, dict[str, float]]:
        self.calls["rewards"] += 1
        return -torch.ones(rollout.actions.shape[:2]), {"mine/calls": float(self.calls["rewards"])}

    def update(self, rollout: Rollout) -> dict[str, float]:
        self.calls["update"] += 1
        return {}


def test_train_takes_a_reward_source_of_ones_own():
    source = ConstantStepPenalty()
    config = TrainConfig.for_task(
        "navigation",
        total_steps=3 * 8 * 16,
        num_envs=8,
        num_steps=16,
        eval_interval=1,
        eval_episodes=4,
        torch_threads=1,
        policy={"encoder": "strided"},
    )
    result = train(config, progress=False, reward_source=source)
    assert source.calls == {"pretrain": 1, "rewards": 3, "update": 3}
    assert result.reward_source is source and result.metrics[-1]["mine/calls"] == 3.0
    assert result.metrics[-1]["reward/raw_mean"] == -1.0


def test_every_module_is_reachable_from_the_top():
    import goalprox_tutorial as gp

    for name in gp.SUBMODULES:
        assert getattr(gp, name).__name__ == f"goalprox_tutorial.{name}"
    assert gp.proximity.GoalProximityReward and gp.training.train
    with __import__("pytest").raises(AttributeError, match="no attribute 'nope'"):
        _ = gp.nope


def test_collect_rollout_works_on_a_gymnasium_vector_env():
    import gymnasium as gym
    import pytest
    from gymnasium.vector import AutoresetMode

    from goalprox_tutorial.ppo import ActorCritic
    from goalprox_tutorial.rollouts import collect_rollout

    env = gym.vector.SyncVectorEnv([lambda: gym.make("CartPole-v1")] * 3, autoreset_mode=AutoresetMode.SAME_STEP)
    obs, _ = env.reset(seed=0)
    model = ActorCritic((4,), env.single_action_space)
    rollout, _ = collect_rollout(env, model, obs, 40, with_values=True)
    assert rollout.states.shape == (40, 3, 4) and not rollout.after_goal.any()
    assert len(rollout.final_states) == int(rollout.dones.sum()) > 0  # CartPole episodes end under a random policy
    next_step = gym.vector.SyncVectorEnv([lambda: gym.make("CartPole-v1")] * 2)  # NEXT_STEP: no final observations
    with pytest.raises(ValueError, match="SAME_STEP"):
        collect_rollout(next_step, model, next_step.reset(seed=0)[0], 5)


def imported_mujoco_gl(**env: str) -> str:
    """MUJOCO_GL after ``import goalprox_tutorial`` in a fresh interpreter whose environment lacks
    DISPLAY and MUJOCO_GL, plus ``env``; "<unset>" if the import leaves it unset."""
    environ = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "MUJOCO_GL")} | env
    code = "import goalprox_tutorial, os; print(os.environ.get('MUJOCO_GL', '<unset>'))"
    done = subprocess.run([sys.executable, "-c", code], env=environ, capture_output=True, text=True, check=True)
    return done.stdout.strip()


def test_importing_the_package_picks_a_headless_backend_only_without_a_display_or_a_choice():
    assert imported_mujoco_gl() == "osmesa"
    assert imported_mujoco_gl(MUJOCO_GL="egl") == "egl"  # one's own choice is kept
    assert imported_mujoco_gl(DISPLAY=":0") == "<unset>"  # with a display MuJoCo picks its own


def test_the_demo_browser_leaves_a_static_figure_and_returns_its_sliders(navigation_demos_25, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from goalprox_tutorial import widgets

    shown = []
    monkeypatch.setattr(plt, "show", lambda: shown.append([ax.get_title() for ax in plt.gcf().axes]))
    browser = widgets.demo_browser(navigation_demos_25)
    length = int(navigation_demos_25.lengths[0])
    assert shown[0][0] == f"demo 0, step 0/{length}" and shown[0][-1] == f"demo 0, step {length}/{length}"
    assert [type(w).__name__ for w in browser.children[0].children] == ["IntSlider", "IntSlider"]
    plt.close("all")
    assert len(widgets.demo_browser(navigation_demos_25, static=False).children) == 2


def test_a_filmstrip_title_sits_above_the_frame_titles():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from goalprox_tutorial import plotting

    figure = plotting.plot_filmstrip(np.zeros((3, 10, 20, 3)), ["t = 0", "t = 5", "t = 9"], suptitle="an episode")
    figure.canvas.draw()
    renderer = figure.canvas.get_renderer()
    title_bottom = figure._suptitle.get_window_extent(renderer).y0
    assert figure._suptitle.get_text() == "an episode"
    assert all(ax.title.get_window_extent(renderer).y1 <= title_bottom for ax in figure.axes)
    plt.close(figure)


def test_several_measures_on_one_panel_keep_the_first_label():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from goalprox_tutorial import plotting

    run = [
        {"env_steps": 0, "goal_completion": 0.1, "train_goal_completion": 0.2},
        {"env_steps": 10, "goal_completion": 0.3},
    ]
    ax = plotting.plot_curves({"a": [run]})
    plotting.plot_curves({"b": [run]}, key="train_goal_completion", ax=ax)
    assert ax.get_ylabel() == "goal completion" and len(ax.get_legend().get_texts()) == 2
    assert plotting.plot_curves({"a": [run]}, ylabel="success").get_ylabel() == "success"
    plt.close("all")
