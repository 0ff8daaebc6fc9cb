"""Tasks: environments, their state layout and their generalisation knob; nothing about learning.

``make_env(name, num_envs=..., ...)`` builds the batched environment of a task,
``make_single_env(name, ...)`` one ``gymnasium.Env``. Tasks: ``navigation``, ``maze2d``,
``fetch_push``, ``fetch_pick``, ``ant_reach``, ``hand_rotate``. ``TASKS`` lists what is registered.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any, Callable

import gymnasium as gym
import numpy as np
from gymnasium.vector import VectorEnv


def _drop_adroit_notice() -> None:
    """gymnasium-robotics prints a notice about its Adroit tasks' rewards (tasks not used here) to
    stderr when it is first imported, in every notebook that touches a MuJoCo task. Drop that notice,
    and only that one, before any task imports gymnasium-robotics."""
    try:
        from farama_notifications import notifications
    except ImportError:  # no notices to drop
        return
    by_version = notifications.get("gymnasium_robotics", {})
    for version in [v for v, text in by_version.items() if "Adroit" in text]:
        del by_version[version]


_drop_adroit_notice()

from goalprox_tutorial.tasks import ant, fetch, hand, maze2d, navigation  # noqa: E402


@dataclass(frozen=True)
class TaskSpec:
    """What the rest of the package needs to know about a task.

    ``state_layout`` names the entries of the state's last axis (NAVIGATION: the one-hot channels
    of every cell; vector tasks: every index); it is stored in demonstration metadata.
    ``action_space`` is one copy's; ``knob`` the generalisation setting ("coverage" or "noise"),
    ``settings`` the paper's values of it (Figure 7), ``check_setting`` the task's check of a value
    (a clear error, or the value as a float), ``demo_setting`` the value the committed
    demonstrations were collected at (None: at the run's own, as NAVIGATION's and MAZE2D's coverage).
    ``first_invalid_state`` (or None) checks states against the task's encoding beyond their shape.
    ``state_layouts`` (FETCH) names other layouts of the same shape, chosen by the environment
    parameter ``state_layout``; ``layout_for`` gives the layout of an environment's parameters.
    ``ends_unhealthy`` (ANT REACH): the environment takes ``terminate_unhealthy``, for training an expert.
    """

    name: str
    state_shape: tuple[int, ...]
    state_layout: tuple[str, ...]
    action_space: gym.Space
    default_max_steps: int
    num_demos: int  # demonstrations per setting (Table 1)
    demo_params: dict[str, Any]  # environment parameters for collecting demonstrations
    knob: str
    settings: tuple[float, ...]
    check_setting: Callable[[float], float]
    demo_setting: float | None
    make_vec: Callable[..., VectorEnv]
    make_single: Callable[..., gym.Env]
    # states (T, *state_shape), final (T,) bool -> (index, reason) of the first state that breaks the
    # task's encoding, or None; demonstrations are checked with it on load (NAVIGATION's one-hot grid)
    first_invalid_state: Callable[[np.ndarray, np.ndarray], tuple[int, str] | None] | None = None
    state_layouts: dict[str, tuple[str, ...]] | None = None
    ends_unhealthy: bool = False

    def layout_for(self, params: dict[str, Any]) -> tuple[str, ...]:
        """The state layout of an environment with ``params`` (its ``state_layout``, if any)."""
        name = params.get("state_layout")
        if name is None:
            return self.state_layout
        if not self.state_layouts or not isinstance(name, str) or name not in self.state_layouts:
            raise ValueError(
                f"{self.name} has no state_layout {name!r}; expected one of {list(self.state_layouts or {})}"
            )
        return self.state_layouts[name]

    @property
    def discrete(self) -> bool:
        return isinstance(self.action_space, gym.spaces.Discrete)

    @property
    def num_actions(self) -> int:
        """Discrete tasks: the number of actions; continuous ones: the action dimension."""
        return int(self.action_space.n) if self.discrete else int(self.action_space.shape[0])


TASKS: dict[str, TaskSpec] = {
    "navigation": TaskSpec(
        name="navigation",
        state_shape=navigation.STATE_SHAPE,
        state_layout=navigation.CHANNEL_NAMES,
        action_space=gym.spaces.Discrete(navigation.NUM_ACTIONS),
        default_max_steps=navigation.DEFAULT_MAX_STEPS,
        num_demos=250,
        demo_params={},
        knob="coverage",
        settings=(1.0, 0.75, 0.5, 0.25),
        check_setting=navigation.validate_coverage,
        demo_setting=None,
        make_vec=navigation.NavigationVecEnv,
        make_single=navigation.NavigationEnv,
        first_invalid_state=navigation.first_invalid_state,
    ),
    "maze2d": TaskSpec(
        name="maze2d",
        state_shape=maze2d.STATE_SHAPE,
        state_layout=maze2d.STATE_LAYOUT,
        action_space=gym.spaces.Box(-1.0, 1.0, shape=maze2d.ACTION_SHAPE, dtype=np.float32),
        default_max_steps=maze2d.DEFAULT_MAX_STEPS,
        num_demos=100,
        demo_params={"terminate_on_success": True},  # each demonstration ends at its goal
        knob="coverage",
        settings=(1.0, 0.75, 0.5, 0.25),
        check_setting=navigation.validate_coverage,
        demo_setting=None,
        make_vec=maze2d.Maze2DVecEnv,
        make_single=maze2d.Maze2DEnv,
    ),
    **{
        name: TaskSpec(
            name=name,
            state_shape=fetch.STATE_SHAPE,
            state_layout=fetch.STATE_LAYOUT,
            action_space=gym.spaces.Box(-1.0, 1.0, shape=(variant.action_dim,), dtype=np.float32),
            default_max_steps=variant.max_steps,
            num_demos=num_demos,
            demo_params={},
            knob="noise",
            settings=fetch.NOISE_FACTORS,
            check_setting=fetch.validate_noise,
            demo_setting=1.0,
            make_vec=functools.partial(fetch.FetchVecEnv, name),
            make_single=functools.partial(fetch.FetchEnv, name),
            state_layouts=fetch.STATE_LAYOUTS,
        )
        for (name, variant), num_demos in zip(fetch.VARIANTS.items(), (664, 1000))  # Table 1
    },
    "ant_reach": TaskSpec(
        name="ant_reach",
        state_shape=ant.STATE_SHAPE,
        state_layout=ant.STATE_LAYOUT,
        action_space=gym.spaces.Box(-1.0, 1.0, shape=ant.ACTION_SHAPE, dtype=np.float32),
        default_max_steps=ant.DEFAULT_MAX_STEPS,
        num_demos=1000,
        demo_params={"terminate_on_success": True},  # each demonstration ends at its goal
        knob="noise",
        settings=ant.NOISE_LEVELS,
        check_setting=ant.validate_noise,
        demo_setting=0.0,
        make_vec=ant.AntReachVecEnv,
        make_single=ant.AntReachEnv,
        ends_unhealthy=True,
    ),
    "hand_rotate": TaskSpec(
        name="hand_rotate",
        state_shape=hand.STATE_SHAPE,
        state_layout=hand.STATE_LAYOUT,
        action_space=gym.spaces.Box(-1.0, 1.0, shape=hand.ACTION_SHAPE, dtype=np.float32),
        default_max_steps=hand.DEFAULT_MAX_STEPS,
        num_demos=10_000,
        demo_params={},  # success ends every episode
        knob="noise",
        settings=hand.NOISE_LEVELS,
        check_setting=hand.validate_noise,
        demo_setting=0.0,
        make_vec=hand.HandRotateVecEnv,
        make_single=hand.HandRotateEnv,
    ),
}


def get_task(name: str) -> TaskSpec:
    """The ``TaskSpec`` of ``name``; a clear error for an unknown task."""
    try:
        return TASKS[name]
    except KeyError:
        raise ValueError(f"unknown task {name!r}; expected one of {sorted(TASKS)}") from None


def check_knob(spec: TaskSpec, params: dict[str, Any]) -> None:
    """Raise a one-line ``ValueError`` if ``params`` hold the other task family's knob (``noise`` for
    NAVIGATION, ``coverage`` for FETCH) or a value of the task's own knob it refuses (``check_setting``:
    out of range, NaN or infinite)."""
    other = "noise" if spec.knob == "coverage" else "coverage"
    if other in params:
        raise ValueError(
            f"{spec.name} has no {other} knob (its knob is {spec.knob}, the paper's values {spec.settings}); "
            f"got {other}={params[other]!r}"
        )
    if spec.knob in params:
        spec.check_setting(params[spec.knob])


def make_env(name: str, num_envs: int = 1, seed: int | None = None, **params: Any) -> VectorEnv:
    """A batched environment of task ``name`` with ``num_envs`` copies.

    ``params`` are the task's own (``max_steps``; ``coverage`` for NAVIGATION and MAZE2D,
    ``noise`` for FETCH, ANT REACH and HAND ROTATE; FETCH's ``state_layout``). With ``seed`` the copies are seeded
    ``seed, seed + 1, ...`` and already reset. The other family's knob, or a knob value the task
    refuses (``TaskSpec.check_setting``), is a one-line ``ValueError`` (``check_knob``).
    """
    spec = get_task(name)
    check_knob(spec, params)
    return spec.make_vec(num_envs=num_envs, seed=seed, **params)


def make_single_env(name: str, **params: Any) -> gym.Env:
    """One ``gymnasium.Env`` of task ``name`` (for ``check_env``, rendering, stepping by hand); its
    ``params`` are checked as ``make_env``'s."""
    spec = get_task(name)
    check_knob(spec, params)
    return spec.make_single(**params)
