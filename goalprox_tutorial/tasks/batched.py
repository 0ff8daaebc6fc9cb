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

``reached_goal`` (num_envs,) bool tells, for the current observation of each copy, whether its
episode has already been at the goal (``info["at_goal"]`` of a task whose episodes go on there, as
MAZE2D's; else ``terminated``, so on NAVIGATION and FETCH it is True only after an episode ended
without autoreset). Training uses it to cut agent trajectories at their first success.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv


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
        if num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
        if max_steps < 1:
            raise ValueError(f"max_steps must be at least 1, got {max_steps}")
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
        if seed is None:
            if self._needs_reset:  # never seeded: draw fresh entropy, as gymnasium does
                entropy = np.random.SeedSequence().generate_state(1, dtype=np.uint64)[0]
                self._seeds = entropy + np.arange(self.num_envs, dtype=np.uint64)
                self._episodes[:] = 0
            else:
                self._episodes += np.uint64(1)
        else:
            seeds = np.arange(self.num_envs) + seed if np.isscalar(seed) else np.asarray(seed)
            if seeds.shape != (self.num_envs,) or (seeds < 0).any():
                raise ValueError(f"seed must be a non-negative int or {self.num_envs} of them")
            self._seeds = seeds.astype(np.uint64)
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
        """``actions`` as int64 (discrete) or float64 (continuous); a clear error if malformed."""
        space = self.single_action_space
        if isinstance(space, gym.spaces.Discrete):
            actions = np.asarray(actions)
            if actions.shape != (self.num_envs,) or not np.isin(actions, range(space.n)).all():
                raise ValueError(f"actions must be {self.num_envs} integers in 0..{space.n - 1}, got {actions!r}")
            return actions.astype(np.int64)
        actions = np.asarray(actions, dtype=np.float64)
        shape = (self.num_envs, *space.shape)
        if actions.shape != shape or not np.isfinite(actions).all():
            raise ValueError(f"actions must be finite, of shape {shape}, got shape {actions.shape}")
        return actions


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
        super().reset(seed=seed)
        obs, _ = self._batch.reset(seed=seed)
        self._episode_over = False
        return obs[0], {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self._episode_over:
            raise RuntimeError("the episode is over: call reset()")
        obs, reward, terminated, truncated, info = self._batch.step(np.asarray(action)[None])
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
