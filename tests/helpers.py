"""Shared checks for the tests (plain functions, independent of the package's own helpers)."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from collections import deque
from pathlib import Path

import numpy as np

REPO_ROOT = Path(__file__).resolve().parents[1]
DEMOS_ROOT = REPO_ROOT / "data" / "demos"
COMMITTED_COVERAGES = (1.0, 0.75, 0.5, 0.25)

WALL, EMPTY, AGENT, GOAL = range(4)
# (row, col) deltas of actions 0 right, 1 down, 2 left, 3 up, written out here on purpose
DELTAS = {0: (0, 1), 1: (1, 0), 2: (0, -1), 3: (-1, 0)}


def regenerate_demos(reference: Path, out: Path, timeout: int = 300) -> str:
    """Run the command recorded in ``reference``'s metadata.json with ``--out out``; returns its stdout."""
    command = json.loads((reference / "metadata.json").read_text())["command"]
    done = subprocess.run(
        [sys.executable, *command.split()[1:], "--out", str(out)],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert done.returncode == 0, done.stderr
    return done.stdout


def committed_dir(coverage: float) -> Path:
    return DEMOS_ROOT / f"navigation_cov{coverage}"


def single_cell(plane: np.ndarray) -> tuple[int, int]:
    """(row, col) of the one set cell of a 2-D plane; fails unless exactly one is set."""
    rows, cols = np.nonzero(plane)
    assert len(rows) == 1, f"expected exactly one set cell, found {len(rows)}"
    return int(rows[0]), int(cols[0])


def check_states(states: np.ndarray, agent_on_goal: np.ndarray | None = None) -> np.ndarray:
    """Assert the one-hot layout of states (N, 19, 19, 4); return whether each has agent on goal.

    Every state has exactly one agent cell and one goal cell, channels are 0/1 and sum to 1 in
    every cell, except the cell where the agent stands on its goal (agent and goal both set, sum
    2). Where ``agent_on_goal`` (N,) bool is given, the agent must be on its goal exactly there.
    """
    states = np.asarray(states)
    assert states.ndim == 4 and states.shape[1:] == (19, 19, 4), states.shape
    assert states.dtype == np.uint8
    assert np.isin(states, (0, 1)).all()
    agent_count = states[..., AGENT].sum(axis=(1, 2))
    goal_count = states[..., GOAL].sum(axis=(1, 2))
    assert (agent_count == 1).all(), f"agent counts {np.unique(agent_count)}"
    assert (goal_count == 1).all(), f"goal counts {np.unique(goal_count)}"
    both = (states[..., AGENT] == 1) & (states[..., GOAL] == 1)  # (N, 19, 19)
    on_goal = both.any(axis=(1, 2))
    sums = states.sum(axis=-1)
    expected = np.where(both, 2, 1)
    assert (sums == expected).all(), "a cell's channels do not sum to 1 (2 only for agent on goal)"
    # the agent and the goal are never on a wall
    assert not (states[..., WALL] & (states[..., AGENT] | states[..., GOAL])).any()
    if agent_on_goal is not None:
        np.testing.assert_array_equal(on_goal, np.asarray(agent_on_goal, dtype=bool))
    return on_goal


def python_bfs(walls: np.ndarray, goal: tuple[int, int]) -> np.ndarray:
    """Plain-Python BFS distances to ``goal`` on one wall map (H, W); -1 for walls/unreachable."""
    height, width = walls.shape
    dist = [[-1] * width for _ in range(height)]
    goal = (int(goal[0]), int(goal[1]))
    dist[goal[0]][goal[1]] = 0
    queue = deque([goal])
    while queue:
        r, c = queue.popleft()
        for dr, dc in DELTAS.values():
            nr, nc = r + dr, c + dc
            if 0 <= nr < height and 0 <= nc < width and not walls[nr][nc] and dist[nr][nc] == -1:
                dist[nr][nc] = dist[r][c] + 1
                queue.append((nr, nc))
    return np.array(dist, dtype=np.int64)


def overriding(base: dict, **overrides) -> dict:
    """``TrainConfig.for_task`` keyword arguments: ``base`` with ``overrides``, where a section's
    dict (``proximity={"lr": 1e-4}``) is merged over ``base``'s and a run field replaces it."""
    merged = dict(base)
    for name, value in overrides.items():
        merged[name] = {**base[name], **value} if isinstance(value, dict) and name in base else value
    return merged


# CLI flags that give every network of a run the small strided encoder (fast tests)
STRIDED_FLAGS = [
    "--policy-encoder",
    "strided",
    "--proximity-encoder",
    "strided",
    "--discriminator-encoder",
    "strided",
    "--bco-inverse-encoder",
    "strided",
]


# the tiny NAVIGATION run of the training tests (sections as dicts; ``tiny_config`` merges overrides)
TINY = dict(
    num_envs=8,
    num_steps=16,
    eval_interval=1,
    eval_episodes=8,
    torch_threads=1,
    policy={"encoder": "strided"},
    proximity={"encoder": "strided", "pretrain_epochs": 1},
)


def tiny_config(base: dict, **overrides):
    """The NAVIGATION ``TrainConfig`` of ``base`` (e.g. ``TINY``) with ``overrides`` (see ``overriding``)."""
    from goalprox_tutorial.config import TrainConfig

    return TrainConfig.for_task("navigation", **overriding(base, **overrides))


def load_recipe(name: str):
    """The module ``recipes/<name>.py``, imported from its file (the recipes are scripts, not a package)."""
    spec = importlib.util.spec_from_file_location(name, REPO_ROOT / "recipes" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def numbered_rollout(dones, success=None, states=None):
    """A rollout of numbered states (T, N, 1): state (t, n) = 100 n + t, final states 1000 + 100 n + t.
    ``success`` (T, N) marks the ends that reached the goal (terminated); the other ends time out. By
    default every end reached its goal."""
    import torch

    from goalprox_tutorial.rollouts import Rollout

    dones = torch.as_tensor(dones)
    success = dones if success is None else torch.as_tensor(success)
    steps, envs = dones.shape
    if states is None:
        states = (100 * torch.arange(envs)[None, :] + torch.arange(steps)[:, None]).float()[..., None]
    index = torch.nonzero(dones)
    return Rollout(
        states=states,
        actions=torch.zeros(steps, envs),
        log_probs=torch.zeros(steps, envs),
        terminated=dones & success,
        truncated=dones & ~success,
        final_states=(1000 + 100 * index[:, 1] + index[:, 0]).float()[:, None],
        final_index=index,
        last_states=states[-1],
        after_goal=torch.zeros_like(dones),
        success=success,
    )
