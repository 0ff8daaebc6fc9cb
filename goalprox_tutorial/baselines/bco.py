"""Behavioural cloning from observation, BCO(alpha) (Torabi, Warnell and Stone 2018).

Introduced in ``notebooks/03b_baselines.ipynb``; ``python -m goalprox_tutorial train --method bco`` runs it.
Learning from observation: the demonstrations' actions are removed (``demos.without_actions()``). The agent
learns an inverse dynamics model I(a | s, s') from its own transitions, labels the demonstrations
with the actions it infers, and clones those (``bc.clone``):

    play a uniformly random policy for bco_pre_steps steps, training I on its transitions
    repeat while the step budget lasts:
        infer a_t = argmax_a I(a | s_t, s_{t+1}) for every demonstration step
        BC on the inferred actions (warm start, 80/20 by trajectory, early stopping); evaluate
        play the current policy for alpha * bco_pre_steps steps, training I on its transitions

Settings, and why:

- I reads what GAIfO's discriminator reads, (s, s') stacked on the channel axis, through the same
  network (CNN encoder ``proximity_encoder`` + hidden 64) with one output per action
  (``common.ActionNetwork``); cross-entropy, Adam lr 1e-3 (``bco_inverse_lr``), batch 256
  (``bco_inverse_batch_size``): a supervised problem with plenty of fresh data.
- Pairs (s, s') are consecutive steps of one environment with the true s' (``Rollout.next_states``);
  the authors' BCO paired states of different parallel environments.
- I is trained on every rollout once, as it arrives, continuing from its previous weights: the
  dynamics never change, so earlier rounds' data has been learnt, and the cost of a round stays
  proportional to its steps (storing 200k pairs would take 0.6 GB).
- ``bco_pre_steps`` = 200k, ``bco_alpha`` = 0.2 (alpha is a fraction of the pre-demonstration
  steps, as in the original): rounds of 40k steps, about one PPO evaluation interval (40,960), so
  the curve is sampled like the PPO methods'. Steps run in whole rollouts of
  ``num_envs`` x ``num_steps``; every step, random or not, counts in the budget ``total_steps``.
  alpha = 0 is BCO(0): one round, the rest of the budget unused.
- A move into a wall leaves s' = s and its action unidentifiable; the expert never makes one.
"""

from __future__ import annotations

import math
import os
from typing import Callable

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from tqdm.auto import tqdm

from goalprox_tutorial.baselines.bc import clone, policy_network, split_by_trajectory
from goalprox_tutorial.baselines.common import (
    ActionNetwork,
    expert_transitions,
    in_chunks,
    stack_pairs,
)
from goalprox_tutorial.evaluation import Policy
from goalprox_tutorial.tasks import get_task, make_env
from goalprox_tutorial.training import TrainConfig, TrainResult, collect_rollout, load_training_demos, start_run


