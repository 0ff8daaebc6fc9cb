"""Recipe: a reward source of one's own in the package's Algorithm 1 (``training.train``).

    python recipes/own_reward_source.py       # NAVIGATION 25%, the first 300k steps (a few minutes)

A reward source is any ``rollouts.RewardSource``: ``pretrain()`` once, then per iteration
``rewards(rollout)`` -> (T, N) rewards and ``update(rollout)`` (both return logs for
``metrics.csv``). Here goal proximity's Eq. 5 becomes potential-based shaping (Ng, Harada and
Russell 1999): gamma * fbar(s') - fbar(s) - lambda U(s') in place of fbar(s') - fbar(s) - lambda U(s'),
the form whose optimal policies are those of the task without it. Any other idea plugs in the
same way.
"""

from __future__ import annotations

import torch

from goalprox_tutorial.proximity import GoalProximityReward, ensemble_stats, proximity_rewards
from goalprox_tutorial.rollouts import Rollout, evaluate_states
from goalprox_tutorial.runs import load_training_demos
from goalprox_tutorial.tasks import get_task
from goalprox_tutorial.training import TrainConfig, TrainResult, train


class ProximityAsPotential(GoalProximityReward):
    """Eq. 5 with the next state's proximity discounted by ``gamma``; the online update (Eq. 2) is
    unchanged."""

    def __init__(self, *args, gamma: float = 0.99, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.gamma = gamma

    def rewards(self, rollout: Rollout) -> tuple[torch.Tensor, dict[str, float]]:
        with torch.no_grad():
            now, following = evaluate_states(self.ensemble, rollout)  # each (M, T, N): M members
        unbiased = self.config.uncertainty_unbiased
        stats_now, stats_next = ensemble_stats(now, unbiased), ensemble_stats(following, unbiased)
        eq5 = proximity_rewards(stats_now.mean, stats_next.mean, stats_next.std, self.config.uncertainty_coef)
        rewards = eq5 - (1 - self.gamma) * stats_next.mean.clamp(0, 1)  # gamma fbar(s') in place of fbar(s')
        return rewards, {"proximity/mean": stats_now.mean.mean().item(), "mine/gamma": self.gamma}


def train_with_potential(config: TrainConfig, out_dir: str | None = None) -> TrainResult:
    """Algorithm 1 of ``config`` (a goalprox config) with ``ProximityAsPotential`` as its reward, at
    PPO's own discount."""
    source = ProximityAsPotential(
        load_training_demos(config),  # the run's demonstrations, checked to be of its task and coverage
        config.proximity,
        torch.Generator().manual_seed(config.seed),
        horizon=config.max_steps,
        num_actions=get_task(config.task).num_actions,
        gamma=config.ppo.gamma,
    )
    return train(config, out_dir, reward_source=source)


if __name__ == "__main__":
    result = train_with_potential(TrainConfig.for_task("navigation", fast=True))
    print(
        f"goal completion after {result.metrics[-1]['env_steps']:,} steps: {result.metrics[-1]['goal_completion']:.2f}"
    )
