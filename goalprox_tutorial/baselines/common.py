"""What the baselines share: expert transitions, a network with one output per action, and the
step loop's beginning and end for the trainers without PPO.

BC, BCO, SQIL, GoalGAIL and DDPG + HER do not go through ``training.train``'s loop, but they use
its run plumbing (``runs.start_run``), so they write the same files and evaluate on the same
episodes; the step-by-step trainers (SQIL, GoalGAIL, DDPG + HER) also resume as it does
(``start_steps``, ``evaluate_if_due``, ``finish_steps``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import torch
from torch import nn
from tqdm.auto import tqdm

from goalprox_tutorial.config import TrainConfig
from goalprox_tutorial.demos import Demonstrations
from goalprox_tutorial.evaluation import Policy
from goalprox_tutorial.networks import EnsembleMLP, GridEncoder
from goalprox_tutorial.resume import remove_resume_state, resume_point, save_point
from goalprox_tutorial.rollouts import RingBuffer, Rollout
from goalprox_tutorial.runs import Run, TrainResult

# --- data -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ExpertTransitions:
    """All demonstration transitions stacked, K = sum_i T_i of them.

    states, next_states (K, *state); actions (K,) or (K, action_dim), or None (learning from observation);
    terminal (K,) bool: the step that reached the goal; trajectory (K,) the demonstration index.
    """

    states: torch.Tensor
    next_states: torch.Tensor
    actions: torch.Tensor | None
    terminal: torch.Tensor
    trajectory: torch.Tensor


def expert_transitions(demos: Demonstrations) -> ExpertTransitions:
    """(s_t, a_t, s_{t+1}) of every demonstration, pairs always inside one trajectory. The
    demonstrations end at their goal, so they are already cut at the first goal-reached step."""
    lengths = demos.lengths
    ends = np.cumsum(lengths)
    terminal = np.zeros(int(lengths.sum()), dtype=bool)
    terminal[ends - 1] = True
    return ExpertTransitions(
        states=torch.as_tensor(np.concatenate([o[:-1] for o in demos.observations])),
        next_states=torch.as_tensor(np.concatenate([o[1:] for o in demos.observations])),
        actions=None if demos.actions is None else _action_tensor(np.concatenate(demos.actions)),
        terminal=torch.as_tensor(terminal),
        trajectory=torch.as_tensor(np.repeat(np.arange(len(demos)), lengths)),
    )


def stack_pairs(states: torch.Tensor, next_states: torch.Tensor) -> torch.Tensor:
    """(s, s') as one input (B, *state[:-1], 2 * state[-1]): grids stacked on the channel axis."""
    return torch.cat([states, next_states], dim=-1)


# --- networks ---------------------------------------------------------------------------------


class ActionNetwork(nn.Module):
    """One output per action: (B, *input_shape) -> (B, outputs). The discriminator's network with
    a wider last layer: on grids the CNN encoder (``networks.GridEncoder``) + hidden 64 (ReLU), on
    vectors an MLP with hidden 64-64 (tanh), appendix F.2. BCO's inverse model and SQIL's Q use it."""

    def __init__(self, input_shape: tuple[int, ...], outputs: int, encoder: str = "spatial") -> None:
        super().__init__()
        if len(input_shape) == 3:
            self.encoder: nn.Module | None = GridEncoder(input_shape, encoder)
            self.head = EnsembleMLP(1, self.encoder.features, (64,), outputs, nn.ReLU)
        else:
            self.encoder = None
            self.head = EnsembleMLP(1, input_shape[0], (64, 64), outputs, nn.Tanh)

    def forward(self, inputs: torch.Tensor) -> torch.Tensor:
        features = self.encoder(inputs) if self.encoder is not None else inputs.float()[None]
        return self.head(features)[0].float()


def _action_tensor(actions: np.ndarray) -> torch.Tensor:
    """Discrete actions as int64 (K,), continuous ones as float32 (K, action_dim)."""
    tensor = torch.as_tensor(actions)
    return tensor.long() if np.issubdtype(actions.dtype, np.integer) else tensor.float()


# --- SQIL's replay (discrete and continuous) -----------------------------------------------------


class TransitionBuffer(RingBuffer):
    """``RingBuffer`` of the last ``capacity`` transitions, all with the same ``reward``."""

    def __init__(self, capacity: int, reward: float) -> None:
        super().__init__(capacity)
        self.reward = reward

    def add(
        self, states: torch.Tensor, actions: torch.Tensor, next_states: torch.Tensor, terminated: torch.Tensor
    ) -> None:
        """Append transitions: states, next_states (B, *state), actions (B,), terminated (B,) bool."""
        super().add(states=states, actions=actions, next_states=next_states, terminated=terminated)

    def sample(self, count: int, generator: torch.Generator) -> dict[str, torch.Tensor]:
        """``count`` transitions drawn uniformly, with ``rewards`` (count,) on their device."""
        sampled = super().sample(count, generator)
        return {**sampled, "rewards": torch.full((count,), self.reward, device=sampled["states"].device)}


def balanced_batch(
    expert: TransitionBuffer, agent: TransitionBuffer, batch_size: int, generator: torch.Generator
) -> dict[str, torch.Tensor]:
    """``batch_size`` transitions, the first half from the expert replay (reward 1), the rest from
    the agent's (reward 0)."""
    halves = expert.sample(batch_size // 2, generator), agent.sample(batch_size - batch_size // 2, generator)
    return {name: torch.cat([halves[0][name], halves[1][name]]) for name in halves[0]}


# --- the step loop of the off-policy trainers (SQIL, GoalGAIL) -----------------------------------


@dataclass
class StepLogs:
    """What an off-policy trainer logs between two evaluations: the values of each update and the
    outcomes of the training episodes that ended."""

    values: dict[str, list[float]] = field(default_factory=dict)
    successes: int = 0
    episodes: int = 0

    def add(self, logs: dict[str, float]) -> None:
        for name, value in logs.items():
            self.values.setdefault(name, []).append(value)

    def count(self, rollout: Rollout) -> None:
        self.successes += int(rollout.terminated.sum())
        self.episodes += int(rollout.dones.sum())

    def flush(self) -> dict[str, float]:
        """The means since the last flush, the training episodes' success rate and count; then reset."""
        logs = {name: float(np.mean(values)) for name, values in self.values.items() if values}
        logs |= {"train/success_rate": self.successes / max(self.episodes, 1), "train/episodes": self.episodes}
        self.values, self.successes, self.episodes = {}, 0, 0
        return logs


def evaluate_if_due(
    run: Run,
    model: Policy,
    config: TrainConfig,
    step: int,
    logs: StepLogs,
    parts: Callable[[], dict[str, Any]] | None = None,
) -> bool:
    """After batched step ``step`` (of ``num_envs`` environment steps each): evaluate when the run
    crossed a multiple of ``eval_interval * num_envs * num_steps`` environment steps (as the PPO
    methods) or took its last step, then save the trainer's ``parts()`` to resume from
    (``resume.save_point``). Returns True to stop (``on_evaluation`` asked to)."""
    every = config.eval_interval * config.num_envs * config.num_steps
    env_steps = step * config.num_envs
    last = step == config.total_steps // config.num_envs
    if env_steps // every > (env_steps - config.num_envs) // every or last:
        stop = run.evaluate(model, env_steps, logs.flush())
        if parts is not None and not stop and not last:
            save_point(run, parts(), step)
        return stop
    return False


def start_steps(
    run: Run, parts: Callable[[], dict[str, Any]], model: Policy, config: TrainConfig, progress: bool
) -> tuple[dict[str, Any], int, tqdm]:
    """Begin the step loop of a trainer without PPO (GoalGAIL, DDPG + HER, SQIL): load ``run``'s
    ``resume.pt`` into the trainer's ``parts()``, or on a fresh run evaluate the untrained ``model``
    and save the first resume point. Returns the parts as resumed (those not loaded in place are new
    objects: take them from here), the batched step reached, and a progress bar over the run's
    environment steps."""
    resumed = parts()
    done = resume_point(run, resumed)
    if not run.metrics:
        run.evaluate(model, 0, {})
        save_point(run, parts(), 0)
    batched_steps = config.total_steps // config.num_envs
    bar = tqdm(
        total=batched_steps * config.num_envs,
        initial=done * config.num_envs,
        desc=f"{config.method} {config.task}",
        unit="step",
        unit_scale=True,
        disable=not progress,
    )
    return resumed, done, bar


def finish_steps(run: Run, bar: tqdm, model: Policy, extras: dict[str, Any]) -> TrainResult:
    """End the step loop of ``start_steps``: close its bar, write the run's final files
    (``Run.finish``, ``extras`` saved beside the policy) and remove its resume point."""
    bar.close()
    result = run.finish(model, extras)
    remove_resume_state(run.out)
    return result
