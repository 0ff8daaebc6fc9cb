"""A run's plumbing, shared by every trainer (Algorithm 1 and the baselines without PPO):
validation, threads, device, seeding and precision (``start_run``), evaluations logged to
``metrics.csv``, and the final files (``checkpoint.pt``, ``final.json`` with provenance and the
sha256 of ``checkpoint.pt``, which ``load_checkpoint`` checks before it unpickles anything).
"""

from __future__ import annotations

import contextlib
import csv
import datetime
import hashlib
import io
import json
import os
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable

import torch

from goalprox_tutorial.artifacts import atomic_write, provenance
from goalprox_tutorial.config import TrainConfig
from goalprox_tutorial.demos import Demonstrations, load_demos
from goalprox_tutorial.devices import on_cpu, resolve_device
from goalprox_tutorial.evaluation import FetchPickProbe, Policy, check_seeds_apart, goal_completion
from goalprox_tutorial.rollouts import RewardSource
from goalprox_tutorial.tasks import get_task, navigation
from goalprox_tutorial.tasks.fetch import physics

CHECKPOINT_FILE = "checkpoint.pt"
FINAL_FILE = "final.json"


@dataclass
class TrainResult:
    model: torch.nn.Module  # ActorCritic; sqil.SoftQNetwork for SQIL
    reward_source: RewardSource
    metrics: list[dict[str, float]]
    config: TrainConfig


def write_metrics(path: Path, metrics: list[dict[str, float]]) -> None:
    columns = list(dict.fromkeys(key for row in metrics for key in row))
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns)
    writer.writeheader()
    writer.writerows(metrics)
    atomic_write(path, buffer.getvalue())


@dataclass
class Run:
    """A run in progress (made by ``start_run``): its config, output directory (or None), device
    (``config.device`` resolved), precision context, random generator (on the CPU whatever the device:
    the same draws everywhere), provenance at the start, clock, and the metric rows logged so far.
    ``train`` and the baselines without PPO evaluate and finish through it."""

    config: TrainConfig
    out: Path | None
    device: torch.device
    autocast: contextlib.AbstractContextManager
    generator: torch.Generator
    started: dict[str, Any]
    start_time: float
    on_evaluation: Callable[[dict[str, float]], bool | None] | None
    metrics: list[dict[str, float]]

    def evaluate(self, policy: Policy, env_steps: int, logs: dict[str, float]) -> bool:
        """Goal completion of ``policy``, stochastic and deterministic, on the fixed evaluation
        episodes; logs a row, rewrites ``metrics.csv``, returns True if ``on_evaluation`` asks to stop."""
        env_params = self.config.env_params(evaluation=True)
        episodes, seed = self.config.eval_episodes, self.config.seed
        # FETCH PICK: what the stochastic policy does on the way (reach, open, lift), beside success
        probe = (
            FetchPickProbe(episodes, physics("fetch_pick").block_height) if self.config.task == "fetch_pick" else None
        )
        with self.autocast:
            stochastic = goal_completion(policy, self.config.task, env_params, episodes, False, seed, probe)
            greedy = goal_completion(policy, self.config.task, env_params, episodes, True, seed)
        row = {
            "env_steps": env_steps,
            "wall_time_s": round(time.perf_counter() - self.start_time, 2),
            "goal_completion": stochastic,
            "goal_completion_deterministic": greedy,
            **(probe.logs() if probe is not None else {}),
            **logs,
        }
        self.metrics.append(row)
        if self.out is not None:
            write_metrics(self.out / "metrics.csv", self.metrics)
        return self.on_evaluation is not None and bool(self.on_evaluation(row))

    def finish(
        self, model: torch.nn.Module, checkpoint: dict[str, Any], reward_source: RewardSource | None = None
    ) -> TrainResult:
        """Write ``checkpoint.pt`` (``{"policy": model, **checkpoint, "config"}``, state dicts
        only, their tensors on the CPU), then ``final.json`` with its ``checkpoint_sha256``; return the result."""
        result = TrainResult(model, reward_source or RewardSource(), self.metrics, self.config)
        if self.out is not None:
            buffer = io.BytesIO()
            saved = {"policy": model.state_dict(), **checkpoint, "config": self.config.to_dict()}
            torch.save(on_cpu(saved), buffer)
            atomic_write(self.out / CHECKPOINT_FILE, buffer.getvalue())
            summary = final_summary(result, self.started)
            summary["checkpoint_sha256"] = hashlib.sha256(buffer.getvalue()).hexdigest()
            atomic_write(self.out / FINAL_FILE, json.dumps(summary, indent=2) + "\n")
        return result


