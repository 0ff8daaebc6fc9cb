"""What every batched task shares: per-copy seeds, the time limit, autoreset, a single-env view.

A task (``navigation``, ``maze2d``, ``fetch``) subclasses ``BatchedTaskEnv`` and writes only its
dynamics, as array operations over all copies:

- ``_allocate()``: create the per-copy state arrays (called by ``reset``);
- ``_start_episodes(which)``: lay out new episodes for the copies where ``which`` is True, from
  ``self._seeds[which]`` and ``self._episodes[which]`` (counter-based, see ``counter_random``);
- ``_advance(actions)``: apply checked actions, return ``(reward, terminated, info)``;
- ``observe()``: the current observation of every copy (and optionally ``_observe_copies``).

The base class does the rest the same way for every task: ``reset(seed=s)`` seeds copy ``i`` with
``s + i`` (or ``seed[i]`` for a list), a later ``reset()`` without a seed moves every copy to its
next episode; truncation after ``max_steps``; and ``SAME_STEP`` autoreset -- a copy whose episode
ended is reset in the same ``step`` call, ``obs`` holds its new first observation and the true
last one is in ``info["final_obs"]`` (valid where ``info["_final_obs"]``). With
``autoreset_mode=AutoresetMode.DISABLED`` nothing is reset until ``reset()`` is called.

Inputs are checked the same way for every task (``checked_seeds``, ``checked_actions``): a
wrong type is a one-line ``TypeError``, a wrong value or shape a one-line ``ValueError``, each
naming what was expected and what was got. Per-copy seeds are uint64 (``counter_random``), so a
seed is an integer in [0, 2**64) and ``reset(seed=s)`` of N copies takes s in [0, 2**64 - N].
The checks of ``step`` are a few numpy calls over the whole batch, no loop over copies.

``reached_goal`` (num_envs,) bool tells, for the current observation of each copy, whether its
episode has already been at the goal (``info["at_goal"]`` of a task whose episodes go on there, as
MAZE2D's; else ``terminated``, so on NAVIGATION and FETCH it is True only after an episode ended
without autoreset). Training uses it to cut agent trajectories at their first success.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv

from goalprox_tutorial.checks import check_int


def state_box(shape: tuple[int, ...]) -> gym.spaces.Box:
    """The observation space of a continuous task: unbounded float32 states of ``shape``."""
    return gym.spaces.Box(-np.inf, np.inf, shape=shape, dtype=np.float32)


class BatchedTaskEnv(VectorEnv):
    """``num_envs`` copies of one task stepped together (``gymnasium.vector.VectorEnv``)."""

    def __init__(
        self,
        num_envs: int,
        max_steps: int,
        single_observation_space: gym.spaces.Box,
        single_action_space: gym.Space,
        autoreset_mode: AutoresetMode = AutoresetMode.SAME_STEP,
    ) -> None:
        if autoreset_mode not in (AutoresetMode.SAME_STEP, AutoresetMode.DISABLED):
            raise ValueError(f"autoreset_mode must be SAME_STEP or DISABLED, got {autoreset_mode}")
        check_int("num_envs", num_envs, 1)
        check_int("max_steps", max_steps, 1)
        self.metadata = {"autoreset_mode": autoreset_mode, "render_modes": []}
        self.num_envs = int(num_envs)
        self.max_steps = int(max_steps)
        self.single_observation_space = single_observation_space
        self.single_action_space = single_action_space
        self.observation_space = gym.vector.utils.batch_space(single_observation_space, self.num_envs)
        self.action_space = gym.vector.utils.batch_space(single_action_space, self.num_envs)
        self._seeds = np.zeros(self.num_envs, dtype=np.uint64)
        self._episodes = np.zeros(self.num_envs, dtype=np.uint64)
        self._needs_reset = True

    # --- what a task implements ---------------------------------------------------------------

    def _allocate(self) -> None:
        raise NotImplementedError

    def _start_episodes(self, which: np.ndarray) -> None:
        raise NotImplementedError

    def _advance(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
        raise NotImplementedError

    def observe(self) -> np.ndarray:
        """The current observation of every copy, (num_envs, *state)."""
        raise NotImplementedError

    def _observe_copies(self, which: np.ndarray) -> np.ndarray:
        """The observations of the copies where ``which`` is True (a task may do this cheaper)."""
        return self.observe()[which]

    # --- shared ----------------------------------------------------------------------------------

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        """Start a new episode in every copy. Returns obs (num_envs, *state) and an empty info."""
        check_no_options(options)
        if seed is None:
            if self._needs_reset:  # never seeded: draw fresh entropy, as gymnasium does
                entropy = np.random.SeedSequence().generate_state(1, dtype=np.uint64)[0]
                self._seeds = entropy + np.arange(self.num_envs, dtype=np.uint64)
                self._episodes[:] = 0
            else:
                self._episodes += np.uint64(1)
        else:
            self._seeds = checked_seeds(seed, self.num_envs)
            self._episodes[:] = 0
        self._needs_reset = False
        self._allocate()
        self.elapsed_steps = np.zeros(self.num_envs, dtype=np.int64)
        self.reached_goal = np.zeros(self.num_envs, dtype=bool)
        self._start_episodes(np.ones(self.num_envs, dtype=bool))
        return self.observe(), {}

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """Step every copy by ``actions`` (num_envs,) ints or (num_envs, action_dim) floats."""
        if self._needs_reset:
            raise RuntimeError("call reset() before step()")
        actions = self._checked(actions)
        self.elapsed_steps += 1
        reward, terminated, info = self._advance(actions)
        self.reached_goal |= info.get("at_goal", terminated)
        truncated = ~terminated & (self.elapsed_steps >= self.max_steps)
        obs = self.observe()
        done = terminated | truncated
        if done.any() and self.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP:
            info["final_obs"] = obs.copy()
            info["_final_obs"] = done
            self._episodes[done] += np.uint64(1)
            self._start_episodes(done)
            self.elapsed_steps[done] = 0
            self.reached_goal[done] = False
            obs[done] = self._observe_copies(done)
        return obs, reward, terminated, truncated, info

    def _checked(self, actions: np.ndarray) -> np.ndarray:
        """``actions`` as int64 (num_envs,) or float64 (num_envs, action_dim) (``checked_actions``)."""
        return checked_actions(actions, self.single_action_space, self.num_envs)


class SingleTaskEnv(gym.Env):
    """One copy of a ``BatchedTaskEnv`` as a ``gymnasium.Env``, with the same dynamics.

    ``reset(seed=s)`` then plays episodes 0, 1, 2, ... of seed ``s``, exactly as copy ``i`` of the
    batch reset with seed ``s - i``. ``step`` returns the batch's per-copy ``info`` entries as bools.
    A task's subclass sets ``metadata`` and draws frames in ``_render()``.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"]}

    def __init__(self, batch: BatchedTaskEnv, render_mode: str | None = None) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if batch.num_envs != 1 or batch.metadata["autoreset_mode"] != AutoresetMode.DISABLED:
            raise ValueError("a single environment wraps a batch of 1 copy without autoreset")
        self.render_mode = render_mode
        self._batch = batch
        self.observation_space = batch.single_observation_space
        self.action_space = batch.single_action_space
        self._episode_over = False

    @property
    def params(self) -> dict[str, Any]:
        """The parameters that define this task, as stored with demonstrations."""
        return self._batch.params

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        """Start episode 0 of ``seed`` (None or an integer in [0, 2**64)), or the next episode."""
        if seed is not None and not _is_integer(seed):
            raise TypeError(f"seed must be None or an integer in {_seed_range(1)}, got {_described(seed)}")
        check_no_options(options)
        seed = None if seed is None else int(seed)
        obs, _ = self._batch.reset(seed=seed)  # checks the range before gymnasium's seeding sees it
        super().reset(seed=seed)
        self._episode_over = False
        return obs[0], {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self._episode_over:
            raise RuntimeError("the episode is over: call reset()")
        action = checked_actions(action, self.action_space, None)
        obs, reward, terminated, truncated, info = self._batch.step(action[None])
        self._episode_over = bool(terminated[0] or truncated[0])
        return (
            obs[0],
            float(reward[0]),
            bool(terminated[0]),
            bool(truncated[0]),
            {key: bool(value[0]) for key, value in info.items()},
        )

    def render(self) -> np.ndarray | None:
        return self._render() if self.render_mode == "rgb_array" else None

    def _render(self) -> np.ndarray:
        raise NotImplementedError


# --- input checks, shared by every task ---------------------------------------------------------


def checked_noise_level(noise: float, paper_levels: tuple[float, ...]) -> float:
    """``noise`` as a float, or a one-line error if it is negative, infinite or not a number (ANT, HAND)."""
    noise = float(noise)
    if not noise >= 0.0:  # also rejects NaN
        raise ValueError(f"noise must be >= 0 (the paper: {paper_levels}), got {noise}")
    if not math.isfinite(noise):
        raise ValueError(f"noise must be >= 0 and finite (the paper: {paper_levels}), got {noise}")
    return noise


SEED_BOUND = 2**64  # per-copy seeds are uint64 (counter_random)


def _is_integer(value: Any) -> bool:
    """A Python or numpy integer, not a bool."""
    return isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_))


