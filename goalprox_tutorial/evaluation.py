"""Goal completion on a fixed list of evaluation episodes (NAVIGATION, MAZE2D: always at 100%
coverage; FETCH: at the run's noise factor).

Introduced in ``notebooks/03_online_training.ipynb``. The authors logged the success rate of the
last 100 *training* episodes of the stochastic policy; here every evaluation plays the same
episodes (environment seeds ``EVAL_SEEDS``), with the stochastic and the deterministic policy.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any, Callable, Protocol

import numpy as np
import torch
from gymnasium.vector import AutoresetMode

from goalprox_tutorial.devices import device_of
from goalprox_tutorial.tasks import fetch, make_env

EVAL_SEED_START = 1_000_000  # far from training seeds (run seed * 10_000 + env index) and demo seeds
DEFAULT_EVAL_EPISODES = 200
# A run of seed s resets its num_envs training copies with seed s * TRAINING_SEED_STRIDE (training.py,
# baselines/bco.py and sqil.py: ``env.reset(seed=config.seed * 10_000)``), so copy i plays episodes
# 0, 1, 2, ... of environment seed s * 10_000 + i; evaluation episode j is episode 0 of seed
# EVAL_SEED_START + j. The two share an episode exactly when the seed ranges intersect.
TRAINING_SEED_STRIDE = 10_000


class Policy(Protocol):
    """What evaluation needs of a policy: ``ppo.ActorCritic``, ``baselines.sqil.SoftQNetwork``."""

    def act(self, states: torch.Tensor, deterministic: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """Actions (B,) and their log-probabilities (B,) for states (B, *state_shape)."""
        ...


def eval_seeds(count: int = DEFAULT_EVAL_EPISODES) -> np.ndarray:
    """The environment seeds of the evaluation episodes: episode ``i`` is the first episode of
    seed ``EVAL_SEED_START + i``."""
    return EVAL_SEED_START + np.arange(count)


def training_env_seeds(seed: int, num_envs: int) -> range:
    """The environment seeds of the training copies of a run of ``seed`` with ``num_envs`` copies."""
    return range(seed * TRAINING_SEED_STRIDE, seed * TRAINING_SEED_STRIDE + num_envs)


def seeds_overlap(seed: int, num_envs: int, eval_episodes: int) -> bool:
    """Whether a training copy of run ``seed`` starts with one of the ``eval_episodes`` evaluation
    episodes: the seed ranges [10_000 seed, 10_000 seed + num_envs) and [EVAL_SEED_START,
    EVAL_SEED_START + eval_episodes) intersect. (Per-copy episode k >= 1 is a different draw, so
    only these first episodes can coincide.)"""
    train = training_env_seeds(seed, num_envs)
    return train.start < EVAL_SEED_START + eval_episodes and EVAL_SEED_START < train.stop


def check_seeds_apart(seed: int, num_envs: int, eval_episodes: int) -> None:
    """Raise a one-line ``ValueError`` if the run's training episodes include evaluation episodes
    (``seeds_overlap``): with the defaults (32 copies, 200 episodes) that is seed 100 only."""
    if seeds_overlap(seed, num_envs, eval_episodes):
        train = training_env_seeds(seed, num_envs)
        stop = EVAL_SEED_START + eval_episodes
        raise ValueError(
            f"seed={seed} would train on evaluation episodes: its {num_envs} training envs are seeded "
            f"[{train.start}, {train.stop}), the {eval_episodes} evaluation episodes [{EVAL_SEED_START}, {stop}); "
            f"use a seed s with {TRAINING_SEED_STRIDE} * s + num_envs <= {EVAL_SEED_START} or "
            f"{TRAINING_SEED_STRIDE} * s >= {stop}"
        )


@contextlib.contextmanager
def seeded_sampling(seed: int) -> Iterator[None]:
    """Seed torch's global generators (a stochastic policy's action sampling, on the CPU or CUDA)
    with ``seed`` inside the block, and put the caller's generator states back afterwards:
    evaluation must not change training's random numbers."""
    generator_state = torch.random.get_rng_state()
    cuda_states = torch.cuda.get_rng_state_all() if torch.cuda.is_initialized() else None
    torch.manual_seed(seed)
    try:
        yield
    finally:
        torch.random.set_rng_state(generator_state)
        if cuda_states is not None:
            torch.cuda.set_rng_state_all(cuda_states)


# observe(env, obs, running): called after every evaluation step with the batched env, its new
# observations (N, *state) and which copies are still in their evaluation episode (N,) bool
Observer = Callable[[Any, np.ndarray, np.ndarray], None]


