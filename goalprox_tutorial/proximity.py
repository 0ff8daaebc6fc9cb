"""The goal proximity function: labels, ensemble, losses (Eqs. 1, 2, 6) and the reward (Eq. 5).

Introduced in ``notebooks/02_offline_proximity.ipynb`` (labels, Eq. 1, the ensemble) and
``notebooks/03_online_training.ipynb`` (Eq. 2, the reward, the online update).

Paper: Lee, Szot, Sun, Lim, NeurIPS 2021, Section 3 and Algorithm 1.

- Labels: expert state s_t of a trajectory ending at T gets y_t = delta^(T - t) (``kind="exp"``,
  delta = 0.95) or 1 - (T - t) / H (``kind="linear"``, floored at 0).
- Eq. 1 (offline): mean over expert states of (f(s_t) - y_t)^2.
- Eq. 2 (online): Eq. 1 + mean over agent states of f(s)^2 -- agent states are pushed to 0.
- Eq. 5 (reward): R(s, s') = clip(fbar(s'), 0, 1) - clip(fbar(s), 0, 1) - lambda * U(s'), with
  fbar the ensemble mean and U the members' standard deviation.
- Eq. 6 (ranking ablation): cross-entropy that ranks later expert states above earlier ones and
  expert states above agent states.
- ``GoalProximityReward``: all of it as Algorithm 1's reward source -- Eq. 1 as offline
  pretraining, Eq. 5 as the reward of every transition (s_t with its true s_{t+1}), Eq. 2 as the
  online update from a buffer of agent states.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from goalprox_tutorial.config import PROXIMITY_HEADS, ProximityConfig
from goalprox_tutorial.demos import Demonstrations
from goalprox_tutorial.networks import EnsembleNetwork, in_chunks, with_actions
from goalprox_tutorial.rollouts import (
    FinishedEpisodes,
    RewardSource,
    RingBuffer,
    Rollout,
    StateBuffer,
    evaluate_states,
)


def proximity_labels(length: int, delta: float = 0.95, kind: str = "exp", horizon: int | None = None) -> np.ndarray:
    """Proximity labels of the T + 1 states of a trajectory with ``length`` = T transitions.

    Returns float32 (T + 1,), the final (goal) state labelled 1.0. ``kind="exp"``:
    delta^(T - t). ``kind="linear"``: 1 - (T - t) / horizon, floored at 0 (needs ``horizon``,
    the episode length H; Table 3's "1/H" decrement).
    """
    if isinstance(length, bool) or not isinstance(length, numbers.Integral) or length < 0:
        raise ValueError(f"length must be an integer >= 0, got {length!r}")
    if isinstance(delta, bool) or not isinstance(delta, numbers.Real) or not 0.0 < delta <= 1.0:  # nan fails too
        raise ValueError(f"delta must be a finite number in (0, 1], got {delta!r}")
    if horizon is not None and (isinstance(horizon, bool) or not isinstance(horizon, numbers.Integral) or horizon < 1):
        raise ValueError(f"horizon must be an integer >= 1, got {horizon!r}")
    steps_to_goal = length - np.arange(length + 1)
    if kind == "exp":
        return (delta**steps_to_goal).astype(np.float32)
    if kind == "linear":
        if horizon is None:
            raise ValueError("linear labels need the episode horizon H >= 1, got None")
        return np.maximum(1.0 - steps_to_goal / horizon, 0.0).astype(np.float32)
    raise ValueError(f"unknown label kind {kind!r}; expected 'exp' or 'linear'")


def expert_states_and_labels(
    demos: Demonstrations, delta: float = 0.95, kind: str = "exp", horizon: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """All demonstration states stacked, (sum_i (T_i + 1), *state_shape), and their labels."""
    states = np.concatenate(demos.observations)
    labels = np.concatenate([proximity_labels(int(t), delta, kind, horizon) for t in demos.lengths])
    return states, labels


HEADS = PROXIMITY_HEADS  # defined in config, which checks ProximityConfig.head


class ProximityEnsemble(nn.Module):
    """f_phi: ``members`` proximity networks, all evaluated in one pass. (B, *state) -> (M, B).

    Linear outputs (no sigmoid): the mean is clipped to [0, 1] only inside the reward.
    On grid states the encoder is followed by ``head="paper"``: one hidden layer of 64, ReLU
    (appendix F.2), or ``head="code"``: the authors' code, 64 ReLU then 64 tanh and 64 tanh.
    Vector states use a 3-layer MLP with hidden 64, tanh (both heads).
    """

    def __init__(
        self, state_shape: tuple[int, ...], members: int = 5, encoder: str = "spatial", head: str = "paper"
    ) -> None:
        super().__init__()
        if head not in HEADS:
            raise ValueError(f"unknown proximity head {head!r}; expected one of {HEADS}")
        if len(state_shape) != 3:
            hidden, activation = (64, 64), nn.Tanh
        elif head == "paper":
            hidden, activation = (64,), nn.ReLU
        else:
            hidden, activation = (64, 64, 64), (nn.ReLU, nn.Tanh, nn.Tanh)
        self.net = EnsembleNetwork(state_shape, members, hidden=hidden, encoder=encoder, activation=activation)

    def forward(self, states: torch.Tensor) -> torch.Tensor:
        return self.net(states)


def offline_loss(predictions: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """Eq. 1: mean squared error to the labels, summed over members. predictions (M, B), labels (B,)."""
    return ((predictions - labels) ** 2).mean(dim=1).sum()


def online_loss(
    expert_predictions: torch.Tensor, expert_labels: torch.Tensor, agent_predictions: torch.Tensor
) -> torch.Tensor:
    """Eq. 2: Eq. 1 on expert states plus agent states regressed to 0, summed over members.

    expert_predictions (M, B_e), expert_labels (B_e,), agent_predictions (M, B_a).
    """
    return offline_loss(expert_predictions, expert_labels) + (agent_predictions**2).mean(dim=1).sum()


def ranking_loss_within(earlier: torch.Tensor, later: torch.Tensor) -> torch.Tensor:
    """Eq. 6, offline part: cross-entropy ranking the later state of each expert pair above the
    earlier one, -log sigmoid(f(later) - f(earlier)); predictions (M, B), summed over members."""
    return F.softplus(earlier - later).mean(dim=1).sum()


def ranking_loss(earlier: torch.Tensor, later: torch.Tensor, expert: torch.Tensor, agent: torch.Tensor) -> torch.Tensor:
    """Eq. 6: cross-entropy ranking later expert states above earlier ones (``earlier``, ``later``:
    predictions (M, B) on pairs from the same trajectory) and expert states above agent states
    (``expert``, ``agent``: (M, B)). Needs no delta."""
    return ranking_loss_within(earlier, later) + F.softplus(agent - expert).mean(dim=1).sum()


def proximity_rewards(
    mean_now: torch.Tensor,
    mean_next: torch.Tensor,
    std_next: torch.Tensor,
    uncertainty_coef: float,
    clip: bool = True,
) -> torch.Tensor:
    """Eq. 5: clip(fbar(s'), 0, 1) - clip(fbar(s), 0, 1) - lambda * U(s'); any matching shapes.

    ``clip=False`` uses the raw ensemble means (an ablation: the online update pushes agent
    states below 0, where the clipped reward is flat).
    """
    if clip:
        mean_now, mean_next = mean_now.clamp(0, 1), mean_next.clamp(0, 1)
    return mean_next - mean_now - uncertainty_coef * std_next


@dataclass(frozen=True)
class EnsembleStats:
    """Mean fbar and standard deviation U of the members' predictions, each (B,)."""

    mean: torch.Tensor
    std: torch.Tensor


def ensemble_stats(predictions: torch.Tensor, unbiased: bool = False) -> EnsembleStats:
    """fbar and U from member predictions (M, B). U is the std of the raw outputs: the population
    std, or with ``unbiased`` the sample std (divided by M - 1, as the authors' ``torch.std``)."""
    return EnsembleStats(predictions.mean(dim=0), predictions.std(dim=0, unbiased=unbiased))


def pretrain_offline(
    ensemble: ProximityEnsemble,
    optimizer: torch.optim.Optimizer,
    states: torch.Tensor,
    labels: torch.Tensor,
    epochs: int,
    batch_size: int,
    generator: torch.Generator,
) -> list[float]:
    """Offline pretraining (Algorithm 1, first stage): Eq. 1 for ``epochs`` passes over the
    expert ``states`` (N, *state) with their ``labels`` (N,). Returns the loss of every step."""
    losses = []
    for _ in range(epochs):
        order = torch.randperm(len(states), generator=generator)
        for start in range(0, len(states), batch_size):
            idx = order[start : start + batch_size]
            loss = offline_loss(ensemble(states[idx]).float(), labels[idx])
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            losses.append(loss.item())
    return losses


# --- the reward source of Algorithm 1 ------------------------------------------------------------


class GoalProximityReward(RewardSource):
    """The paper's reward source: a goal proximity ensemble trained on Eq. 1, then Eq. 2, giving
    the reward of Eq. 5 (with ``config.loss="ranking"``: trained on Eq. 6 instead, the
    paper's ranking ablation; the reward is the same Eq. 5 on its outputs).

    Agent states enter a FIFO buffer (``config.agent_buffer_size``); every agent state is labelled 0.
    Only states the agent acted in are added (not the final goal state of a successful episode,
    which the expert labels say is proximity 1), and, as in the authors' code, agent trajectories
    are cut at their first success: on MAZE2D, whose episodes go on at the goal, the states after
    the ball first reached it stay out of the buffer (``cut_agent_at_goal``).
    """

    RESUME_CONSTANT = ("expert_states", "expert_labels", "pair_starts")  # from the demonstrations

    def __init__(
        self,
        demos: Demonstrations,
        config: ProximityConfig,
        generator: torch.Generator,
        horizon: int,
        num_actions: int = 0,
        cut_agent_at_goal: bool = True,
    ) -> None:
        """``horizon``: the episode length H (linear labels); ``num_actions``: of a discrete task
        (the one-hot width of its actions, for ``config.action_input``)."""
        self.config, self.generator, self.cut_agent_at_goal = config, generator, cut_agent_at_goal
        states, labels = expert_states_and_labels(demos.without_actions(), config.delta, config.label_kind, horizon)
        self.num_actions = num_actions
        self.expert_states = torch.as_tensor(states)
        if config.action_input:  # the ablation f(s, a): the expert's actions, none after s_T
            self.expert_states = self._expert_state_actions(demos)
        self.expert_labels = torch.as_tensor(labels)
        # Eq. 6's expert pairs: index i with s_i, s_{i+1} consecutive states of one demonstration
        last = np.cumsum(np.asarray(demos.lengths) + 1) - 1  # index of each demonstration's last state
        self.pair_starts = torch.as_tensor(np.setdiff1d(np.arange(len(states) - 1), last))
        self.ensemble = ProximityEnsemble(
            tuple(self.expert_states.shape[1:]), config.ensemble_size, config.encoder, config.head
        )
        self.optimizer = torch.optim.Adam(self.ensemble.parameters(), lr=config.lr, fused=True)
        self.agent_buffer = StateBuffer(config.agent_buffer_size)
        whole_episodes = config.agent_data == "episodes" or config.with_success
        self.episodes = FinishedEpisodes() if whole_episodes else None
        # with_success: the agent's successful episodes' states and their labels, as the expert's
        self.successes = RingBuffer(config.agent_buffer_size) if config.with_success else None
        self.horizon = horizon

    def pretrain(self) -> dict[str, float]:
        """Eq. 1 for ``config.pretrain_epochs`` epochs over the expert states (none: the ablation); with
        ``config.loss="ranking"`` Eq. 6's within-demonstration ranking over the expert pairs."""
        if self.config.pretrain_epochs == 0:
            return {}
        if self.config.loss == "ranking":
            return self._pretrain_ranking()
        losses = pretrain_offline(
            self.ensemble,
            self.optimizer,
            self.expert_states,
            self.expert_labels,
            self.config.pretrain_epochs,
            self.config.batch_size,
            self.generator,
        )
        if self.config.online_lr:  # Eq. 2 at its own learning rate, with the same Adam moments
            for group in self.optimizer.param_groups:
                group["lr"] = self.config.online_lr
        steps_per_epoch = -(-len(self.expert_states) // self.config.batch_size)
        return {"proximity/pretrain_loss": float(np.mean(losses[-steps_per_epoch:]))}

    def _expert_state_actions(self, demos: Demonstrations) -> torch.Tensor:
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
        """f's inputs for s_t and the true s_{t+1} of every transition, (T, N, *input) each. With
        action input: (s_t, a_t) and (s_{t+1}, a_{t+1}), a_{t+1} the action taken next in the same
        episode; none where the episode ended or the rollout stops."""
        states, following = rollout.states, rollout.next_states()
        if not self.config.action_input:
            return states, following
        steps, envs = rollout.actions.shape[:2]
        next_actions = torch.cat([rollout.actions[1:], torch.zeros_like(rollout.actions[:1])])
        next_valid = ~rollout.dones.clone()
        next_valid[-1] = False
        acted = torch.ones(steps * envs, dtype=torch.bool)
        now = with_actions(states.flatten(0, 1), rollout.actions.flatten(0, 1), acted, self.num_actions)
        nxt = with_actions(following.flatten(0, 1), next_actions.flatten(0, 1), next_valid.flatten(), self.num_actions)
        return now.reshape(steps, envs, *now.shape[1:]), nxt.reshape(steps, envs, *nxt.shape[1:])

    @torch.no_grad()
    def _score(self, inputs: torch.Tensor, chunk: int = 256) -> torch.Tensor:
        """The ensemble on inputs (T, N, *input), in chunks: (M, T, N)."""
        flat = inputs.flatten(0, 1)
        scores = in_chunks(self.ensemble, flat, chunk, dim=-1).float()
        return scores.reshape(len(scores), *inputs.shape[:2])

    def _pretrain_ranking(self) -> dict[str, float]:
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
        return {"proximity/pretrain_loss": float(np.mean(losses[-steps_per_epoch:]))}

    def _step(self, loss: torch.Tensor) -> None:
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()

    def rewards(self, rollout: Rollout) -> tuple[torch.Tensor, dict[str, float]]:
        """Eq. 5 for every transition, evaluated on s_t and the true s_{t+1}, minus the config's
        ``step_penalty``: (T, N) rewards and their logs."""
        if self.config.action_input:
            now, following = (self._score(x) for x in self._inputs(rollout))  # each (M, T, N)
        else:  # each state scored once
            now, following = evaluate_states(self.ensemble, rollout)  # each (M, T, N)
        unbiased = self.config.uncertainty_unbiased
        stats_now, stats_next = ensemble_stats(now, unbiased), ensemble_stats(following, unbiased)
        rewards = proximity_rewards(
            stats_now.mean, stats_next.mean, stats_next.std, self.config.uncertainty_coef, self.config.clip
        )
        rewards = rewards - self.config.step_penalty  # 0 but on HAND ROTATE (config.ProximityConfig)
        return rewards, {
            "proximity/mean": stats_now.mean.mean().item(),
            "proximity/uncertainty": stats_next.std.mean().item(),
        }

    def update(self, rollout: Rollout) -> dict[str, float]:
        """Eq. 2: one pass over ``config.online_samples`` expert and agent states in minibatches (none
        while the buffer is empty, or holds fewer than that when drawing without replacement)."""
        if not self.config.online_update:  # the ablation: the offline function is never updated
            return {}
        kept = rollout.for_reward_learning(self.cut_agent_at_goal)
        if self.successes is not None:
            self._add_episodes_by_outcome(rollout, kept)
        elif self.episodes is not None:
            self.agent_buffer.add(self.episodes.add(rollout, kept))  # whole finished episodes
        else:
            self.agent_buffer.add(self._inputs(rollout)[0][kept])  # (K, *input), time-major
        count, batch = self.config.online_samples, self.config.batch_size
        replace = self.config.agent_sample_replacement
        if self.agent_buffer.size < (1 if replace else count):
            return {}
        expert_inputs, expert_labels = self._expert_side(count)
        agent_states = self.agent_buffer.sample(count, self.generator, replace)
        ranking = self.config.loss == "ranking"
        if ranking:  # Eq. 6 online: as many expert pairs, each ranked within, and expert above agent
            pair_idx = self.pair_starts[torch.randint(len(self.pair_starts), (count,), generator=self.generator)]
        losses, expert_means, agent_means = [], [], []
        for start in range(0, count, batch):
            expert_pred = self.ensemble(expert_inputs[start : start + batch]).float()
            agent_pred = self.ensemble(agent_states[start : start + batch]).float()
            if ranking:
                i = pair_idx[start : start + batch]
                earlier, later = self.ensemble(self.expert_states[i]).float(), self.ensemble(self.expert_states[i + 1])
                loss = ranking_loss(earlier, later.float(), expert_pred, agent_pred)
            else:
                loss = online_loss(expert_pred, expert_labels[start : start + batch], agent_pred)
            self._step(loss)
            losses.append(loss.item())
            expert_means.append(expert_pred.mean().item())
            agent_means.append(agent_pred.mean().item())
        return {
            "proximity/loss": float(np.mean(losses)),
            "proximity/expert_prediction": float(np.mean(expert_means)),
            "proximity/agent_prediction": float(np.mean(agent_means)),
        }

    def _expert_side(self, count: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Eq. 2's ``count`` expert-side inputs (count, *input) and labels (count,): demonstration
        states, and with ``with_success`` up to half of them the agent's successful episodes' states,
        as the authors' code mixes them (all of those while it holds fewer than half)."""
        total = len(self.expert_states)
        if self.config.expert_sample_replacement:
            index = torch.randint(total, (count,), generator=self.generator)
        else:
            index = torch.randperm(total, generator=self.generator)[:count]
        states, labels = self.expert_states[index], self.expert_labels[index]
        if self.successes is None or self.successes.size == 0:
            return states, labels
        taken = min(count // 2, self.successes.size)
        agent = self.successes.sample(taken, self.generator, replace=False)
        order = torch.randperm(count, generator=self.generator)  # the two kinds shuffled together
        return (
            torch.cat([states[: count - taken], agent["states"]])[order],
            torch.cat([labels[: count - taken], agent["labels"]])[order],
        )

    def _add_episodes_by_outcome(self, rollout: Rollout, kept: torch.Tensor) -> None:
        """``with_success``: each episode that ended in ``rollout`` goes, whole, to the successes with
        the expert's labels delta^(T - t) if it succeeded, else to the agent buffer (labelled 0),
        its final state s_T only with ``agent_data="episodes"``."""
        config = self.config
        for states, success, with_final in self.episodes.finished(rollout, kept):
            if success and with_final:
                labels = proximity_labels(len(states) - 1, config.delta, config.label_kind, self.horizon)
                self.successes.add(states=states, labels=torch.as_tensor(labels))
            elif config.agent_data == "episodes" or not with_final:
                self.agent_buffer.add(states)
            else:
                self.agent_buffer.add(states[:-1])  # the states it acted in

    def state_dict(self) -> dict[str, Any]:
        return {"ensemble": self.ensemble.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.ensemble.load_state_dict(state["ensemble"])
