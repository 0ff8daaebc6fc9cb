"""Rewards that are not learned: the bfs-oracle control (PPO on a perfect dense reward, the
ceiling for any learned reward on NAVIGATION) and a task's own reward (``task-reward``: how the
ANT REACH expert is trained; on FETCH, its sparse success reward, a control for the learned ones)."""

from __future__ import annotations

import torch

from goalprox_tutorial.experts import distances_from_states
from goalprox_tutorial.rollouts import RewardSource, Rollout, evaluate_states
from goalprox_tutorial.tasks import ant, fetch

# tasks with a dense reward of their own: (next states, actions) -> rewards, as numpy arrays
TASK_REWARDS = {
    "ant_reach": ant.reaching_reward,
    "fetch_push": fetch.success_reward,
    "fetch_pick": fetch.success_reward,
}


class BFSOracleReward(RewardSource):
    """A control, not an imitation method: the decrease in true BFS distance to the goal,
    (d(s) - d(s')) / 10, from the one-hot states. It tells how fast PPO and the network learn
    NAVIGATION with a perfect dense reward -- a ceiling for any learned reward."""

    def rewards(self, rollout: Rollout) -> tuple[torch.Tensor, dict[str, float]]:
        def distance(states: torch.Tensor) -> torch.Tensor:  # computed on the host, returned to the states' device
            return torch.as_tensor(distances_from_states(states.cpu().numpy())).float().to(states.device)

        now, following = evaluate_states(distance, rollout)
        return (now - following) / 10.0, {}


class TaskReward(RewardSource):
    """The task's own dense reward (``TASK_REWARDS``) of each transition, from the true next
    state and the action: the environment's reward, recomputed from the rollout. Not an imitation
    method: PPO on it trains an expert (ANT REACH's, ``data/experts/``)."""

    def __init__(self, task: str, state_layout: str = "paper") -> None:
        if task not in TASK_REWARDS:
            raise ValueError(
                f"task-reward needs a task with a reward of its own, one of {list(TASK_REWARDS)}; got {task!r}"
            )
        if state_layout != "paper":
            raise ValueError(f"task-reward reads the paper's state layout; got state_layout={state_layout!r}")
        self.reward = TASK_REWARDS[task]

    def rewards(self, rollout: Rollout) -> tuple[torch.Tensor, dict[str, float]]:
        rewards = self.reward(rollout.next_states().cpu().numpy(), rollout.actions.cpu().numpy())  # on the host
        return torch.as_tensor(rewards, dtype=torch.float32).to(rollout.actions.device), {}