@torch.no_grad()
def goal_completion(
    model: Policy,
    task: str,
    env_params: dict[str, Any],
    episodes: int = DEFAULT_EVAL_EPISODES,
    deterministic: bool = False,
    seed: int = 0,
    observe: Observer | None = None,
) -> float:
    """Fraction of the ``episodes`` evaluation episodes in which the policy reaches its goal.

    All episodes run at once in one batched environment with ``env_params`` (``TrainConfig.env_params``:
    coverage 1.0 whatever the demonstrations covered, or the run's noise factor).
    ``seed`` seeds the action sampling of the stochastic policy. ``observe`` (e.g. a
    ``FetchPickProbe``) watches every step. Observation statistics are frozen: nothing here
    updates the model. The model acts where its weights are (``devices.device_of``), the
    environments step on the CPU.
    """
    device = device_of(model)
    env = make_env(task, num_envs=episodes, **env_params)
    obs, _ = env.reset(seed=eval_seeds(episodes).tolist())
    finished = np.zeros(episodes, dtype=bool)
    succeeded = np.zeros(episodes, dtype=bool)
    with seeded_sampling(seed):
        while not finished.all():
            actions, _ = model.act(torch.as_tensor(obs).to(device), deterministic=deterministic)
            obs, _, terminated, truncated, info = env.step(actions.cpu().numpy())
            succeeded |= info["success"] & ~finished
            finished |= terminated | truncated
            if observe is not None:  # copies whose episode ended this step already show their next one
                observe(env, obs, ~finished)
    return float(succeeded.mean())


@torch.no_grad()
def successful_episodes(
    model: Policy, task: str, env_params: dict[str, Any], tries: int = 50, deterministic: bool = True
) -> list[tuple[int, np.ndarray]]:
    """The evaluation episodes among ``0 .. tries - 1`` in which the policy reaches its goal, in
    order: each as its environment seed and its states (T + 1, *state), from the start to the last
    step (the goal state on a task that ends on success). All ``tries`` episodes run at once; a copy
    whose episode has ended goes on stepping, and its extra steps are dropped."""
    device = device_of(model)
    seeds = eval_seeds(tries)
    env = make_env(task, num_envs=tries, autoreset_mode=AutoresetMode.DISABLED, **env_params)
    obs, _ = env.reset(seed=seeds.tolist())
    states, lengths = [obs], np.zeros(tries, dtype=np.int64)
    succeeded = np.zeros(tries, dtype=bool)
    with seeded_sampling(0):
        while not lengths.all():
            actions, _ = model.act(torch.as_tensor(obs).to(device), deterministic=deterministic)
            obs, _, terminated, truncated, info = env.step(actions.cpu().numpy())
            states.append(obs)
            running = lengths == 0
            succeeded |= info["success"] & running
            lengths[running & (terminated | truncated)] = len(states) - 1
    stacked = np.stack(states)
    return [(int(seeds[i]), stacked[: lengths[i] + 1, i]) for i in np.flatnonzero(succeeded)]


class FetchPickProbe:
    """What a FETCH PICK policy does on the way to the goal, per evaluation episode: whether the
    gripper came within ``REACH`` of the block, whether it was there with both fingers open wider
    than the block's half-width, and whether the block rose ``LIFTS`` above its resting height.
    Pass ``observe=probe`` to ``goal_completion``; ``logs()`` gives the fractions of episodes."""

    REACH = 0.02  # metres from the gripper to the block's centre
    OPEN = 0.025  # metres per finger: the block is 0.05 wide
    LIFTS = (0.05, 0.10)  # metres above the block's resting height (the goal is 0.15 above it)

    def __init__(self, episodes: int, block_height: float) -> None:
        self.block_height = block_height
        self.reached = np.zeros(episodes, dtype=bool)
        self.open_at_block = np.zeros(episodes, dtype=bool)
        self.lifted = {lift: np.zeros(episodes, dtype=bool) for lift in self.LIFTS}

    def __call__(self, env: Any, obs: np.ndarray, running: np.ndarray) -> None:
        obs = obs if env.state_layout == "paper" else fetch.paper_view(obs)  # fetch.STATE_LAYOUT's entries
        near = (np.linalg.norm(obs[:, 3:6], axis=1) < self.REACH) & running  # gripper - object
        self.reached |= near
        self.open_at_block |= near & (obs[:, 14:16].min(axis=1) > self.OPEN)  # right and left finger
        rise = env.object_pos[:, 2] - self.block_height
        for lift, lifted in self.lifted.items():
            lifted |= (rise > lift) & running

    def logs(self) -> dict[str, float]:
        return {
            "probe/reached_block": float(self.reached.mean()),
            "probe/open_at_block": float(self.open_at_block.mean()),
            **{f"probe/lifted_{round(lift * 100)}cm": float(lifted.mean()) for lift, lifted in self.lifted.items()},
        }
