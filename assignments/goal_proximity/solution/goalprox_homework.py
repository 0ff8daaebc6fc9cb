"""Homework: goal proximity from observation (Lee, Szot, Sun, Lim, NeurIPS 2021), notebooks 02 and 03.

The reference solution: the student's file (``student/goalprox_homework.py``) with its four
functions written out, for the instructor (not in the student's copy). Everything from "given"
down is the student's file verbatim (``tests/test_assignment.py`` checks it). Each function is the
package's (``goalprox_tutorial.proximity``) restated in numpy and torch, operation for operation, so
``HomeworkReward`` on these is ``GoalProximityReward`` to the last bit.
"""

from __future__ import annotations

import numpy as np
import torch

from goalprox_tutorial import Demonstrations
from goalprox_tutorial.config import ProximityConfig
from goalprox_tutorial.training import (
    GoalProximityReward,
    Rollout,
    TrainConfig,
    TrainResult,
    load_training_demos,
    train,
)

# --- Part 1 (notebook 02): labels and Eq. 1 ----------------------------------------------------


def proximity_labels(length: int, delta: float) -> np.ndarray:
    """The goal proximity labels of a demonstration s_0, ..., s_T with T = ``length`` transitions,
    which ends at the goal (Section 3 of the paper):

        y_t = delta ** (T - t),   t = 0, 1, ..., T

    Returns a float32 array of shape (T + 1,) whose last entry (the goal state) is 1. ``length``
    may be 0 (a demonstration that starts at its goal). Example: length 2, delta 0.5 gives
    [0.25, 0.5, 1.0].
    """
    steps_to_goal = length - np.arange(length + 1)  # T - t
    return (delta**steps_to_goal).astype(np.float32)


