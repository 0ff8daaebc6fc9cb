"""Behavioural cloning from observation, BCO(alpha) (Torabi, Warnell and Stone 2018).

Introduced in ``notebooks/03b_baselines.ipynb``; ``python -m goalprox_tutorial train --method bco`` runs it.
Learning from observation: the demonstrations' actions are removed (``demos.without_actions()``). The agent
learns an inverse dynamics model I(a | s, s') from its own transitions, labels the demonstrations
with the actions it infers, and clones those (``bc.clone``):

    play a uniformly random policy for bco.pre_steps steps, training I on its transitions
    repeat while the step budget lasts:
        infer a_t = argmax_a I(a | s_t, s_{t+1}) for every demonstration step (continuous: I's prediction)
        BC on the inferred actions (warm start, 80/20 by trajectory, early stopping); evaluate
        play the current policy for alpha * bco.pre_steps steps, training I on its transitions

Settings, and why:

- I reads what GAIfO's discriminator reads, (s, s') stacked on the channel axis, through the same
  network (CNN encoder ``bco.inverse_encoder`` + hidden 64) with one output per action
  (``common.ActionNetwork``); cross-entropy, Adam lr 1e-3 (``bco.inverse_lr``), batch 256
  (``bco.inverse_batch_size``): a supervised problem with plenty of fresh data.
- Pairs (s, s') are consecutive steps of one environment with the true s' (``Rollout.next_states``);
  the authors' BCO paired states of different parallel environments.
- I is trained on every rollout once, as it arrives, continuing from its previous weights: the
  dynamics never change, so earlier rounds' data has been learnt, and the cost of a round stays
  proportional to its steps (storing 200k pairs would take 0.6 GB).
- ``bco.pre_steps`` = 200k, ``bco.alpha`` = 0.2 (alpha is a fraction of the pre-demonstration
  steps, as in the original): rounds of 40k steps, about one PPO evaluation interval (40,960), so
  the curve is sampled like the PPO methods'. Steps run in whole rollouts of
  ``num_envs`` x ``num_steps``; every step, random or not, counts in the budget ``total_steps``.
  alpha = 0 is BCO(0): one round, the rest of the budget unused.
- A move into a wall leaves s' = s and its action unidentifiable; the expert never makes one.
- Continuous actions (MAZE2D, FETCH): I predicts the action itself (MLP 64-64 on (s, s')), trained
  by squared error to the action as executed (clipped to [-1, 1]); the first round explores
  uniformly in [-1, 1]^d, and BC then fits the Gaussian policy to the inferred actions.
"""

from __future__ import annotations

import math
import os
from typing import Callable

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from tqdm.auto import tqdm

from goalprox_tutorial.baselines.bc import clone, policy_network, split_by_trajectory
from goalprox_tutorial.baselines.common import (
    ActionNetwork,
    expert_transitions,
    stack_pairs,
)
from goalprox_tutorial.config import TrainConfig
from goalprox_tutorial.evaluation import Policy
from goalprox_tutorial.networks import in_chunks
from goalprox_tutorial.rollouts import collect_rollout
from goalprox_tutorial.runs import TrainResult, load_training_demos, start_run
from goalprox_tutorial.tasks import get_task, make_env


