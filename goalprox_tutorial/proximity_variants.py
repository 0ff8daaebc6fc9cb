"""The paper's ablations of goal proximity and the authors' code's variants of it, each a mixin that
overrides one piece of ``proximity.GoalProximityReward`` (the paper's method, which has no switch).

``make_goal_proximity(config, ...)`` builds the class a ``ProximityConfig`` asks for: the paper's
own when it asks for none, else the variants' mixins in front of it (their pieces compose: the
authors' whole agent episodes drawn without replacement, Eq. 6 on f(s, a), ...).

| mixin | setting | what it changes |
|---|---|---|
| ``NoOnlineUpdate`` | ``online_update=False`` | Eq. 2 never runs: the offline function only (Figure 8) |
| ``RankingLoss`` | ``loss="ranking"`` | Eq. 6 instead of Eqs. 1-2 (Figure 9) |
| ``ActionInput`` | ``action_input=True`` | f(s, a) with the expert's actions (Figure 10) |
| ``WholeEpisodes`` | ``agent_data="episodes"`` | Eq. 2's agent data: finished episodes with s_T (authors' code) |
| ``WithSuccess`` | ``with_success=True`` | successful agent episodes labelled as the expert's (``--pf-with-success``) |
| ``ExpertWithoutReplacement`` | ``expert_sample_replacement=False`` | expert states drawn without replacement |
| ``OwnOnlineLearningRate`` | ``online_lr > 0`` | Eq. 2 at a learning rate of its own |

The settings of Eq. 5 itself (``clip``, ``uncertainty_unbiased``, ``uncertainty_coef``,
``step_penalty``) and of the data (``agent_sample_replacement``, ``delta``, ``label_kind``) are
arguments of the paper's class, not variants.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from goalprox_tutorial.config import ProximityConfig
from goalprox_tutorial.demos import Demonstrations
from goalprox_tutorial.networks import in_chunks, with_actions
from goalprox_tutorial.proximity import GoalProximityReward, proximity_labels, ranking_loss, ranking_loss_within
from goalprox_tutorial.rollouts import FinishedEpisodes, RingBuffer, Rollout


class NoOnlineUpdate:
    """Figure 8's ablation: the offline function of Eq. 1 is never updated."""

    HANDLES = ("online_update",)

    def update(self, rollout: Rollout) -> dict[str, float]:
        return {}