def start_run(
    config: TrainConfig,
    out_dir: str | os.PathLike | None,
    command: str,
    on_evaluation: Callable[[dict[str, float]], bool | None] | None,
) -> Run:
    """Validate, set threads, pick the device, seed, pick the precision and take the provenance of a
    run (its machine with the device used); write ``config.json``. Every trainer (``train`` and the
    baselines without PPO) starts here."""
    config.validate()
    check_seeds_apart(config.seed, config.num_envs, config.eval_episodes)
    device = resolve_device(config.device)  # "cuda" without CUDA: an error before anything is written
    if config.torch_threads:
        torch.set_num_threads(config.torch_threads)
    torch.manual_seed(config.seed)
    # No weight cache: parameters change inside the autocast region (optimiser steps), and a
    # cached bfloat16 copy would silently keep the old weights.
    autocast = (
        torch.autocast(device.type, dtype=torch.bfloat16, cache_enabled=False)
        if config.precision == "bf16"
        else contextlib.nullcontext()
    )
    out = Path(out_dir) if out_dir is not None else None
    started = provenance(command)  # commit and date as the run starts
    started["machine"]["device"] = str(device)  # the device used; config.json has the one asked for
    if device.type == "cuda":
        started["machine"]["gpu"] = torch.cuda.get_device_name(device)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        config_text = json.dumps(config.to_dict(), indent=2) + "\n"
        atomic_write(out / "config.json", config_text)
        # final.json records it: a final.json belongs to this config.json (sweeps.run_is_finished)
        started["config_sha256"] = hashlib.sha256(config_text.encode()).hexdigest()
    return Run(
        config,
        out,
        device,
        autocast,
        torch.Generator().manual_seed(config.seed),
        started,
        time.perf_counter(),
        on_evaluation,
        [],
    )


# sha256 of the committed checkpoints whose final.json has no checkpoint_sha256, in the format of
# ``sha256sum`` (check them with ``cd data/results && sha256sum -c SHA256SUMS``)
COMMITTED_SUMS = Path(__file__).resolve().parents[1] / "data" / "results" / "SHA256SUMS"


def committed_sha256(path: Path) -> str | None:
    """The sha256 that ``COMMITTED_SUMS`` records for ``path`` (None if it records none)."""
    try:
        relative = path.resolve().relative_to(COMMITTED_SUMS.parent).as_posix()
        lines = COMMITTED_SUMS.read_text().splitlines()
    except (ValueError, FileNotFoundError):
        return None
    sums = {name.strip(): digest for digest, name in (line.split(maxsplit=1) for line in lines if line.strip())}
    return sums.get(relative)


class CheckpointError(ValueError):
    """A ``checkpoint.pt`` that is not the one its ``final.json`` recorded (changed, truncated, swapped)."""


