"""Goal completion on a fixed list of evaluation episodes (NAVIGATION, MAZE2D: always at 100%
coverage; FETCH: at the run's noise factor).

Introduced in ``notebooks/03_online_training.ipynb``. The authors logged the success rate of the
last 100 *training* episodes of the stochastic policy; here every evaluation plays the same
episodes (environment seeds ``EVAL_SEEDS``), with the stochastic and the deterministic policy.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
import torch

from goalprox_tutorial.tasks import make_env

EVAL_SEED_START = 1_000_000  # far from training seeds (run seed * 10_000 + env index) and demo seeds
DEFAULT_EVAL_EPISODES = 200


class Policy(Protocol):
    """What evaluation needs of a policy: ``ppo.ActorCritic``, ``baselines.sqil.SoftQNetwork``."""

    def act(self, states: torch.Tensor, deterministic: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """Actions (B,) and their log-probabilities (B,) for states (B, *state_shape)."""
        ...


def eval_seeds(count: int = DEFAULT_EVAL_EPISODES) -> np.ndarray:
    """The environment seeds of the evaluation episodes: episode ``i`` is the first episode of
    seed ``EVAL_SEED_START + i``."""
    return EVAL_SEED_START + np.arange(count)


@torch.no_grad()
def goal_completion(
    model: Policy,
    task: str,
    env_params: dict[str, Any],
    episodes: int = DEFAULT_EVAL_EPISODES,
    deterministic: bool = False,
    seed: int = 0,
) -> float:
    """Fraction of the ``episodes`` evaluation episodes in which the policy reaches its goal.

    All episodes run at once in one batched environment with ``env_params`` (``TrainConfig.env_params``:
    coverage 1.0 whatever the demonstrations covered, or the run's noise factor).
    ``seed`` seeds the action sampling of the stochastic policy.
    Observation statistics are frozen: nothing here updates the model.
    """
    env = make_env(task, num_envs=episodes, **env_params)
    obs, _ = env.reset(seed=eval_seeds(episodes).tolist())
    finished = np.zeros(episodes, dtype=bool)
    succeeded = np.zeros(episodes, dtype=bool)
    generator_state = torch.random.get_rng_state()
    torch.manual_seed(seed)
    try:
        while not finished.all():
            actions, _ = model.act(torch.as_tensor(obs), deterministic=deterministic)
            obs, _, terminated, truncated, info = env.step(actions.numpy())
            succeeded |= info["success"] & ~finished
            finished |= terminated | truncated
    finally:
        torch.random.set_rng_state(generator_state)  # evaluation must not change training
    return float(succeeded.mean())
