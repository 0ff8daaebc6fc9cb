"""Recipe: a reward source of one's own in the package's Algorithm 1 (``training.train``).

    python recipes/own_reward_source.py       # NAVIGATION 25%, the first 300k steps (a few minutes)

A reward source is any ``rollouts.RewardSource``: ``pretrain()`` once, then per iteration
``rewards(rollout)`` -> (T, N) rewards and ``update(rollout)`` (both return logs for
``metrics.csv``). Here goal proximity's Eq. 5 gets a constant cost per step, a variant one might
try to make the agent hurry; any other idea plugs in the same way.
"""

from __future__ import annotations

import torch

from goalprox_tutorial.proximity import GoalProximityReward
from goalprox_tutorial.rollouts import Rollout
from goalprox_tutorial.runs import load_training_demos
from goalprox_tutorial.tasks import get_task
from goalprox_tutorial.training import TrainConfig, TrainResult, train


class ProximityWithStepCost(GoalProximityReward):
    """Eq. 5 minus ``step_cost`` on every transition; the online update (Eq. 2) is unchanged."""

    def __init__(self, *args, step_cost: float = 0.01, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.step_cost = step_cost

    def rewards(self, rollout: Rollout) -> tuple[torch.Tensor, dict[str, float]]:
        rewards, logs = super().rewards(rollout)
        return rewards - self.step_cost, {**logs, "mine/step_cost": self.step_cost}


def train_with_step_cost(config: TrainConfig, step_cost: float = 0.01, out_dir: str | None = None) -> TrainResult:
    """Algorithm 1 of ``config`` (a goalprox config) with ``ProximityWithStepCost`` as its reward."""
    source = ProximityWithStepCost(
        load_training_demos(config),  # the run's demonstrations, checked to be of its task and coverage
        config.proximity,
        torch.Generator().manual_seed(config.seed),
        horizon=config.max_steps,
        num_actions=get_task(config.task).num_actions,
        step_cost=step_cost,
    )
    return train(config, out_dir, reward_source=source)


if __name__ == "__main__":
    result = train_with_step_cost(TrainConfig.for_task("navigation", fast=True))
    print(
        f"goal completion after {result.metrics[-1]['env_steps']:,} steps: {result.metrics[-1]['goal_completion']:.2f}"
    )