def _described(value: Any) -> str:
    """A short one-line description of ``value`` for an error message: its type and a short repr."""
    if isinstance(value, np.ndarray):
        return f"an array of shape {value.shape} and dtype {value.dtype}"
    text = " ".join(repr(value).split())
    return f"{type(value).__name__} {text[:60] + '...' if len(text) > 60 else text}"


def _seed_range(num_envs: int) -> str:
    return f"[0, 2**64 - {num_envs}]"


def checked_seeds(seed: Any, num_envs: int) -> np.ndarray:
    """The per-copy seeds, uint64 (num_envs,), of ``reset(seed=seed)``: ``seed + i`` for an integer
    ``seed`` in [0, 2**64 - num_envs], ``seed[i]`` for a list (tuple, 1-D integer array) of
    ``num_envs`` integers in [0, 2**64). A one-line ``TypeError`` or ``ValueError`` otherwise."""
    if _is_integer(seed):
        if not 0 <= seed <= SEED_BOUND - num_envs:
            copies = f" (copy i of {num_envs} is seeded seed + i)" if num_envs > 1 else ""
            raise ValueError(f"seed must be an integer in {_seed_range(num_envs)}{copies}, got {int(seed)}")
        return np.uint64(seed) + np.arange(num_envs, dtype=np.uint64)
    expected = f"None, an integer in {_seed_range(num_envs)} or a list of {num_envs} integers in [0, 2**64)"
    if isinstance(seed, np.ndarray):
        if seed.dtype.kind not in "iu":
            raise TypeError(f"seed must be {expected}, got {_described(seed)}")
        if seed.shape != (num_envs,):
            raise ValueError(f"seed must be a list of {num_envs} integers (one per copy), got {_described(seed)}")
        if seed.dtype.kind == "i" and (seed < 0).any():
            i = int(np.argmax(seed < 0))
            raise ValueError(f"seed[{i}] must be an integer in [0, 2**64), got {seed[i]}")
        return seed.astype(np.uint64)
    if not isinstance(seed, (list, tuple)):
        raise TypeError(f"seed must be {expected}, got {_described(seed)}")
    if len(seed) != num_envs:
        raise ValueError(f"seed must be a list of {num_envs} integers (one per copy), got a list of {len(seed)}")
    # reset, not step: a Python pass over the list (numpy would turn [0, 2**63] into floats, [0, True] into ints)
    if not all(type(value) is int for value in seed):  # the usual case is plain ints: the slower check only if not
        for i, value in enumerate(seed):
            if not _is_integer(value):
                raise TypeError(f"seed[{i}] must be an integer in [0, 2**64), got {_described(value)}")
    low, high = min(seed), max(seed)
    if low < 0 or high >= SEED_BOUND:
        i = list(seed).index(low if low < 0 else high)
        raise ValueError(f"seed[{i}] must be an integer in [0, 2**64), got {int(seed[i])}")
    return np.array(seed, dtype=np.uint64)