def load_checkpoint(run_dir: str | os.PathLike) -> dict[str, Any]:
    """The checkpoint of the finished run in ``run_dir``: ``{"policy": state dict, ..., "config": dict}``
    as ``Run.finish`` wrote it.

    ``checkpoint.pt`` is unpickled (``torch.load(..., weights_only=True)``) only after its sha256
    matches the ``checkpoint_sha256`` in ``final.json``; a mismatch is a ``CheckpointError`` naming
    the file. Where ``final.json`` has no ``checkpoint_sha256``, a committed checkpoint is
    checked against ``data/results/SHA256SUMS``; others load unchecked (still ``weights_only=True``).
    The tensors load on the CPU, wherever the run trained.
    A missing ``checkpoint.pt`` or ``final.json`` (a run that did not finish) is a ``FileNotFoundError``.
    """
    directory = Path(run_dir)
    path, final_path = directory / CHECKPOINT_FILE, directory / FINAL_FILE
    for needed in (path, final_path):
        if not needed.is_file():
            raise FileNotFoundError(f"no {needed.name} in {directory}: expected {needed} (a finished run)")
    try:
        final = json.loads(final_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise CheckpointError(f"{final_path} is not valid JSON: {error}") from None
    if not isinstance(final, dict):
        raise CheckpointError(f"{final_path} is not a run summary (a JSON object)")
    data = path.read_bytes()
    recorded, where = final.get("checkpoint_sha256"), final_path
    if recorded is None:  # a final.json without the hash: a committed checkpoint's is in SHA256SUMS
        recorded, where = committed_sha256(path), COMMITTED_SUMS
    if recorded is not None and hashlib.sha256(data).hexdigest() != recorded:
        raise CheckpointError(
            f"{path} does not match the checkpoint_sha256 in {where}: it was changed, truncated or "
            "belongs to another run"
        )
    try:
        return torch.load(io.BytesIO(data), weights_only=True, map_location="cpu")
    except Exception as error:  # a checkpoint that is not plain tensors: one line naming the file
        message = " ".join(str(error).split())[:200]
        raise CheckpointError(f"{path} could not be loaded with weights_only=True: {message}") from None


def load_training_demos(config: TrainConfig) -> Demonstrations:
    """The run's demonstrations (``config.demos_path()``), checked to be at ``config.coverage``
    (NAVIGATION, MAZE2D) or at the task's ``demo_setting`` (FETCH: noise 1, ANT REACH: 0)."""
    demos = load_demos(config.demos_path(), task=config.task)
    knob = config.knob
    demo_setting = get_task(config.task).demo_setting
    expected = getattr(config, knob) if demo_setting is None else demo_setting
    if demos.metadata["params"].get(knob) != expected:
        raise ValueError(
            f"{config.demos_path()} holds demonstrations at {knob} "
            f"{demos.metadata['params'].get(knob)}, expected {expected}"
        )
    layout = demos.metadata["params"].get("state_layout", "paper")
    if layout != config.state_layout:
        raise ValueError(
            f"{config.demos_path()} holds demonstrations in the {layout!r} state layout, "
            f"expected {config.state_layout!r}"
        )
    if config.agent_over_goal and not demos.metadata["params"].get("agent_over_goal", False):
        drawn = [navigation.draw_agent_over_goal(o) for o in demos.observations]
        params = {**demos.metadata["params"], "agent_over_goal": True}
        demos = replace(demos, observations=drawn, metadata={**demos.metadata, "params": params})
    return demos


def steps_to_reach(metrics: list[dict[str, float]], target: float) -> int | None:
    """Environment steps of the first evaluation with goal completion >= ``target`` (or None)."""
    return next((int(row["env_steps"]) for row in metrics if row["goal_completion"] >= target), None)


def final_summary(result: TrainResult, started: dict[str, Any]) -> dict[str, Any]:
    """What ``final.json`` holds: the last evaluation, time to 95%, and the provenance of the run
    (``started``, from ``artifacts.provenance`` at its start)."""
    last = result.metrics[-1]
    return {
        "task": result.config.task,
        "method": result.config.method,
        "variant": result.config.variant,
        result.config.knob: result.config.coverage if result.config.knob == "coverage" else result.config.noise,
        "seed": result.config.seed,
        "goal_completion": last["goal_completion"],
        "goal_completion_deterministic": last["goal_completion_deterministic"],
        "train_goal_completion": last.get("train_goal_completion"),  # last 100 training episodes (PPO methods)
        "env_steps": int(last["env_steps"]),
        "wall_time_s": last["wall_time_s"],
        "steps_to_95": steps_to_reach(result.metrics, 0.95),
        "eval_episodes": result.config.eval_episodes,
        **started,
        "finished": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }
