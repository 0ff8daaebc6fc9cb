"""What the baselines share: expert transitions, a network with one output per action, and the
plumbing of a run that does not go through ``training.train`` (BC, BCO, SQIL).

Those runs write the same files as ``training.train`` -- ``config.json`` at the start,
``metrics.csv`` after every evaluation, ``checkpoint.pt`` (state dicts only) and ``final.json``
(``training.final_summary``, with provenance) at the end, each atomically -- and evaluate with
the same ``evaluation.goal_completion`` on the same fixed episodes.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch
from torch import nn

from goalprox_tutorial.artifacts import atomic_write, provenance
from goalprox_tutorial.demos import Demonstrations, load_demos
from goalprox_tutorial.evaluation import Policy, goal_completion
from goalprox_tutorial.networks import EnsembleMLP, GridEncoder
from goalprox_tutorial.training import RewardSource, TrainConfig, TrainResult, final_summary, write_metrics

# --- data -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ExpertTransitions:
    """All demonstration transitions stacked, K = sum_i T_i of them.

    states, next_states (K, *state); actions (K,) or None (learning from observation);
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
        actions=None if demos.actions is None else torch.as_tensor(np.concatenate(demos.actions)).long(),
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


@torch.no_grad()
def in_chunks(fn: Callable[[torch.Tensor], torch.Tensor], inputs: torch.Tensor, chunk: int = 256) -> torch.Tensor:
    """``fn`` over ``inputs`` (B, ...) in cache-sized chunks, without gradients; outputs stacked on dim 0."""
    return torch.cat([fn(inputs[i : i + chunk]) for i in range(0, len(inputs), chunk)])


# --- runs -------------------------------------------------------------------------------------


@dataclass
class Run:
    """A run in progress: its config, output directory (or None), precision context, random
    generator, provenance at the start, clock, and the metric rows logged so far."""

    config: TrainConfig
    out: Path | None
    autocast: contextlib.AbstractContextManager
    generator: torch.Generator
    started: dict[str, Any]
    start_time: float
    on_evaluation: Callable[[dict[str, float]], bool | None] | None
    metrics: list[dict[str, float]]

    def evaluate(self, policy: Policy, env_steps: int, logs: dict[str, float]) -> bool:
        """Goal completion of ``policy`` (stochastic and deterministic) as ``training.train``
        measures it; logs a row, rewrites ``metrics.csv``, returns True if asked to stop."""
        env_params = {"max_steps": self.config.max_steps, "coverage": 1.0}
        episodes, seed = self.config.eval_episodes, self.config.seed
        with self.autocast:
            stochastic = goal_completion(policy, self.config.task, env_params, episodes, False, seed)
            greedy = goal_completion(policy, self.config.task, env_params, episodes, True, seed)
        row = {
            "env_steps": env_steps,
            "wall_time_s": round(time.perf_counter() - self.start_time, 2),
            "goal_completion": stochastic,
            "goal_completion_deterministic": greedy,
            **logs,
        }
        self.metrics.append(row)
        if self.out is not None:
            write_metrics(self.out / "metrics.csv", self.metrics)
        return self.on_evaluation is not None and bool(self.on_evaluation(row))

    def finish(self, model: nn.Module, checkpoint: dict[str, Any]) -> TrainResult:
        """Write ``checkpoint.pt`` (``{"policy": model, **checkpoint, "config"}``, state dicts
        only) and ``final.json``; return the result."""
        result = TrainResult(model, RewardSource(), self.metrics, self.config)
        if self.out is not None:
            buffer = io.BytesIO()
            torch.save({"policy": model.state_dict(), **checkpoint, "config": self.config.to_dict()}, buffer)
            atomic_write(self.out / "checkpoint.pt", buffer.getvalue())
            summary = final_summary(result, self.started)
            atomic_write(self.out / "final.json", json.dumps(summary, indent=2) + "\n")
        return result


def start_run(
    config: TrainConfig, out_dir: str | os.PathLike | None, command: str,
    on_evaluation: Callable[[dict[str, float]], bool | None] | None,
) -> Run:
    """Validate, seed and set threads as ``training.train`` does; write ``config.json``."""
    config.validate()
    torch.set_num_threads(config.torch_threads or os.cpu_count() or 1)
    torch.manual_seed(config.seed)
    autocast = (  # no weight cache: the weights change inside the region (see training.train)
        torch.autocast("cpu", dtype=torch.bfloat16, cache_enabled=False)
        if config.precision == "bf16" else contextlib.nullcontext()
    )
    out = Path(out_dir) if out_dir is not None else None
    started = provenance(command)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write(out / "config.json", json.dumps(config.to_dict(), indent=2) + "\n")
    return Run(
        config, out, autocast, torch.Generator().manual_seed(config.seed), started, time.perf_counter(),
        on_evaluation, [],
    )


def load_training_demos(config: TrainConfig) -> Demonstrations:
    """The run's demonstrations (``config.demos_path()``), checked to be at ``config.coverage``."""
    demos = load_demos(config.demos_path(), task=config.task)
    if demos.metadata["params"].get("coverage") != config.coverage:
        raise ValueError(
            f"{config.demos_path()} holds demonstrations at coverage "
            f"{demos.metadata['params'].get('coverage')}, expected {config.coverage}"
        )
    return demos

