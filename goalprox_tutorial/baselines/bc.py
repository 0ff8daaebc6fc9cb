"""Behavioural cloning (BC; Pomerleau 1991): supervised learning of the expert's actions, with no
environment interaction (a learning-from-demonstration baseline: it reads the actions).

Introduced in ``notebooks/03b_baselines.ipynb``; ``python -m goalprox_tutorial train --method bc`` runs it. BCO
(``bco.py``) reuses ``clone`` with inferred actions. Settings, and why:

- Policy: PPO's ``ppo.ActorCritic`` with the run's policy settings (``config.policy``),
  so every method acts through the same network; only its action distribution is trained.
- Loss: cross-entropy -log pi(a|s) on the expert's (s, a) (negative log-likelihood for a Gaussian).
- 80/20 split by *trajectory* (appendix F.3; ``bc.validation_fraction``), not by transition: the
  steps of one trajectory are near-duplicates, so a transition split would leak validation data
  into training.
- Trained until the validation loss stops falling (appendix F.3; the authors' BC had no early
  stopping): at most ``bc.max_epochs`` = 200 epochs, stopped after ``bc.patience`` = 5 epochs
  without a new minimum, and the weights of the best epoch (epoch 0 = the starting weights) are
  restored.
- Adam, lr 3e-4 (``bc.lr``; the paper gives none, this is Table 2's PPO rate), batch 32
  (``bc.batch_size``, Table 3's NAVIGATION batch).
- Evaluation: once, on the same fixed episodes as every method (200; the paper used 1,000), in a
  single ``metrics.csv`` row at env_steps 0.
"""

from __future__ import annotations

import copy
import os
from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch
from tqdm.auto import tqdm

from goalprox_tutorial.baselines.common import expert_transitions
from goalprox_tutorial.config import TrainConfig
from goalprox_tutorial.devices import device_of
from goalprox_tutorial.ppo import ActorCritic
from goalprox_tutorial.runs import TrainResult, load_training_demos, start_run
from goalprox_tutorial.tasks import get_task


def policy_network(config: TrainConfig) -> ActorCritic:
    """The PPO methods' policy network, with the settings of ``config``."""
    spec = get_task(config.task)
    return ActorCritic(
        spec.state_shape,
        spec.action_space,
        encoder=config.policy.encoder,
        shared_encoder=config.policy.shared_encoder,
        normalize_obs=config.policy.normalize_obs,
        heads=config.policy.heads,
    )


