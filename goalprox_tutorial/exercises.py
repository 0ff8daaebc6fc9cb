"""Checks for the notebooks' exercises, and their solutions.

Each ``check_*`` prints whether a learner's function is right on fixed random inputs and returns
True or False; it never raises (a function that returns None is "not done yet", one that
crashes is reported), so a notebook with an unfinished exercise still runs from top to bottom.
``solution(name)`` prints a reference solution, for a learner who wants to see one.

    notebook 01: shortest_path_length, one_hot_state
    notebook 02: labels_until_first_goal
    notebook 03: gae
    notebook 03b: discriminator_loss, adversarial_reward
    notebook 04: ranking_loss_within
"""

from __future__ import annotations

import inspect
from typing import Any, Callable

import numpy as np
import torch

from goalprox_tutorial.experts import shortest_distances
from goalprox_tutorial.tasks.navigation import (
    ROOM_CELLS,
    render_states,
    sample_layouts,
    walls_from_doors,
)


def _random_layouts(count: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    doors, agent, goal = sample_layouts(np.full(count, seed), np.arange(count), np.arange(len(ROOM_CELLS)))
    return walls_from_doors(doors), agent, goal


def _cell(cell: np.ndarray) -> tuple[int, int]:
    return int(cell[0]), int(cell[1])


def _report(name: str, wrong: list[str], count: int) -> bool:
    if wrong:
        print(f"✗ {name}: wrong on {len(wrong)} of {count} cases, e.g. {wrong[0]}")
        return False
    print(f"✓ {name}: correct on all {count} cases")
    return True


def check_shortest_path_length(
    learner: Callable[[np.ndarray, tuple[int, int], tuple[int, int]], int | None], count: int = 100
) -> bool:
    """``learner(walls (19, 19) bool, start (row, col), goal (row, col)) -> moves``."""
    walls, agent, goal = _random_layouts(count, seed=12345)
    expected = shortest_distances(walls, goal)[np.arange(count), agent[:, 0], agent[:, 1]]
    wrong = []
    for i in range(count):
        ok, answer = _call("shortest_path_length", learner, walls[i], _cell(agent[i]), _cell(goal[i]))
        if not ok:
            return False
        if answer != expected[i]:
            wrong.append(f"start {_cell(agent[i])}, goal {_cell(goal[i])}: got {answer}, expected {expected[i]}")
    return _report("shortest_path_length", wrong, count)


def check_one_hot_state(
    learner: Callable[[np.ndarray, tuple[int, int], tuple[int, int]], np.ndarray | None], count: int = 20
) -> bool:
    """``learner(walls (19, 19) bool, agent (row, col), goal (row, col)) -> state (19, 19, 4)``."""
    walls, agent, goal = _random_layouts(count, seed=54321)
    expected = render_states(walls, agent, goal)
    wrong = []
    for i in range(count):
        ok, answer = _call("one_hot_state", learner, walls[i], _cell(agent[i]), _cell(goal[i]))
        if not ok:
            return False
        answer = np.asarray(answer)
        if answer.shape != expected[i].shape or not np.array_equal(answer, expected[i]):
            bad = "shape " + str(answer.shape) if answer.shape != expected[i].shape else "values"
            wrong.append(f"agent {_cell(agent[i])}, goal {_cell(goal[i])}: {bad} differ")
    return _report("one_hot_state", wrong, count)


def _call(name: str, learner: Callable[..., Any], *args: Any) -> tuple[bool, Any]:
    """(ok, answer): ok False if the learner's function raised (reported) or is not done (None)."""
    try:
        answer = learner(*args)
    except Exception as error:  # a learner's bug is reported, never raised
        print(f"✗ {name}: raised {type(error).__name__}: {error}")
        return False, None
    if answer is None:
        print(f"… {name}: not done yet (it returned None)")
        return False, None
    return True, answer


def check_labels_until_first_goal(learner: Callable[[np.ndarray, float], np.ndarray | None], count: int = 50) -> bool:
    """``learner(reached (T + 1,) bool, delta) -> labels (T + 1,)``: delta^(k - t) up to the first
    goal state k, 1 after it."""
    rng = np.random.default_rng(2024)
    wrong = []
    for _ in range(count):
        length = int(rng.integers(1, 40))
        reached = np.zeros(length, dtype=bool)
        first = int(rng.integers(length))
        reached[first:] = rng.random(length - first) < 0.5
        reached[first] = True
        delta = float(rng.choice([0.95, 0.9, 0.8]))
        expected = np.where(np.arange(length) <= first, delta ** (first - np.arange(length)), 1.0)
        ok, answer = _call("labels_until_first_goal", learner, reached, delta)
        if not ok:
            return False
        answer = np.asarray(answer, dtype=np.float64)
        if answer.shape != expected.shape or not np.allclose(answer, expected, atol=1e-6):
            wrong.append(f"reached {reached.astype(int).tolist()}, delta {delta}: got {np.round(answer, 4).tolist()}")
    return _report("labels_until_first_goal", wrong, count)


def _gae_case(rng: np.random.Generator) -> dict[str, torch.Tensor]:
    steps, envs = int(rng.integers(3, 20)), int(rng.integers(1, 5))
    terminated = torch.as_tensor(rng.random((steps, envs)) < 0.15)
    truncated = torch.as_tensor(rng.random((steps, envs)) < 0.1) & ~terminated
    return {
        "rewards": torch.as_tensor(rng.normal(size=(steps, envs)), dtype=torch.float32),
        "values": torch.as_tensor(rng.normal(size=(steps, envs)), dtype=torch.float32),
        "next_values": torch.as_tensor(rng.normal(size=(steps, envs)), dtype=torch.float32),
        "terminated": terminated,
        "dones": terminated | truncated,
    }


def check_gae(learner: Callable[..., torch.Tensor | None], count: int = 30) -> bool:
    """``learner(rewards, values, next_values, terminated, dones, gamma, gae_lambda) -> advantages``,
    every array (T, N): generalised advantage estimation that bootstraps at a truncation (from
    V of the true next state) but not at a termination, and never across episodes."""
    from goalprox_tutorial.ppo import compute_gae

    rng = np.random.default_rng(7)
    wrong = []
    for i in range(count):
        case, gamma, lam = _gae_case(rng), 0.99, float(rng.choice([0.95, 0.9, 1.0]))
        expected, _ = compute_gae(*case.values(), gamma, lam)
        ok, answer = _call("gae", learner, *case.values(), gamma, lam)
        if not ok:
            return False
        answer = torch.as_tensor(answer, dtype=torch.float32)
        if answer.shape != expected.shape or not torch.allclose(answer, expected, atol=1e-4):
            where = "shape" if answer.shape != expected.shape else f"max error {(answer - expected).abs().max():.3g}"
            wrong.append(f"case {i} (T={len(expected)}, lambda {lam}): {where}")
    return _report("gae", wrong, count)


def check_discriminator_loss(
    learner: Callable[[torch.Tensor, torch.Tensor], torch.Tensor | None], count: int = 30
) -> bool:
    """``learner(expert_logits (B_e,), agent_logits (B_a,)) -> loss``: binary cross-entropy with
    the expert labelled 1 and the agent 0, each side averaged over its batch, the two summed."""
    from goalprox_tutorial.baselines.discriminators import discriminator_loss

    rng = np.random.default_rng(11)
    wrong = []
    for i in range(count):
        expert = torch.as_tensor(rng.normal(0, 3, int(rng.integers(1, 20))), dtype=torch.float32)
        agent = torch.as_tensor(rng.normal(0, 3, int(rng.integers(1, 20))), dtype=torch.float32)
        expected = discriminator_loss(expert, agent)
        ok, answer = _call("discriminator_loss", learner, expert, agent)
        if not ok:
            return False
        answer = torch.as_tensor(answer, dtype=torch.float32)
        if answer.numel() != 1 or not torch.allclose(answer.reshape(()), expected, atol=1e-4):
            wrong.append(f"case {i}: got {answer.reshape(-1)[:3].tolist()}, expected {expected.item():.4f}")
    return _report("discriminator_loss", wrong, count)


def check_adversarial_reward(learner: Callable[[torch.Tensor], torch.Tensor | None]) -> bool:
    """``learner(d (B,) probabilities D(expert) in (0, 1)) -> rewards (B,)``: log D - log(1 - D)."""
    d = torch.linspace(0.01, 0.99, 99)
    ok, answer = _call("adversarial_reward", learner, d.clone())
    if not ok:
        return False
    answer = torch.as_tensor(answer, dtype=torch.float32)
    expected = torch.log(d) - torch.log1p(-d)
    wrong = []
    if answer.shape != expected.shape:
        wrong.append(f"shape {tuple(answer.shape)}, expected {tuple(expected.shape)}")
    else:
        bad = ~torch.isclose(answer, expected, atol=1e-4)
        wrong += [f"D = {d[i]:.2f}: got {answer[i]:.4f}, expected {expected[i]:.4f}" for i in torch.nonzero(bad)[:, 0]]
    return _report("adversarial_reward", wrong, len(d))


def check_ranking_loss_within(
    learner: Callable[[torch.Tensor, torch.Tensor], torch.Tensor | None], count: int = 30
) -> bool:
    """``learner(earlier (M, B), later (M, B)) -> loss``: Eq. 6's within-demonstration part, the
    cross-entropy of ranking each later state above the earlier one, averaged over pairs and summed
    over the M members."""
    from goalprox_tutorial.proximity import ranking_loss_within

    rng = np.random.default_rng(13)
    wrong = []
    for i in range(count):
        members, batch = int(rng.integers(1, 6)), int(rng.integers(1, 30))
        earlier = torch.as_tensor(rng.normal(0, 2, (members, batch)), dtype=torch.float32)
        later = torch.as_tensor(rng.normal(0, 2, (members, batch)), dtype=torch.float32)
        expected = ranking_loss_within(earlier, later)
        ok, answer = _call("ranking_loss_within", learner, earlier, later)
        if not ok:
            return False
        answer = torch.as_tensor(answer, dtype=torch.float32)
        if answer.numel() != 1 or not torch.allclose(answer.reshape(()), expected, atol=1e-4):
            wrong.append(
                f"case {i} ({members} members): got {answer.reshape(-1)[:3].tolist()}, expected {expected.item():.4f}"
            )
    return _report("ranking_loss_within", wrong, count)


# --- solutions --------------------------------------------------------------------------------


def _shortest_path_length(walls: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> int:
    from collections import deque

    distance = {start: 0}
    queue = deque([start])
    while queue:
        cell = queue.popleft()
        if cell == goal:
            return distance[cell]
        for dr, dc in ((0, 1), (1, 0), (0, -1), (-1, 0)):
            nxt = (cell[0] + dr, cell[1] + dc)
            if not walls[nxt] and nxt not in distance:
                distance[nxt] = distance[cell] + 1
                queue.append(nxt)
    raise ValueError("the goal is not reachable")


def _one_hot_state(walls: np.ndarray, agent: tuple[int, int], goal: tuple[int, int]) -> np.ndarray:
    state = np.zeros((*walls.shape, 4), dtype=np.uint8)
    state[..., 0] = walls
    state[..., 1] = ~walls
    state[agent + (1,)] = state[goal + (1,)] = 0  # the agent's and the goal's cells are not empty
    state[agent + (2,)] = 1
    state[goal + (3,)] = 1
    return state


def _labels_until_first_goal(reached: np.ndarray, delta: float = 0.95) -> np.ndarray:
    first = int(np.argmax(reached))  # the first True
    t = np.arange(len(reached))
    return np.where(t <= first, delta ** (first - t), 1.0)


def _gae(rewards, values, next_values, terminated, dones, gamma, gae_lambda):
    advantages = torch.zeros_like(rewards)
    running = torch.zeros_like(rewards[0])
    for t in reversed(range(len(rewards))):
        # no bootstrap after a termination (the goal: nothing follows); a truncation bootstraps
        delta = rewards[t] + gamma * (~terminated[t]) * next_values[t] - values[t]
        running = delta + gamma * gae_lambda * (~dones[t]) * running  # the sum stops at an episode's end
        advantages[t] = running
    return advantages


def _discriminator_loss(expert_logits: torch.Tensor, agent_logits: torch.Tensor) -> torch.Tensor:
    # -log sigmoid(x) = softplus(-x) and -log(1 - sigmoid(x)) = softplus(x), without overflow
    return torch.nn.functional.softplus(-expert_logits).mean() + torch.nn.functional.softplus(agent_logits).mean()


def _ranking_loss_within(earlier: torch.Tensor, later: torch.Tensor) -> torch.Tensor:
    # -log sigmoid(f(later) - f(earlier)) = softplus(f(earlier) - f(later)); mean over pairs, sum over members
    return torch.nn.functional.softplus(earlier - later).mean(dim=1).sum()


def _adversarial_reward(d: torch.Tensor) -> torch.Tensor:
    return torch.log(d) - torch.log1p(-d)  # the logit of D


SOLUTIONS: dict[str, Callable[..., Any]] = {
    "shortest_path_length": _shortest_path_length,
    "one_hot_state": _one_hot_state,
    "labels_until_first_goal": _labels_until_first_goal,
    "gae": _gae,
    "discriminator_loss": _discriminator_loss,
    "adversarial_reward": _adversarial_reward,
    "ranking_loss_within": _ranking_loss_within,
}
CHECKS: dict[str, Callable[[Callable[..., Any]], bool]] = {
    "shortest_path_length": check_shortest_path_length,
    "one_hot_state": check_one_hot_state,
    "labels_until_first_goal": check_labels_until_first_goal,
    "gae": check_gae,
    "discriminator_loss": check_discriminator_loss,
    "adversarial_reward": check_adversarial_reward,
    "ranking_loss_within": check_ranking_loss_within,
}


def solution(name: str) -> None:
    """Print a reference solution of exercise ``name`` (try it yourself first)."""
    if name not in SOLUTIONS:
        raise ValueError(f"no exercise {name!r}; the exercises are {list(SOLUTIONS)}")
    print(inspect.getsource(SOLUTIONS[name]).replace(f"def _{name}(", f"def {name}(", 1))
