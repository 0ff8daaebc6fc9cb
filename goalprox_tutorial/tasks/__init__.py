"""Tasks: environments, their state layout and their generalisation knob; nothing about learning.

``make_env(name, num_envs=..., ...)`` builds the batched environment of a task,
``make_single_env(name, ...)`` one ``gymnasium.Env``. ``TASKS`` lists what is registered.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import gymnasium as gym
from gymnasium.vector import VectorEnv

from goalprox_tutorial.tasks import navigation


@dataclass(frozen=True)
class TaskSpec:
    """What the rest of the package needs to know about a task."""

    name: str
    state_shape: tuple[int, ...]
    num_actions: int  # discrete action count
    default_max_steps: int
    make_vec: Callable[..., VectorEnv]
    make_single: Callable[..., gym.Env]


TASKS: dict[str, TaskSpec] = {
    "navigation": TaskSpec(
        name="navigation",
        state_shape=navigation.STATE_SHAPE,
        num_actions=navigation.NUM_ACTIONS,
        default_max_steps=navigation.DEFAULT_MAX_STEPS,
        make_vec=navigation.NavigationVecEnv,
        make_single=navigation.NavigationEnv,
    ),
}


def get_task(name: str) -> TaskSpec:
    """The ``TaskSpec`` of ``name``; a clear error for an unknown task."""
    try:
        return TASKS[name]
    except KeyError:
        raise ValueError(f"unknown task {name!r}; expected one of {sorted(TASKS)}") from None


def make_env(name: str, num_envs: int = 1, seed: int | None = None, **params: Any) -> VectorEnv:
    """A batched environment of task ``name`` with ``num_envs`` copies.

    ``params`` are the task's own (NAVIGATION: ``coverage``, ``max_steps``). With ``seed`` the
    copies are seeded ``seed, seed + 1, ...`` and already reset.
    """
    return get_task(name).make_vec(num_envs=num_envs, seed=seed, **params)


def make_single_env(name: str, **params: Any) -> gym.Env:
    """One ``gymnasium.Env`` of task ``name`` (for ``check_env``, rendering, stepping by hand)."""
    return get_task(name).make_single(**params)
