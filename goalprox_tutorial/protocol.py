"""When each step of Algorithm 1 happens and what PPO's returns bootstrap on, in one place.

``algorithm1_iteration`` (``training.py``) reads as the paper's loop -- roll out, reward, PPO
update, reward-source update -- and asks a ``Protocol`` for the three things runs differ in:

- the running state statistics of a normalised policy (Table 2: on for the vector tasks) take in
  each rollout before PPO's update (the default) or after it (``policy.obs_stats_update``);
- the reward source updates after PPO (the paper's Algorithm 1) or before the rollout is rewarded
  (``reward_update_first``: the authors' module order);
- PPO's returns bootstrap V at time-outs and end at the goal (the default) or end at both
  (``ppo.bootstrap_truncation=False``: the authors' code).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch

from goalprox_tutorial.config import TrainConfig
from goalprox_tutorial.rollouts import Rollout, evaluate_states


@dataclass(frozen=True)
class Protocol:
    """The run's protocol (``Protocol.of(config)``); every method takes the ``training.Learner``."""

    stats_update: str | None  # None: the policy does not normalise states; else policy.obs_stats_update
    reward_update_first: bool
    bootstrap_truncation: bool

    @classmethod
    def of(cls, config: TrainConfig) -> Protocol:
        stats = config.policy.obs_stats_update if config.policy.normalize_obs else None
        return cls(stats, config.reward_update_first, config.ppo.bootstrap_truncation)

    @property
    def acting_values(self) -> bool:
        """Keep V(s_t) from the acting pass: not when the statistics change before PPO's update
        (the values are then taken anew, on the new statistics)."""
        return self.stats_update != "before_update"

    def before_rewards(self, learner: Any, rollout: Rollout) -> dict[str, float]:
        """Between the rollout and its rewards: the statistics' update (before PPO's, so its clipped
        ratio bounds their shift too) and the authors' early reward-source update."""
        if self.stats_update == "before_update":
            learner.model.obs_rms.update(rollout.states.flatten(0, 1).float())
        return learner.reward_source.update(rollout) if self.reward_update_first else {}

    def values(self, learner: Any, rollout: Rollout) -> tuple[torch.Tensor, torch.Tensor]:
        """V(s_t) and V of the true s_{t+1}, (T, N) each."""
        if self.stats_update == "before_update":
            return evaluate_states(learner.model.value, rollout)
        return rollout.values, rollout.next_values(learner.model.value)

    def return_ends(self, rollout: Rollout) -> torch.Tensor:
        """(T, N) bool: where the return ends without bootstrapping V(s_{t+1})."""
        return rollout.terminated if self.bootstrap_truncation else rollout.dones

    def after_ppo(self, learner: Any, rollout: Rollout) -> dict[str, float]:
        """After PPO's update: the statistics' late update, then the paper's reward-source update."""
        if self.stats_update == "after_update":
            learner.model.obs_rms.update(rollout.states.flatten(0, 1).float())
        return {} if self.reward_update_first else learner.reward_source.update(rollout)