class UniformPolicy:
    """Uniformly random actions (BCO's first round); ``act`` as ``ppo.ActorCritic.act``."""

    def __init__(self, num_actions: int) -> None:
        self.num_actions = num_actions

    def act(self, states: torch.Tensor, deterministic: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        actions = torch.randint(self.num_actions, (len(states),))
        return actions, torch.full((len(states),), -math.log(self.num_actions))


class InverseDynamics(nn.Module):
    """I(a | s, s'): action logits (B, A) for states and next states (B, *state)."""

    def __init__(self, state_shape: tuple[int, ...], num_actions: int, encoder: str = "spatial") -> None:
        super().__init__()
        self.network = ActionNetwork((*state_shape[:-1], 2 * state_shape[-1]), num_actions, encoder)

    def forward(self, states: torch.Tensor, next_states: torch.Tensor) -> torch.Tensor:
        return self.network(stack_pairs(states, next_states))

    def infer(self, states: torch.Tensor, next_states: torch.Tensor) -> torch.Tensor:
        """The most likely action of each transition, (B,)."""
        return in_chunks(lambda pairs: self.network(pairs).argmax(-1), stack_pairs(states, next_states))


def moved(states: torch.Tensor, next_states: torch.Tensor) -> torch.Tensor:
    """(B,) bool: s' differs from s, i.e. the action is identifiable from (s, s')."""
    return (states != next_states).flatten(1).any(1)


def inverse_update(
    model: InverseDynamics, optimizer: torch.optim.Optimizer, states: torch.Tensor, actions: torch.Tensor,
    next_states: torch.Tensor, batch_size: int, generator: torch.Generator,
) -> tuple[float, float]:
    """One pass of cross-entropy over transitions (K, *state), (K,), (K, *state) in random
    minibatches. Returns the mean loss and the accuracy on identifiable moves of each minibatch
    before its step (so on data the model had not seen)."""
    order = torch.randperm(len(states), generator=generator)
    losses, correct, count = [], 0, 0
    for start in range(0, len(order), batch_size):
        idx = order[start : start + batch_size]
        logits = model(states[idx], next_states[idx])
        loss = F.cross_entropy(logits, actions[idx])
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
        identifiable = moved(states[idx], next_states[idx])
        correct += int((logits.argmax(-1) == actions[idx])[identifiable].sum())
        count += int(identifiable.sum())
    return float(np.mean(losses)), correct / max(count, 1)


def train_bco(
    config: TrainConfig, out_dir: str | os.PathLike | None = None, progress: bool = True,
    on_evaluation: Callable[[dict[str, float]], bool | None] | None = None,
    command: str = "goalprox_tutorial.baselines.bco.train_bco(...)",
) -> TrainResult:
    """BCO(alpha) within ``config.total_steps`` environment steps; writes the files of ``training.train``."""
    if config.bco_pre_steps < 1 or config.bco_alpha < 0:
        raise ValueError(f"BCO needs bco_pre_steps >= 1 and bco_alpha >= 0, got {config.bco_pre_steps}, "
                         f"{config.bco_alpha}")
    run = start_run(config, out_dir, command, on_evaluation)
    demos = load_training_demos(config).without_actions()  # learning from observation
    expert = expert_transitions(demos)
    split = split_by_trajectory(len(demos), config.bc_validation_fraction, config.seed)
    spec = get_task(config.task)
    env = make_env(config.task, num_envs=config.num_envs, **config.env_params())
    obs, _ = env.reset(seed=config.seed * 10_000)
    model = policy_network(config)
    inverse = InverseDynamics(spec.state_shape, spec.num_actions, config.proximity_encoder)
    optimizer = torch.optim.Adam(inverse.parameters(), lr=config.bco_inverse_lr)

    steps_per_rollout = config.num_envs * config.num_steps
    budget = config.total_steps // steps_per_rollout  # in rollouts
    round_rollouts, done = math.ceil(config.bco_pre_steps / steps_per_rollout), 0
    explorer: Policy = UniformPolicy(spec.num_actions)
    run.evaluate(model, 0, {})
    bar = tqdm(total=budget * steps_per_rollout, desc=f"bco {config.task}", unit="step", unit_scale=True,
               disable=not progress)
    while round_rollouts > 0 and done < budget:
        round_rollouts = min(round_rollouts, budget - done)  # the last round may be cut short
        losses, accuracies, successes, episodes = [], [], 0, 0
        with run.autocast:
            for _ in range(round_rollouts):  # play, and train I on each rollout as it arrives
                rollout, obs = collect_rollout(env, explorer, obs, config.num_steps)
                loss, accuracy = inverse_update(
                    inverse, optimizer, rollout.states.flatten(0, 1), rollout.actions.flatten(),
                    rollout.next_states().flatten(0, 1), config.bco_inverse_batch_size, run.generator,
                )
                losses.append(loss)
                accuracies.append(accuracy)
                successes, episodes = successes + int(rollout.terminated.sum()), episodes + int(rollout.dones.sum())
                bar.update(steps_per_rollout)
            done += round_rollouts
            inferred = inverse.infer(expert.states, expert.next_states)
            logs = clone(model, expert.states, inferred, expert.trajectory, split, config, run.generator)
        logs = {
            "train/success_rate": successes / max(episodes, 1), "train/episodes": episodes,
            "bco/inverse_loss": float(np.mean(losses)), "bco/inverse_accuracy": float(np.mean(accuracies)),
            **logs,
        }
        if run.evaluate(model, done * steps_per_rollout, logs):
            break
        explorer = model
        round_rollouts = math.ceil(config.bco_alpha * config.bco_pre_steps / steps_per_rollout)
    bar.close()
    return run.finish(model, {"inverse_dynamics": inverse.state_dict()})
