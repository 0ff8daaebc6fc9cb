"""The grader's checks of the goal-proximity homework; not in the student's copy.

    GOALPROX_HOMEWORK=path/to/goalprox_homework.py pytest assignments/goal_proximity/grader -n 0

Parts 1-2: each function against the package's (``goalprox_tutorial.proximity``) on fixed random
inputs, its value and (the losses) its gradient, and written rather than delegated to the package.
Part 3 (marker ``algorithm1``): the homework's reward source in a short run of Algorithm 1, then
(marker ``fast_target``, minutes) a run of ``BUDGET`` steps with the fast mode's settings on
NAVIGATION 25% that must reach ``FAST_TARGET``. A failed check says what differs, and names the
likely mistake where it is a common one.
"""

from __future__ import annotations

import time
import types
from typing import Any, Callable

import numpy as np
import pytest
import torch

from goalprox_tutorial import proximity
from goalprox_tutorial.training import TrainConfig, train

# Part 3's run: the fast mode's settings for 100 rollouts (the homework's HOMEWORK_STEPS), and the
# goal completion it must reach (100 fixed evaluation episodes, the best of the last 3 evaluations).
# Chosen from measurements, with margin on both sides (the kit's README.md): the solution's run and
# the committed full runs' six seeds at these steps lie well above it, the untrained policy well below.
BUDGET = 409_600
FAST_TARGET = 0.15

# A short run of Algorithm 1 on NAVIGATION 25% (3 rollouts of 8 x 16 steps, seconds).
TINY: dict[str, Any] = dict(
    total_steps=3 * 8 * 16,
    num_envs=8,
    num_steps=16,
    eval_interval=1,
    eval_episodes=8,
    policy={"encoder": "strided"},
    proximity={"encoder": "strided", "pretrain_epochs": 1},
)

FUNCTIONS = ("proximity_labels", "offline_loss", "proximity_reward", "online_loss")


def _generator(seed: int) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def _close(a: Any, b: torch.Tensor) -> bool:
    a = torch.as_tensor(a, dtype=b.dtype)
    return a.shape == b.shape and torch.allclose(a, b, rtol=1e-5, atol=1e-6)


def _tensor_result(name: str, value: Any) -> torch.Tensor:
    assert isinstance(value, torch.Tensor), f"{name} returned {type(value).__name__}, expected a torch.Tensor"
    return value


def _explain(value: torch.Tensor, expected: torch.Tensor, mistakes: dict[str, torch.Tensor], what: str) -> str:
    """What differs: the shapes, or the values, and the common mistake ``value`` equals, if any."""
    if value.shape != expected.shape:
        return f"{what}: shape {tuple(value.shape)}, expected {tuple(expected.shape)}"
    for mistake, wrong in mistakes.items():
        if _close(value, wrong):
            return f"{what}: {mistake}"
    return f"{what}: got {value.flatten()[:4].tolist()}, expected {expected.flatten()[:4].tolist()}"


# --- Part 1: labels and Eq. 1 --------------------------------------------------------------------


@pytest.mark.parametrize("delta", [0.5, 0.8, 0.95, 1.0])
def test_part1a_labels_are_delta_to_the_steps_left(homework: types.ModuleType, delta: float) -> None:
    for length in (0, 1, 2, 7, 30, 49):
        expected = torch.as_tensor(proximity.proximity_labels(length, delta))
        labels = torch.as_tensor(np.asarray(homework.proximity_labels(length, delta), dtype=np.float32))
        steps = torch.arange(length + 1, dtype=torch.float32)
        mistakes = {
            "counts the steps from the start, delta ** t, not to the goal, delta ** (T - t)": delta**steps,
            "labels T states, not T + 1 (s_0 .. s_T)": expected[1:],
        }
        assert _close(labels, expected), _explain(labels, expected, mistakes, f"length {length}, delta {delta}")


