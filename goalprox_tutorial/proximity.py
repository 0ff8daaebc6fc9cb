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
from goalprox_tutorial.networks import EnsembleNetwork
from goalprox_tutorial.rollouts import RewardSource, Rollout, StateBuffer, evaluate_states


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
        order = torch.randperm(len(states), generator=generator).to(states.device)  # CPU draws, any device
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
    """The paper's reward source: a goal proximity ensemble pretrained on Eq. 1, updated online by
    Eq. 2 after every policy update, and rewarding each transition by Eq. 5.

    Agent states enter a FIFO buffer (``config.agent_buffer_size``), every one labelled 0. Only
    states the agent acted in are added (not the final goal state of a successful episode, which the
    expert labels say is proximity 1), and, as in the authors' code, agent trajectories are cut at
    their first success: on MAZE2D, whose episodes go on at the goal, the states after the ball
    first reached it stay out of the buffer (``cut_agent_at_goal``).

    The paper's ablations and the authors' code's variants (ranking loss, f(s, a), whole agent
    episodes, ...) override one of the ``_`` methods each, in ``proximity_variants.py``;
    ``proximity_variants.make_goal_proximity(config, ...)`` builds the class a config asks for.
    """

    RESUME_CONSTANT = ("expert_states", "expert_labels")  # from the demonstrations
    # the paper's value of each setting a variant changes; a variant's mixin lists the ones it HANDLES
    PAPER = {
        "online_update": True,
        "loss": "regression",
        "action_input": False,
        "agent_data": "acted",
        "with_success": False,
        "expert_sample_replacement": True,
        "online_lr": 0.0,
    }

    def __init__(
        self,
        demos: Demonstrations,
        config: ProximityConfig,
        generator: torch.Generator,
        horizon: int,
        num_actions: int = 0,
        cut_agent_at_goal: bool = True,
        device: torch.device | str = "cpu",
    ) -> None:
        """``horizon``: the episode length H (linear labels); ``num_actions``: of a discrete task
        (the one-hot width of its actions, for the f(s, a) variant); ``device``: of the ensemble, the
        expert states and every update (the rollouts' device). The generator stays on the CPU."""
        self._check_variants(config)
        self.config, self.generator, self.horizon, self.num_actions = config, generator, horizon, num_actions
        self.cut_agent_at_goal = cut_agent_at_goal
        states, labels = expert_states_and_labels(demos.without_actions(), config.delta, config.label_kind, horizon)
        self.expert_states = self._expert_inputs(demos, torch.as_tensor(states)).to(device)  # (N_e, *input)
        self.expert_labels = torch.as_tensor(labels).to(device)  # (N_e,)
        self.ensemble = ProximityEnsemble(
            tuple(self.expert_states.shape[1:]), config.ensemble_size, config.encoder, config.head
        ).to(device)
        self.optimizer = torch.optim.Adam(self.ensemble.parameters(), lr=config.lr, fused=True)
        self.agent_buffer = StateBuffer(config.agent_buffer_size)

    def pretrain(self) -> dict[str, float]:
        """Eq. 1 for ``config.pretrain_epochs`` epochs over the expert states."""
        losses = pretrain_offline(
            self.ensemble,
            self.optimizer,
            self.expert_states,
            self.expert_labels,
            self.config.pretrain_epochs,
            self.config.batch_size,
            self.generator,
        )
        steps_per_epoch = -(-len(self.expert_states) // self.config.batch_size)
        return {"proximity/pretrain_loss": float(np.mean(losses[-steps_per_epoch:]))} if losses else {}

    def rewards(self, rollout: Rollout) -> tuple[torch.Tensor, dict[str, float]]:
        """Eq. 5 for every transition, on s_t and the true s_{t+1}, less the config's constant
        ``step_penalty`` (0 but on HAND ROTATE): (T, N) rewards and their logs."""
        now, following = self._score_transitions(rollout)  # each (M, T, N)
        unbiased = self.config.uncertainty_unbiased
        stats_now, stats_next = ensemble_stats(now, unbiased), ensemble_stats(following, unbiased)
        rewards = proximity_rewards(
            stats_now.mean, stats_next.mean, stats_next.std, self.config.uncertainty_coef, self.config.clip
        )
        return rewards - self.config.step_penalty, {
            "proximity/mean": stats_now.mean.mean().item(),
            "proximity/uncertainty": stats_next.std.mean().item(),
        }

    def update(self, rollout: Rollout) -> dict[str, float]:
        """Eq. 2: the rollout's agent states into the buffer, then one pass over
        ``config.online_samples`` expert and agent states in minibatches of ``config.batch_size``
        (none while the buffer is empty, or holds fewer than that when drawing without replacement)."""
        self._store_agent_states(rollout, rollout.for_reward_learning(self.cut_agent_at_goal))
        count, size = self.config.online_samples, self.config.batch_size
        if self.agent_buffer.size < (1 if self.config.agent_sample_replacement else count):
            return {}
        batch = self._online_batch(count)
        logs: dict[str, list[float]] = {"loss": [], "expert_prediction": [], "agent_prediction": []}
        for start in range(0, count, size):
            loss, expert_pred, agent_pred = self._online_loss({k: v[start : start + size] for k, v in batch.items()})
            self._step(loss)
            for name, value in zip(logs, (loss, expert_pred.mean(), agent_pred.mean())):
                logs[name].append(value.item())
        return {f"proximity/{name}": float(np.mean(values)) for name, values in logs.items()}

    def _check_variants(self, config: ProximityConfig) -> None:
        """Raise if ``config`` asks for a variant this class lacks: built by hand from such a config,
        the paper's class would silently run the paper's method instead."""
        handled = {name for cls in type(self).__mro__ for name in vars(cls).get("HANDLES", ())}
        missing = [name for name, paper in self.PAPER.items() if getattr(config, name) != paper and name not in handled]
        if missing:
            raise ValueError(
                f"this ProximityConfig sets {missing} away from the paper's, which {type(self).__name__} does not "
                "implement; build it with proximity_variants.make_goal_proximity(demos, config, generator, horizon)"
            )

    # --- the pieces a variant overrides -----------------------------------------------------------

    def _expert_inputs(self, demos: Demonstrations, states: torch.Tensor) -> torch.Tensor:
        """f's inputs for the demonstration states (N_e, *state): the states themselves."""
        return states

    def _score_transitions(self, rollout: Rollout) -> tuple[torch.Tensor, torch.Tensor]:
        """The ensemble on s_t and on the true s_{t+1} of every transition: (M, T, N) each."""
        return evaluate_states(self.ensemble, rollout)

    def _store_agent_states(self, rollout: Rollout, kept: torch.Tensor) -> None:
        """Add the states the agent acted in, where ``kept`` (T, N), to the buffer (time-major)."""
        self.agent_buffer.add(rollout.states[kept])

    def _expert_index(self, count: int) -> torch.Tensor:
        """``count`` indices into the expert states, drawn with replacement."""
        return torch.randint(len(self.expert_states), (count,), generator=self.generator)

    def _online_batch(self, count: int) -> dict[str, torch.Tensor]:
        """One update's data: ``count`` expert states with their labels, ``count`` agent states."""
        expert, labels = self._expert_side(count)
        agent = self.agent_buffer.sample(count, self.generator, self.config.agent_sample_replacement)
        return {"expert": expert, "labels": labels, "agent": agent}

    def _expert_side(self, count: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Eq. 2's expert-side inputs (count, *input) and labels (count,)."""
        index = self._expert_index(count)
        return self.expert_states[index], self.expert_labels[index]

    def _online_loss(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Eq. 2 on one minibatch of ``_online_batch``: the loss and the predictions (M, B) on the
        expert and on the agent states."""
        expert_pred, agent_pred = self.ensemble(batch["expert"]).float(), self.ensemble(batch["agent"]).float()
        return online_loss(expert_pred, batch["labels"], agent_pred), expert_pred, agent_pred

    def _step(self, loss: torch.Tensor) -> None:
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()

    def state_dict(self) -> dict[str, Any]:
        return {"ensemble": self.ensemble.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.ensemble.load_state_dict(state["ensemble"])
