"""Recipe: the goal-proximity reward on another Gymnasium env, MountainCar-v0.

    python recipes/proximity_mountaincar.py   # 50k steps, under a minute on one core

MountainCar's goal is the flag on the right hill; its own reward (-1 per step) is not used. What
the method needs is what the paper's tasks give: demonstrations that end at the goal (here from
a scripted expert that pushes the way the car is moving, states only), an env whose episodes
terminate at the goal, and Algorithm 1's loop: roll out, reward with Eq. 5, PPO, update f with
Eq. 2. Observations are rescaled to [-1, 1] (the velocity's raw scale is +-0.07) for the expert,
the proximity function and the policy alike. delta is 0.99 rather than the paper's 0.95: the
expert's episodes are ~100 steps, and 0.95^100 would label the first half of every one ~0.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import AutoresetMode

from goalprox_tutorial.config import ProximityConfig
from goalprox_tutorial.demos import Demonstrations
from goalprox_tutorial.ppo import ActorCritic, PPOConfig, compute_gae, ppo_update
from goalprox_tutorial.proximity import GoalProximityReward
from goalprox_tutorial.rollouts import collect_rollout


def make_mountaincar() -> gym.Env:
    return gym.wrappers.RescaleObservation(gym.make("MountainCar-v0"), -1.0, 1.0)


def expert_demos(num_demos: int = 20, seed: int = 0) -> Demonstrations:
    """Episodes of the scripted expert (push left while moving left, else right), states only:
    ``observations[i]`` (T_i + 1, 2), each ending at the flag."""
    env, observations = make_mountaincar(), []
    for i in range(num_demos):
        obs, _ = env.reset(seed=seed + i)
        states, done = [obs], False
        while not done:
            obs, _, terminated, truncated, _ = env.step(0 if obs[1] < 0 else 2)
            states.append(obs)
            done = terminated or truncated
        if terminated:  # at the goal
            observations.append(np.stack(states).astype(np.float32))
    return Demonstrations(observations, actions=None, metadata={"task": "MountainCar-v0"})


def train_with_proximity(
    total_steps: int = 50_000, num_envs: int = 8, num_steps: int = 128, seed: int = 0
) -> list[float]:
    """PPO on the goal-proximity reward; returns the fraction of episodes that reached the flag
    in each rollout (NaN where none ended)."""
    torch.manual_seed(seed)
    generator = torch.Generator().manual_seed(seed)
    env = gym.vector.SyncVectorEnv([make_mountaincar] * num_envs, autoreset_mode=AutoresetMode.SAME_STEP)
    obs, _ = env.reset(seed=seed)
    model = ActorCritic(env.single_observation_space.shape, env.single_action_space)
    config = PPOConfig(learning_rate=3e-4, epochs=10, minibatches=4, entropy_coef=0.01)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.learning_rate, eps=1e-5)
    reward = GoalProximityReward(
        expert_demos(seed=10_000 + seed),
        ProximityConfig(delta=0.99, pretrain_epochs=20, online_samples=1024, batch_size=64),
        generator,
        horizon=200,
    )
    reward.pretrain()  # Eq. 1 on the demonstrations
    curve = []
    for _ in range(total_steps // (num_envs * num_steps)):
        rollout, obs = collect_rollout(env, model, obs, num_steps, with_values=True)
        rewards, _ = reward.rewards(rollout)  # Eq. 5 on (s_t, s_t+1), (T, N)
        advantages, returns = compute_gae(
            rewards, rollout.values, rollout.next_values(model.value), rollout.terminated, rollout.dones,
            config.gamma, config.gae_lambda,
        )  # fmt: skip
        ppo_update(model, optimizer, rollout.ppo_batch(advantages, returns, rollout.values), config, generator)
        reward.update(rollout)  # Eq. 2: expert states to their labels, the agent's to 0
        episodes = int(rollout.dones.sum())
        curve.append(float(rollout.terminated.sum()) / episodes if episodes else float("nan"))
    return curve


if __name__ == "__main__":
    curve = train_with_proximity()
    print(f"episodes at the flag: first rollouts {np.nanmean(curve[:10]):.2f}, last {np.nanmean(curve[-10:]):.2f}")