def split_by_trajectory(num_trajectories: int, validation_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Sorted trajectory indices for training and for validation; a random ``validation_fraction``
    of the trajectories (at least one, and at least one left to train on) validates."""
    if not 0.0 < validation_fraction < 1.0:
        raise ValueError(f"validation_fraction must be in (0, 1), got {validation_fraction}")
    if num_trajectories < 2:
        raise ValueError(f"splitting needs at least 2 demonstrations, got {num_trajectories}")
    order = np.random.default_rng(seed).permutation(num_trajectories)
    count = min(max(1, round(validation_fraction * num_trajectories)), num_trajectories - 1)
    return np.sort(order[count:]), np.sort(order[:count])


def action_log_likelihood(model: ActorCritic, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """log pi(a|s) for states (B, *state) and actions (B,) or (B, action_dim): (B,)."""
    log_prob = model.distribution(states).log_prob(actions)
    return log_prob if model.discrete else log_prob.sum(-1)


@dataclass(frozen=True)
class CloningResult:
    history: list[dict[str, float]]  # per epoch (0 = before training): epoch, train_loss, validation_loss
    best_epoch: int
    best_validation_loss: float


def behavioural_cloning(
    model: ActorCritic,
    train_states: torch.Tensor,
    train_actions: torch.Tensor,
    validation_states: torch.Tensor,
    validation_actions: torch.Tensor,
    lr: float,
    batch_size: int,
    patience: int,
    max_epochs: int,
    generator: torch.Generator,
    progress: bool = False,
) -> CloningResult:
    """Minimise -log pi(a|s) on the training pairs (N, *state), (N,) until the validation loss
    has not fallen for ``patience`` epochs; ``model`` ends with the weights of its best epoch."""

    @torch.no_grad()
    def validation_loss(chunk: int = 256) -> float:
        total = sum(
            action_log_likelihood(model, validation_states[i : i + chunk], validation_actions[i : i + chunk]).sum()
            for i in range(0, len(validation_states), chunk)
        )
        return -float(total) / len(validation_states)

    optimizer = torch.optim.Adam(model.parameters(), lr=lr)
    best_loss, best_epoch, best_weights = validation_loss(), 0, copy.deepcopy(model.state_dict())
    history = [{"epoch": 0, "train_loss": float("nan"), "validation_loss": best_loss}]
    for epoch in tqdm(range(1, max_epochs + 1), desc="behavioural cloning", unit="epoch", disable=not progress):
        order = torch.randperm(len(train_states), generator=generator)
        losses = []
        for start in range(0, len(order), batch_size):
            idx = order[start : start + batch_size]
            loss = -action_log_likelihood(model, train_states[idx], train_actions[idx]).mean()
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            losses.append(loss.item())
        loss = validation_loss()
        history.append({"epoch": epoch, "train_loss": float(np.mean(losses)), "validation_loss": loss})
        if loss < best_loss:
            best_loss, best_epoch, best_weights = loss, epoch, copy.deepcopy(model.state_dict())
        elif epoch - best_epoch >= patience:
            break
    model.load_state_dict(best_weights)
    return CloningResult(history, best_epoch, best_loss)


def clone(
    model: ActorCritic,
    states: torch.Tensor,
    actions: torch.Tensor,
    trajectory: torch.Tensor,
    split: tuple[np.ndarray, np.ndarray],
    config: TrainConfig,
    generator: torch.Generator,
    progress: bool = False,
) -> dict[str, float]:
    """BC of ``model`` on transitions (K, *state), (K,) of trajectories ``trajectory`` (K,), split
    by trajectory into (training, validation) indices ``split``, with ``config``'s settings, on the
    model's device. Returns the logs of the best epoch, keyed ``bc/...``."""
    device = device_of(model)
    states, actions = states.to(device), actions.to(device)
    train_mask = torch.isin(trajectory, torch.as_tensor(split[0])).to(device)
    validation_mask = torch.isin(trajectory, torch.as_tensor(split[1])).to(device)
    if config.policy.normalize_obs:  # statistics of the training states, frozen from then on
        model.obs_rms.update(states[train_mask].float())
    result = behavioural_cloning(
        model,
        states[train_mask],
        actions[train_mask],
        states[validation_mask],
        actions[validation_mask],
        config.bc.lr,
        config.bc.batch_size,
        config.bc.patience,
        config.bc.max_epochs,
        generator,
        progress,
    )
    best = result.history[result.best_epoch]
    return {
        "bc/epochs": len(result.history) - 1,
        "bc/best_epoch": result.best_epoch,
        "bc/train_loss": best["train_loss"],
        "bc/validation_loss": best["validation_loss"],
    }


def train_bc(
    config: TrainConfig,
    out_dir: str | os.PathLike | None = None,
    progress: bool = True,
    on_evaluation: Callable[[dict[str, float]], bool | None] | None = None,
    command: str = "goalprox_tutorial.baselines.bc.train_bc(...)",
) -> TrainResult:
    """BC on the run's demonstrations, evaluated once; writes the files of ``training.train``."""
    run = start_run(config, out_dir, command, on_evaluation)
    demos = load_training_demos(config)
    if demos.actions is None:
        raise ValueError(f"BC needs the expert's actions; {config.demos_path()} has none")
    expert = expert_transitions(demos)
    split = split_by_trajectory(len(demos), config.bc.validation_fraction, config.seed)
    model = policy_network(config).to(run.device)
    with run.autocast:
        logs = clone(model, expert.states, expert.actions, expert.trajectory, split, config, run.generator, progress)
    run.evaluate(model, 0, logs)  # no environment interaction
    return run.finish(model, {})