def offline_loss(predictions: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """Eq. 1 on a minibatch of expert states, for an ensemble of M proximity networks:

        L = sum over members m of  mean over states b of  (f_m(s_b) - y_b) ** 2

    ``predictions``: (M, B), member m's prediction for state b; ``labels``: (B,), the states'
    labels y_b. Returns a 0-dim tensor that gradients flow through (Adam minimises it: no
    ``.item()``, ``.detach()`` or numpy inside). Each member is a regression of its own: sum the
    members' losses, do not average them.
    """
    return ((predictions - labels) ** 2).mean(dim=1).sum()  # mean over states, sum over members


# --- Part 2 (notebook 03): Eq. 5 and Eq. 2 -----------------------------------------------------


def proximity_reward(now: torch.Tensor, following: torch.Tensor, uncertainty_coef: float) -> torch.Tensor:
    """Eq. 5, the reward of transitions s -> s' from the ensemble's predictions on s and on s':

        R(s, s') = clip(fbar(s'), 0, 1) - clip(fbar(s), 0, 1) - lambda * U(s')

    fbar is the mean of the M members' predictions and U their standard deviation (the population
    std, dividing by M, not M - 1); lambda is ``uncertainty_coef``. ``now`` and ``following``:
    (M, ...), the members' predictions on s and on s' (in Algorithm 1 (M, T, N): T steps of N
    environments). Returns the rewards, shape (...): (T, N) in Algorithm 1.
    """
    mean_now, mean_next = now.mean(dim=0), following.mean(dim=0)  # fbar(s), fbar(s')
    uncertainty = following.std(dim=0, unbiased=False)  # U(s'), the members' population std
    return mean_next.clamp(0, 1) - mean_now.clamp(0, 1) - uncertainty_coef * uncertainty


def online_loss(
    expert_predictions: torch.Tensor, expert_labels: torch.Tensor, agent_predictions: torch.Tensor
) -> torch.Tensor:
    """Eq. 2, the online update: expert states regressed to their labels, the agent's states to 0:

        L = sum over members m of [ mean over b of (f_m(s^e_b) - y_b) ** 2  +  mean over a of f_m(s_a) ** 2 ]

    ``expert_predictions``: (M, B_e) on expert states with ``expert_labels`` (B_e,);
    ``agent_predictions``: (M, B_a) on agent states (B_a may differ from B_e). Returns a 0-dim
    tensor that gradients flow through.
    """
    return offline_loss(expert_predictions, expert_labels) + (agent_predictions**2).mean(dim=1).sum()


# --- given: Algorithm 1's reward source on the functions above (you need not change it) ---------


class HomeworkReward(GoalProximityReward):
    """The paper's reward source with this file's functions in place of the package's: labels by
    ``proximity_labels``, pretraining by ``offline_loss`` (Eq. 1), rewards by ``proximity_reward``
    (Eq. 5), the online update by ``online_loss`` (Eq. 2). The ensemble, its optimiser and the
    buffer of agent states are ``GoalProximityReward``'s. Plug it in with
    ``train(config, reward_source=HomeworkReward.for_config(config))``."""

    @classmethod
    def for_config(cls, config: TrainConfig) -> HomeworkReward:
        """The reward source of a goalprox ``config``: its demonstrations and settings, the
        ensemble initialised from ``config.seed`` (the same run every time)."""
        with torch.random.fork_rng():
            torch.manual_seed(config.seed)
            return cls(
                load_training_demos(config),
                config.proximity,
                torch.Generator().manual_seed(config.seed),
                horizon=config.max_steps,
                cut_agent_at_goal=config.cut_agent_at_goal,
            )

    def __init__(
        self,
        demos: Demonstrations,
        config: ProximityConfig,
        generator: torch.Generator,
        horizon: int,
        num_actions: int = 0,
        cut_agent_at_goal: bool = True,
    ) -> None:
        if (config.label_kind, config.clip, config.uncertainty_unbiased) != ("exp", True, False):
            raise ValueError("the homework's labels and Eq. 5 are the paper's: label_kind 'exp', clip, population std")
        super().__init__(demos, config, generator, horizon, num_actions, cut_agent_at_goal)
        lengths = [int(length) for length in demos.lengths]
        labels = [np.asarray(proximity_labels(length, config.delta), dtype=np.float32) for length in lengths]
        wrong = [(length, y.shape) for length, y in zip(lengths, labels) if y.shape != (length + 1,)]
        if wrong:
            raise ValueError(f"proximity_labels(length, delta) must have shape (length + 1,); got {wrong[0]}")
        self.expert_labels = torch.as_tensor(np.concatenate(labels))  # in the order of self.expert_states

    def pretrain(self) -> dict[str, float]:
        """Eq. 1 (``offline_loss``) for ``config.pretrain_epochs`` passes over the expert states,
        in shuffled minibatches of ``config.batch_size``, one Adam step each."""
        losses, size = [], self.config.batch_size
        for _ in range(self.config.pretrain_epochs):
            order = torch.randperm(len(self.expert_states), generator=self.generator)
            for start in range(0, len(order), size):
                index = order[start : start + size]
                loss = offline_loss(self.ensemble(self.expert_states[index]).float(), self.expert_labels[index])
                self._step(loss)
                losses.append(loss.item())
        per_epoch = -(-len(self.expert_states) // size)
        return {"proximity/pretrain_loss": float(np.mean(losses[-per_epoch:]))} if losses else {}

    def rewards(self, rollout: Rollout) -> tuple[torch.Tensor, dict[str, float]]:
        """Eq. 5 (``proximity_reward``) on every transition of the rollout, s_t and its true s_{t+1}:
        (T, N) rewards, and the mean proximity and uncertainty to log."""
        now, following = self._score_transitions(rollout)  # the members' predictions, each (M, T, N)
        rewards = proximity_reward(now, following, self.config.uncertainty_coef)
        return rewards - self.config.step_penalty, {
            "proximity/mean": now.mean(0).mean().item(),
            "proximity/uncertainty": following.std(0, unbiased=False).mean().item(),
        }

    def _online_loss(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Eq. 2 (``online_loss``) on one minibatch of expert states, their labels and agent states
        (``GoalProximityReward.update`` draws them and takes the Adam step)."""
        expert_pred, agent_pred = self.ensemble(batch["expert"]).float(), self.ensemble(batch["agent"]).float()
        return online_loss(expert_pred, batch["labels"], agent_pred), expert_pred, agent_pred


# Part 3's budget: 100 rollouts of 32 x 128 steps with the fast mode's settings. At the fast mode's own
# 299,008 steps learning has only just begun on NAVIGATION; by 409,600 it shows in every seed of the
# committed full runs (data/results/navigation/cov0.25/goalprox).
HOMEWORK_STEPS = 409_600


def homework_config(seed: int = 0) -> TrainConfig:
    """Part 3's run: NAVIGATION with the 25% demonstrations, the fast mode's settings
    (``TrainConfig.for_task("navigation", fast=True)``: an evaluation on 100 fixed episodes every
    6 policy updates) for ``HOMEWORK_STEPS`` environment steps."""
    return TrainConfig.for_task("navigation", fast=True, total_steps=HOMEWORK_STEPS, seed=seed)


def train_homework(config: TrainConfig | None = None, progress: bool = True) -> TrainResult:
    """Part 3: Algorithm 1 (``training.train``) with ``HomeworkReward``, by default on
    ``homework_config()``."""
    config = config or homework_config()
    return train(config, progress=progress, reward_source=HomeworkReward.for_config(config))