class RankingLoss:
    """Figure 9's ablation, Eq. 6: pretraining ranks the later state of each pair of consecutive
    expert states above the earlier one; online, as many expert pairs again, and expert states
    above agent states. Needs no delta (the reward is the same Eq. 5 on its outputs)."""

    HANDLES = ("loss",)

    RESUME_CONSTANT = (*GoalProximityReward.RESUME_CONSTANT, "pair_starts")

    def __init__(self, demos: Demonstrations, config: ProximityConfig, *args: Any, **kwargs: Any) -> None:
        super().__init__(demos, config, *args, **kwargs)
        # index i with s_i, s_{i+1} consecutive states of one demonstration
        last = np.cumsum(np.asarray(demos.lengths) + 1) - 1  # index of each demonstration's last state
        self.pair_starts = torch.as_tensor(np.setdiff1d(np.arange(len(self.expert_states) - 1), last))

    def pretrain(self) -> dict[str, float]:
        batch, losses = self.config.batch_size, []
        for _ in range(self.config.pretrain_epochs):
            order = self.pair_starts[torch.randperm(len(self.pair_starts), generator=self.generator)]
            for start in range(0, len(order), batch):
                i = order[start : start + batch]
                loss = ranking_loss_within(
                    self.ensemble(self.expert_states[i]).float(), self.ensemble(self.expert_states[i + 1]).float()
                )
                self._step(loss)
                losses.append(loss.item())
        steps_per_epoch = -(-len(self.pair_starts) // batch)
        return {"proximity/pretrain_loss": float(np.mean(losses[-steps_per_epoch:]))} if losses else {}

    def _online_batch(self, count: int) -> dict[str, torch.Tensor]:
        batch = super()._online_batch(count)
        pairs = self.pair_starts[torch.randint(len(self.pair_starts), (count,), generator=self.generator)]
        return {**batch, "pairs": pairs}

    def _online_loss(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        expert_pred, agent_pred = self.ensemble(batch["expert"]).float(), self.ensemble(batch["agent"]).float()
        i = batch["pairs"]
        earlier, later = self.ensemble(self.expert_states[i]).float(), self.ensemble(self.expert_states[i + 1]).float()
        return ranking_loss(earlier, later, expert_pred, agent_pred), expert_pred, agent_pred


class ActionInput:
    """Figure 10's ablation f(s, a): each state with the action taken in it (one-hot on a discrete
    task), expert states with the expert's actions; none after an episode's last state."""

    HANDLES = ("action_input",)

    def _expert_inputs(self, demos: Demonstrations, states: torch.Tensor) -> torch.Tensor:
        if demos.actions is None:
            raise ValueError("the action-input ablation f(s, a) needs demonstrations with actions")
        inputs = []
        for observations, actions in zip(demos.observations, demos.actions):
            acts = torch.as_tensor(np.asarray(actions))
            acts = torch.cat([acts, torch.zeros_like(acts[:1])])  # a placeholder after s_T, masked out
            valid = torch.arange(len(acts)) < len(acts) - 1
            inputs.append(with_actions(torch.as_tensor(observations), acts, valid, self.num_actions))
        return torch.cat(inputs)

    def _inputs(self, rollout: Rollout) -> tuple[torch.Tensor, torch.Tensor]:
        """f's inputs (s_t, a_t) and (s_{t+1}, a_{t+1}) of every transition, (T, N, *input) each, a_{t+1}
        the action taken next in the same episode; none where the episode ended or the rollout stops."""
        states, following = rollout.states, rollout.next_states()
        steps, envs = rollout.actions.shape[:2]
        next_actions = torch.cat([rollout.actions[1:], torch.zeros_like(rollout.actions[:1])])
        next_valid = ~rollout.dones.clone()
        next_valid[-1] = False
        acted = torch.ones(steps * envs, dtype=torch.bool, device=states.device)
        now = with_actions(states.flatten(0, 1), rollout.actions.flatten(0, 1), acted, self.num_actions)
        nxt = with_actions(following.flatten(0, 1), next_actions.flatten(0, 1), next_valid.flatten(), self.num_actions)
        return now.reshape(steps, envs, *now.shape[1:]), nxt.reshape(steps, envs, *nxt.shape[1:])

    @torch.no_grad()
    def _score(self, inputs: torch.Tensor, chunk: int = 256) -> torch.Tensor:
        """The ensemble on inputs (T, N, *input), in chunks: (M, T, N)."""
        scores = in_chunks(self.ensemble, inputs.flatten(0, 1), chunk, dim=-1).float()
        return scores.reshape(len(scores), *inputs.shape[:2])

    def _score_transitions(self, rollout: Rollout) -> tuple[torch.Tensor, torch.Tensor]:
        now, following = self._inputs(rollout)
        return self._score(now), self._score(following)

    def _store_agent_states(self, rollout: Rollout, kept: torch.Tensor) -> None:
        self.agent_buffer.add(self._inputs(rollout)[0][kept])


class WholeEpisodes:
    """The authors' agent data for Eq. 2: whole finished episodes, their final state s_T included
    (for a successful episode, the goal-reached state), all labelled 0."""

    HANDLES = ("agent_data",)

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.episodes = FinishedEpisodes()

    def _store_agent_states(self, rollout: Rollout, kept: torch.Tensor) -> None:
        self.agent_buffer.add(self.episodes.add(rollout, kept))


class WithSuccess:
    """The authors' ``--pf-with-success``: each finished agent episode that succeeded is labelled as
    a demonstration, delta^(T - t) with s_T at 1, and kept in a FIFO of its own; up to half of
    Eq. 2's expert-side states are drawn from it (all of it while it holds fewer, as the authors'
    ``mix_data``). Only the other episodes' states go to the agent buffer, labelled 0 (with their
    final state under ``agent_data="episodes"``)."""

    HANDLES = ("with_success", "agent_data")

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.episodes = FinishedEpisodes()
        self.successes = RingBuffer(self.config.agent_buffer_size)  # states, labels

    def _store_agent_states(self, rollout: Rollout, kept: torch.Tensor) -> None:
        config = self.config
        for states, success, with_final in self.episodes.finished(rollout, kept):
            if success and with_final:
                labels = proximity_labels(len(states) - 1, config.delta, config.label_kind, self.horizon)
                self.successes.add(states=states, labels=torch.as_tensor(labels).to(states.device))
            elif config.agent_data == "episodes" or not with_final:
                self.agent_buffer.add(states)
            else:
                self.agent_buffer.add(states[:-1])  # the states it acted in

    def _expert_side(self, count: int) -> tuple[torch.Tensor, torch.Tensor]:
        states, labels = super()._expert_side(count)
        if self.successes.size == 0:
            return states, labels
        taken = min(count // 2, self.successes.size)
        agent = self.successes.sample(taken, self.generator, replace=False)
        order = torch.randperm(count, generator=self.generator)  # the two kinds shuffled together
        return (
            torch.cat([states[: count - taken], agent["states"]])[order],
            torch.cat([labels[: count - taken], agent["labels"]])[order],
        )


class ExpertWithoutReplacement:
    """The authors' draw of Eq. 2's expert states: without replacement."""

    HANDLES = ("expert_sample_replacement",)

    def _expert_index(self, count: int) -> torch.Tensor:
        return torch.randperm(len(self.expert_states), generator=self.generator)[:count]


class OwnOnlineLearningRate:
    """Eq. 2 at ``config.online_lr`` instead of pretraining's ``config.lr`` (the same Adam moments)."""

    HANDLES = ("online_lr",)

    def pretrain(self) -> dict[str, float]:
        logs = super().pretrain()
        for group in self.optimizer.param_groups:
            group["lr"] = self.config.online_lr
        return logs


# the order the mixins go in front of GoalProximityReward
MIXINS = (
    NoOnlineUpdate,
    RankingLoss,
    ActionInput,
    WithSuccess,
    WholeEpisodes,
    ExpertWithoutReplacement,
    OwnOnlineLearningRate,
)


def variant_mixins(config: ProximityConfig) -> tuple[type, ...]:
    """The mixins ``config`` asks for: those whose first HANDLES setting it sets away from the paper's
    (``GoalProximityReward.PAPER``), in ``MIXINS``' order. ``WithSuccess`` takes care of
    ``agent_data`` too, so with it ``WholeEpisodes`` is not needed."""
    differs = {name for name, paper in GoalProximityReward.PAPER.items() if getattr(config, name) != paper}
    if "with_success" in differs:
        differs.discard("agent_data")
    return tuple(mixin for mixin in MIXINS if mixin.HANDLES[0] in differs)


_CLASSES: dict[tuple[type, ...], type] = {}


def goal_proximity_class(config: ProximityConfig) -> type[GoalProximityReward]:
    """``GoalProximityReward``, or a class of it with the mixins ``config`` asks for in front."""
    mixins = variant_mixins(config)
    if not mixins:
        return GoalProximityReward
    if mixins not in _CLASSES:
        name = "".join(m.__name__ for m in mixins) + "GoalProximityReward"
        _CLASSES[mixins] = type(name, (*mixins, GoalProximityReward), {"__module__": __name__})
    return _CLASSES[mixins]


def make_goal_proximity(
    demos: Demonstrations, config: ProximityConfig, generator: torch.Generator, horizon: int, **kwargs: Any
) -> GoalProximityReward:
    """The goal proximity reward source ``config`` asks for (``GoalProximityReward``'s arguments)."""
    return goal_proximity_class(config)(demos, config, generator, horizon, **kwargs)