def _offline_inputs(members: int, batch: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    generator = _generator(seed)
    predictions = torch.randn(members, batch, generator=generator) * 0.7 + 0.5
    return predictions, torch.rand(batch, generator=generator)


OFFLINE_SHAPES = [(5, 32), (1, 7), (3, 1)]  # (M members, B states)


@pytest.mark.parametrize("members, batch", OFFLINE_SHAPES)
def test_part1b_eq1_offline_loss(homework: types.ModuleType, members: int, batch: int) -> None:
    predictions, labels = _offline_inputs(members, batch, seed=10 * members + batch)
    value = _tensor_result("offline_loss", homework.offline_loss(predictions, labels))
    expected = proximity.offline_loss(predictions, labels)
    mistakes = {
        "averages over the members; Eq. 1 sums the members' losses": ((predictions - labels) ** 2).mean(),
        "sums over the states; Eq. 1 takes the mean over them": ((predictions - labels) ** 2).sum(),
    }
    assert _close(value, expected), _explain(value, expected, mistakes, f"M = {members}, B = {batch}")


def _gradient(fn: Callable[..., torch.Tensor], *inputs: torch.Tensor) -> list[torch.Tensor | None]:
    leaves = [x.clone().requires_grad_(True) for x in inputs]
    loss = fn(*leaves)
    if not isinstance(loss, torch.Tensor) or not loss.requires_grad:
        return [None] * len(leaves)
    loss.backward()
    return [leaf.grad for leaf in leaves]


def test_part1b_eq1_gradient_flows(homework: types.ModuleType) -> None:
    predictions, labels = _offline_inputs(5, 32, seed=1)
    got = _gradient(lambda p: homework.offline_loss(p, labels), predictions)[0]
    expected = _gradient(lambda p: proximity.offline_loss(p, labels), predictions)[0]
    assert got is not None, "no gradient reaches the predictions (.item(), .detach() or numpy inside offline_loss?)"
    assert _close(got, expected), "the gradient of offline_loss differs from Eq. 1's"


# --- Part 2: Eq. 5 and Eq. 2 ---------------------------------------------------------------------


REWARD_CASES = [((5, 16, 8), 0.01), ((5, 16, 8), 0.5), ((3, 10), 0.0), ((1, 4, 2), 0.01)]  # (M, ...), lambda


@pytest.mark.parametrize("shape, coef", REWARD_CASES, ids=[f"{s}-lambda{c}" for s, c in REWARD_CASES])
def test_part2a_eq5_reward(homework: types.ModuleType, shape: tuple[int, ...], coef: float) -> None:
    generator = _generator(sum(shape))
    now, following = (torch.rand(shape, generator=generator) * 2 - 0.5 for _ in range(2))  # in [-0.5, 1.5]
    value = _tensor_result("proximity_reward", homework.proximity_reward(now, following, coef))
    stats_now, stats_next = proximity.ensemble_stats(now), proximity.ensemble_stats(following)
    expected = proximity.proximity_rewards(stats_now.mean, stats_next.mean, stats_next.std, coef)
    mean_now, mean_next = now.mean(0), following.mean(0)
    mistakes = {
        "the means are not clipped to [0, 1]": proximity.proximity_rewards(
            mean_now, mean_next, stats_next.std, coef, clip=False
        ),
        "the penalty is U(s), not U(s')": proximity.proximity_rewards(mean_now, mean_next, stats_now.std, coef),
        "the difference is clipped, not each mean": (mean_next - mean_now).clamp(0, 1) - coef * stats_next.std,
    }
    if shape[0] > 1:  # the sample std of one member is undefined
        unbiased = following.std(0, unbiased=True)
        mistakes["U divides by M - 1; the paper's is the population std (by M)"] = proximity.proximity_rewards(
            mean_now, mean_next, unbiased, coef
        )
    assert _close(value, expected), _explain(value, expected, mistakes, f"predictions {shape}, lambda {coef}")


def _online_inputs(members: int, expert: int, agent: int, seed: int) -> tuple[torch.Tensor, ...]:
    generator = _generator(seed)
    return (
        torch.randn(members, expert, generator=generator) * 0.7 + 0.5,
        torch.rand(expert, generator=generator),
        torch.randn(members, agent, generator=generator) * 0.7 + 0.3,
    )


ONLINE_SHAPES = [(5, 32, 32), (5, 32, 17), (2, 1, 9)]  # (M, B_e, B_a)


@pytest.mark.parametrize("members, expert, agent", ONLINE_SHAPES)
def test_part2b_eq2_online_loss(homework: types.ModuleType, members: int, expert: int, agent: int) -> None:
    expert_pred, labels, agent_pred = _online_inputs(members, expert, agent, seed=members + expert + agent)
    value = _tensor_result("online_loss", homework.online_loss(expert_pred, labels, agent_pred))
    expected = proximity.online_loss(expert_pred, labels, agent_pred)
    offline = proximity.offline_loss(expert_pred, labels)
    mistakes = {
        "has no agent term: Eq. 2 also regresses the agent's states to 0": offline,
        "regresses the agent's states to 1, not 0": offline + ((agent_pred - 1) ** 2).mean(1).sum(),
        "averages over the members; Eq. 2 sums them": expected / members,
    }
    what = f"M = {members}, B_e = {expert}, B_a = {agent}"
    assert _close(value, expected), _explain(value, expected, mistakes, what)


def test_part2b_eq2_gradient_flows(homework: types.ModuleType) -> None:
    expert_pred, labels, agent_pred = _online_inputs(5, 32, 17, seed=2)
    got = _gradient(lambda e, a: homework.online_loss(e, labels, a), expert_pred, agent_pred)
    expected = _gradient(lambda e, a: proximity.online_loss(e, labels, a), expert_pred, agent_pred)
    for side, g, e in zip(("expert", "agent"), got, expected):
        assert g is not None, f"no gradient reaches the {side} predictions (.item(), .detach() or numpy inside?)"
        assert _close(g, e), f"the gradient of online_loss on the {side} predictions differs from Eq. 2's"


# --- written, not delegated ----------------------------------------------------------------------


def package_references(fn: Callable[..., Any]) -> list[str]:
    """The names through which ``fn`` (its body, nested functions included) reaches the package:
    a ``goalprox_tutorial`` module or a function of ``goalprox_tutorial.proximity``; ``fn`` itself
    if it is one."""
    if getattr(fn, "__module__", "").startswith("goalprox_tutorial"):
        return [f"{fn.__module__}.{fn.__name__}"]
    code_objects, names = [fn.__code__], set()
    while code_objects:
        code = code_objects.pop()
        names |= set(code.co_names)
        code_objects += [c for c in code.co_consts if isinstance(c, types.CodeType)]
    found = []
    for name in sorted(names):
        value = fn.__globals__.get(name)
        if name.startswith("goalprox_tutorial"):  # imported inside the function
            found.append(name)
        elif isinstance(value, types.ModuleType):
            if value.__name__.startswith("goalprox_tutorial"):
                found.append(name)
        elif callable(value) and not isinstance(value, type):
            if getattr(value, "__module__", None) == "goalprox_tutorial.proximity":
                found.append(name)
    return found


SAMPLE_ARGUMENTS: dict[str, tuple[Any, ...]] = {
    "proximity_labels": (3, 0.9),
    "offline_loss": _offline_inputs(2, 3, seed=0),
    "proximity_reward": (*_offline_inputs(2, 3, seed=0)[:1], _offline_inputs(2, 3, seed=1)[0], 0.01),
    "online_loss": _online_inputs(2, 3, 4, seed=0),
}


@pytest.mark.parametrize("name", FUNCTIONS)
def test_written_not_delegated_to_the_package(homework: types.ModuleType, name: str) -> None:
    try:
        getattr(homework, name)(*SAMPLE_ARGUMENTS[name])
    except NotImplementedError:
        pytest.fail(f"{name} is not written yet (it raises NotImplementedError)", pytrace=False)
    used = package_references(getattr(homework, name))
    assert not used, f"{name} calls the package's goal proximity code ({', '.join(used)}): write it out"


# --- Part 3: Algorithm 1 with the homework's reward source ---------------------------------------


@pytest.mark.algorithm1
def test_part3_the_reward_source_runs_on_your_functions(
    homework: types.ModuleType, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls = dict.fromkeys(FUNCTIONS, 0)

    def counted(name: str) -> Callable[..., Any]:
        original = getattr(homework, name)

        def call(*args: Any, **kwargs: Any) -> Any:
            calls[name] += 1
            return original(*args, **kwargs)

        return call

    for name in FUNCTIONS:
        monkeypatch.setattr(homework, name, counted(name))
    config = TrainConfig.for_task("navigation", **TINY)
    result = train(config, progress=False, reward_source=homework.HomeworkReward.for_config(config))
    assert all(calls.values()), f"Algorithm 1 never called {[n for n, c in calls.items() if not c]}"
    last = result.metrics[-1]
    for log in ("proximity/pretrain_loss", "reward/raw_mean", "proximity/loss"):
        value = next((row[log] for row in result.metrics if log in row), None)
        assert value is not None and np.isfinite(value), f"{log} is {value}"
    assert last["env_steps"] == 3 * 8 * 16


@pytest.mark.algorithm1
@pytest.mark.fast_target
def test_part3_fast_mode_reaches_the_target(homework: types.ModuleType) -> None:
    config = TrainConfig.for_task("navigation", fast=True, total_steps=BUDGET)  # the grader's own, not the homework's
    start = time.perf_counter()
    result = train(config, progress=False, reward_source=homework.HomeworkReward.for_config(config))
    minutes = (time.perf_counter() - start) / 60
    curve = [row["goal_completion"] for row in result.metrics]
    best_late = max(curve[-3:])
    print(f"Part 3's run: goal completion {curve[0]:.3f} -> {best_late:.3f} (best of the last 3) in {minutes:.1f} min")
    assert best_late >= FAST_TARGET, (
        f"goal completion {best_late:.3f} after {result.metrics[-1]['env_steps']:,} steps, below the target "
        f"{FAST_TARGET} (untrained: {curve[0]:.3f}; the curve: {[round(c, 3) for c in curve]})"
    )
