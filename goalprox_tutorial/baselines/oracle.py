"""The bfs-oracle control: PPO on a perfect dense reward, the ceiling for any learned reward."""

from __future__ import annotations

import torch

from goalprox_tutorial.experts import distances_from_states
from goalprox_tutorial.rollouts import RewardSource, Rollout, evaluate_states


class BFSOracleReward(RewardSource):
    """A control, not an imitation method: the decrease in true BFS distance to the goal,
    (d(s) - d(s')) / 10, from the one-hot states. It tells how fast PPO and the network learn
    NAVIGATION with a perfect dense reward -- a ceiling for any learned reward."""

    def rewards(self, rollout: Rollout) -> tuple[torch.Tensor, dict[str, float]]:
        distance = lambda states: torch.as_tensor(distances_from_states(states.numpy())).float()  # noqa: E731
        now, following = evaluate_states(distance, rollout)
        return (now - following) / 10.0, {}