def check_no_options(options: Any) -> None:
    """``reset`` takes no options (gymnasium's ``reset_mask`` and others would be ignored): None or {}."""
    if options is None or (isinstance(options, dict) and not options):
        return
    got = f"options with keys {sorted(map(str, options))}" if isinstance(options, dict) else _described(options)
    raise ValueError(f"reset takes no options (None or {{}}; only seed), got {got}")


def checked_actions(actions: Any, space: gym.Space, num_envs: int | None) -> np.ndarray:
    """``actions`` of ``num_envs`` copies (None: the one action of a single env) in ``space``, one
    copy's action space: Discrete(n) -> int64 (num_envs,) in start..start + n - 1; Box (d,) ->
    float64 (num_envs, d), finite (the task clips values outside [-1, 1]). Integers of any dtype
    are fine for both; floats for a discrete space, bools, strings are a ``TypeError``; a wrong
    shape, an out-of-range or a non-finite value a ``ValueError``. A few numpy calls, no loop."""
    noun = "action" if num_envs is None else "actions"
    try:
        actions = np.asarray(actions)
    except (TypeError, ValueError):  # ragged nested lists, unsupported tensor dtypes
        raise TypeError(f"{noun} must be an array of numbers, got {_described(actions)}") from None
    kind = actions.dtype.kind
    if isinstance(space, gym.spaces.Discrete):
        first, last = int(space.start), int(space.start + space.n - 1)
        allowed = f"integers in {first}..{last}" if num_envs is not None else f"an integer in {first}..{last}"
        if kind not in "iu":
            raise TypeError(f"{noun} must be {allowed} (Discrete({space.n})), got dtype {actions.dtype}")
        shape = () if num_envs is None else (num_envs,)
        if actions.shape != shape:
            per_copy = "" if num_envs is None else " (one per copy)"
            raise ValueError(f"{noun} must be {allowed} of shape {shape}{per_copy}, got shape {actions.shape}")
        if actions.min() < first or actions.max() > last:
            if num_envs is None:
                raise ValueError(f"action must be {allowed}, got {actions}")
            index = int(np.argmax((actions < first) | (actions > last)))
            raise ValueError(f"actions must be {allowed}, got {actions[index]} at index {index}")
        return actions.astype(np.int64, copy=False)
    shape = tuple(space.shape) if num_envs is None else (num_envs, *space.shape)
    if kind not in "iuf":
        raise TypeError(f"{noun} must be real numbers (integers or floats), got dtype {actions.dtype}")
    if actions.shape != shape:
        dims = f"action_dim {space.shape[0]}"
        dims = dims if num_envs is None else f"{num_envs} copies x {dims}"
        raise ValueError(f"{noun} must have shape {shape} ({dims}), got shape {actions.shape}")
    actions = actions.astype(np.float64, copy=False)
    if not np.isfinite(actions).all():
        index = np.unravel_index(np.argmax(~np.isfinite(actions)), shape)
        raise ValueError(f"{noun} must be finite, got {actions[index]} at index {tuple(map(int, index))}")
    return actions
