"""Recipe: the package's PPO in a training loop of one's own, on Gymnasium's CartPole-v1.

    python recipes/ppo_cartpole.py            # ~100k steps, about a minute on one core

The pieces are the ones Algorithm 1 uses (``collect_rollout``, ``compute_gae``, ``ppo_update``);
here the reward is the environment's own (+1 per step), so this is plain PPO.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import AutoresetMode

from goalprox_tutorial.ppo import ActorCritic, PPOConfig, compute_gae, ppo_update
from goalprox_tutorial.rollouts import collect_rollout


def episode_returns(dones: torch.Tensor, running: np.ndarray) -> list[float]:
    """Returns of the episodes that ended in a rollout with +1 per step: dones (T, N); ``running``
    (N,) carries each env's unfinished episode length across rollouts (updated in place)."""
    finished = []
    for done in dones.numpy():
        running += 1
        finished += running[done].tolist()
        running[done] = 0
    return finished


def train_cartpole(total_steps: int = 100_000, num_envs: int = 8, num_steps: int = 128, seed: int = 0) -> list[float]:
    """PPO on CartPole-v1; returns the mean return of the episodes that ended in each rollout."""
    torch.manual_seed(seed)
    env = gym.vector.SyncVectorEnv([lambda: gym.make("CartPole-v1")] * num_envs, autoreset_mode=AutoresetMode.SAME_STEP)
    obs, _ = env.reset(seed=seed)
    model = ActorCritic(env.single_observation_space.shape, env.single_action_space)
    config = PPOConfig(learning_rate=1e-3, epochs=4, minibatches=4, entropy_coef=0.0)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.learning_rate, eps=1e-5)
    generator = torch.Generator().manual_seed(seed)
    running, curve = np.zeros(num_envs), []
    for _ in range(total_steps // (num_envs * num_steps)):
        rollout, obs = collect_rollout(env, model, obs, num_steps, with_values=True)
        rewards = torch.ones(rollout.actions.shape)  # CartPole's own reward: +1 per step
        # CartPole "terminates" when the pole falls (no bootstrap) and truncates at 500 steps
        advantages, returns = compute_gae(
            rewards, rollout.values, rollout.next_values(model.value), rollout.terminated, rollout.dones,
            config.gamma, config.gae_lambda,
        )  # fmt: skip
        ppo_update(model, optimizer, rollout.ppo_batch(advantages, returns, rollout.values), config, generator)
        finished = episode_returns(rollout.dones, running)
        curve.append(float(np.mean(finished)) if finished else float("nan"))
    return curve


if __name__ == "__main__":
    curve = train_cartpole()
    print(f"mean episode return: first rollouts {np.nanmean(curve[:5]):.0f}, last {np.nanmean(curve[-5:]):.0f}")