class UniformPolicy:
    """Uniformly random actions over ``action_space`` (BCO's first round), drawn on ``device`` (where
    a rollout then keeps them); ``act`` as ``ppo.ActorCritic.act``: discrete (B,) int64, continuous
    (B, action_dim) in the box."""

    def __init__(self, action_space: gym.Space, device: torch.device | str = "cpu") -> None:
        self.action_space, self.device = action_space, torch.device(device)

    def act(self, states: torch.Tensor, deterministic: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        space, count, device = self.action_space, len(states), self.device
        if isinstance(space, gym.spaces.Discrete):
            actions = torch.randint(int(space.n), (count,), device=device)
            return actions, torch.full((count,), -math.log(space.n), device=device)
        low, high = torch.as_tensor(space.low).to(device), torch.as_tensor(space.high).to(device)
        actions = low + (high - low) * torch.rand(count, *space.shape, device=device)
        return actions, torch.full((count,), -float(torch.log(high - low).sum()), device=device)


class InverseDynamics(nn.Module):
    """I(a | s, s') for states and next states (B, *state): action logits (B, A) for a discrete
    ``action_space``, the predicted action (B, action_dim) for a continuous one."""

    def __init__(self, state_shape: tuple[int, ...], action_space: gym.Space, encoder: str = "spatial") -> None:
        super().__init__()
        self.discrete = isinstance(action_space, gym.spaces.Discrete)
        outputs = int(action_space.n) if self.discrete else int(action_space.shape[0])
        self.network = ActionNetwork((*state_shape[:-1], 2 * state_shape[-1]), outputs, encoder)
        if not self.discrete:
            self.register_buffer("low", torch.as_tensor(action_space.low))
            self.register_buffer("high", torch.as_tensor(action_space.high))

    def forward(self, states: torch.Tensor, next_states: torch.Tensor) -> torch.Tensor:
        return self.network(stack_pairs(states, next_states))

    def executed(self, actions: torch.Tensor) -> torch.Tensor:
        """The actions as the environment applied them: continuous ones clipped to the box."""
        return actions if self.discrete else torch.clamp(actions, self.low, self.high)

    def infer(self, states: torch.Tensor, next_states: torch.Tensor) -> torch.Tensor:
        """The most likely action of each transition: (B,) discrete, (B, action_dim) continuous."""

        def predict(pairs: torch.Tensor) -> torch.Tensor:
            outputs = self.network(pairs)
            return outputs.argmax(-1) if self.discrete else self.executed(outputs)

        return in_chunks(predict, stack_pairs(states, next_states))


def moved(states: torch.Tensor, next_states: torch.Tensor) -> torch.Tensor:
    """(B,) bool: s' differs from s, i.e. the action is identifiable from (s, s')."""
    return (states != next_states).flatten(1).any(1)


def inverse_update(
    model: InverseDynamics,
    optimizer: torch.optim.Optimizer,
    states: torch.Tensor,
    actions: torch.Tensor,
    next_states: torch.Tensor,
    batch_size: int,
    generator: torch.Generator,
) -> dict[str, float]:
    """One pass over transitions (K, *state), (K,) or (K, action_dim), (K, *state) in random
    minibatches: cross-entropy for discrete actions, squared error to the executed (clipped)
    action for continuous ones. Returns ``loss``, the mean loss, and for discrete actions
    ``accuracy`` on identifiable moves of each minibatch before its step (data the model had not seen)."""
    order = torch.randperm(len(states), generator=generator)
    targets = model.executed(actions)
    losses, correct, count = [], 0, 0
    for start in range(0, len(order), batch_size):
        idx = order[start : start + batch_size]
        outputs = model(states[idx], next_states[idx])
        if model.discrete:
            loss = F.cross_entropy(outputs, targets[idx])
        else:
            loss = F.mse_loss(outputs, targets[idx].float(), reduction="none").sum(-1).mean()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
        if model.discrete:
            identifiable = moved(states[idx], next_states[idx])
            correct += int((outputs.argmax(-1) == targets[idx])[identifiable].sum())
            count += int(identifiable.sum())
    logs = {"loss": float(np.mean(losses))}
    if model.discrete:
        logs["accuracy"] = correct / max(count, 1)
    return logs


def train_bco(
    config: TrainConfig,
    out_dir: str | os.PathLike | None = None,
    progress: bool = True,
    on_evaluation: Callable[[dict[str, float]], bool | None] | None = None,
    command: str = "goalprox_tutorial.baselines.bco.train_bco(...)",
) -> TrainResult:
    """BCO(alpha) within ``config.total_steps`` environment steps; writes the files of ``training.train``."""
    if config.bco.pre_steps < 1 or config.bco.alpha < 0:
        raise ValueError(
            f"BCO needs bco.pre_steps >= 1 and bco.alpha >= 0, got {config.bco.pre_steps}, {config.bco.alpha}"
        )
    run = start_run(config, out_dir, command, on_evaluation)
    demos = load_training_demos(config).without_actions()  # learning from observation
    expert = expert_transitions(demos)
    expert_states, expert_next_states = expert.states.to(run.device), expert.next_states.to(run.device)
    split = split_by_trajectory(len(demos), config.bc.validation_fraction, config.seed)
    spec = get_task(config.task)
    env = make_env(config.task, num_envs=config.num_envs, **config.env_params())
    obs, _ = env.reset(seed=config.seed * 10_000)
    model = policy_network(config).to(run.device)
    inverse = InverseDynamics(spec.state_shape, spec.action_space, config.bco.inverse_encoder).to(run.device)
    optimizer = torch.optim.Adam(inverse.parameters(), lr=config.bco.inverse_lr)

    steps_per_rollout = config.num_envs * config.num_steps
    budget = config.total_steps // steps_per_rollout  # in rollouts
    round_rollouts, done = math.ceil(config.bco.pre_steps / steps_per_rollout), 0
    explorer: Policy = UniformPolicy(spec.action_space, run.device)
    run.evaluate(model, 0, {})
    bar = tqdm(
        total=budget * steps_per_rollout, desc=f"bco {config.task}", unit="step", unit_scale=True, disable=not progress
    )
    while round_rollouts > 0 and done < budget:
        round_rollouts = min(round_rollouts, budget - done)  # the last round may be cut short
        inverse_logs, successes, episodes = [], 0, 0
        with run.autocast:
            for _ in range(round_rollouts):  # play, and train I on each rollout as it arrives
                rollout, obs = collect_rollout(env, explorer, obs, config.num_steps)
                inverse_logs.append(
                    inverse_update(
                        inverse,
                        optimizer,
                        rollout.states.flatten(0, 1),
                        rollout.actions.flatten(0, 1),
                        rollout.next_states().flatten(0, 1),
                        config.bco.inverse_batch_size,
                        run.generator,
                    )
                )
                successes, episodes = successes + int(rollout.terminated.sum()), episodes + int(rollout.dones.sum())
                bar.update(steps_per_rollout)
            done += round_rollouts
            inferred = inverse.infer(expert_states, expert_next_states)
            logs = clone(model, expert_states, inferred, expert.trajectory, split, config, run.generator)
        logs = {
            "train/success_rate": successes / max(episodes, 1),
            "train/episodes": episodes,
            **{f"bco/inverse_{key}": float(np.mean([entry[key] for entry in inverse_logs])) for key in inverse_logs[0]},
            **logs,
        }
        if run.evaluate(model, done * steps_per_rollout, logs):
            break
        explorer = model
        round_rollouts = math.ceil(config.bco.alpha * config.bco.pre_steps / steps_per_rollout)
    bar.close()
    return run.finish(model, {"inverse_dynamics": inverse.state_dict()})
