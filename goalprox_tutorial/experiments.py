"""The results layout and reading it back: ``data/results/<task>/<setting>/<method>/seed<k>/``;
a named variant of a method (a preset or an ablation, ``TrainConfig.variant``) lives in
``<method>+<variant>/``. ``sweeps.py`` fills it.

Each run directory holds what ``training.train`` writes: ``metrics.csv``, ``config.json``,
``final.json`` (and an uncommitted ``checkpoint.pt``); a sweep adds the run's ``train.log``.
Plots and notebooks read only these files; ``config_from_json`` reads a run's ``config.json`` of any
version of the package back into a ``TrainConfig``.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from goalprox_tutorial import compat
from goalprox_tutorial.config import (  # noqa: F401 (re-exported)
    DISCRIMINATOR_METHODS,
    METHOD_SECTIONS,
    METHODS,
    SECTIONS,
    PolicyConfig,
    TrainConfig,
    setting_name,
)

RESULTS_ROOT = Path(__file__).resolve().parents[1] / "data" / "results"
# the paper's numbers that README, notebooks and plots compare with, read off its Figure 5
PAPER_NUMBERS = RESULTS_ROOT.parent / "paper" / "figure5.json"
PAPER_GENERALISATION = RESULTS_ROOT.parent / "paper" / "figure7.json"


def run_dir(task: str, setting: str, method: str, seed: int, root: Path = RESULTS_ROOT) -> Path:
    """Where one run lives; ``setting`` is e.g. ``"cov0.25"`` or ``"noise1.75"``."""
    return root / task / setting / method / f"seed{seed}"


def read_metrics(directory: Path) -> list[dict[str, float]]:
    """The rows of a run's ``metrics.csv`` as floats (empty cells are dropped)."""
    with open(directory / "metrics.csv", newline="") as f:
        return [{k: float(v) for k, v in row.items() if v != ""} for row in csv.DictReader(f)]


def finished_runs(task: str, setting: str, method: str, root: Path = RESULTS_ROOT) -> list[Path]:
    """Run directories of one method and setting that are finished (``run_is_finished``), by seed."""
    base = root / task / setting / method
    runs = [d for d in base.glob("seed*") if run_is_finished(d)]
    return sorted(runs, key=lambda d: int(d.name.removeprefix("seed")))


def read_final(directory: Path) -> dict[str, Any]:
    return json.loads((directory / "final.json").read_text())


def config_sha256(directory: Path) -> str:
    """sha256 of a run's ``config.json`` (``final.json`` records it at the end of the run)."""
    return hashlib.sha256((directory / "config.json").read_bytes()).hexdigest()


def run_is_finished(directory: Path) -> bool:
    """True when ``directory`` holds a ``final.json`` that belongs to its ``config.json``: the
    same config hash (a final.json without config_sha256: the same task, method, seed and knob
    value: ``compat.final_matches``)."""
    if not ((directory / "final.json").is_file() and (directory / "config.json").is_file()):
        return False
    final = read_final(directory)
    if "config_sha256" in final:
        return final["config_sha256"] == config_sha256(directory)
    return compat.final_matches(final, json.loads((directory / "config.json").read_text()))


def paper_numbers(task: str, setting: str) -> dict[str, float]:
    """The paper's goal completion of each method at 5M steps (Figure 5, read off the curves,
    about +-0.05) for ``task`` and ``setting`` (``"cov0.25"``); {} where the paper shows none."""
    numbers = json.loads(PAPER_NUMBERS.read_text())["goal_completion"]
    return dict(numbers.get(task, {}).get(setting, {}))


def paper_generalisation(task: str, env_steps: int = 2_000_000) -> dict[str, dict[str, float]]:
    """The paper's goal completion across settings (Figure 7: NAVIGATION's coverages, FETCH PUSH's
    noise factors), ``[setting][method]``, read off the curves at ``env_steps`` (2M: about +-0.1,
    where the curves are steep; 5M: about +-0.05); {} for a task the figure's readings lack."""
    readings = json.loads(PAPER_GENERALISATION.read_text())["readings"]
    if str(env_steps) not in readings:
        raise ValueError(f"Figure 7 is read at {sorted(int(k) for k in readings)} steps, not {env_steps}")
    return {
        setting: dict(by_method)
        for setting, by_method in readings[str(env_steps)]["goal_completion"].get(task, {}).items()
    }


# Figure 7's panels: the methods we run at each of the paper's settings, per task
FIGURE7_METHODS = {"navigation": ["goalprox", "gail", "gaifo-s", "bc"], "fetch_push": ["goalprox", "gaifo-s", "bc"]}


def figure7_settings(task: str) -> list[str]:
    """The settings of ``task``'s Figure 7 panel (those the paper's readings have), easy to hard:
    ``["cov1.0", "cov0.75", "cov0.5", "cov0.25"]`` for NAVIGATION."""
    return sorted(paper_generalisation(task), key=_setting_order)


def generalisation_markdown(task: str, root: Path = RESULTS_ROOT, env_steps: int = 2_000_000) -> str:
    """Figure 7 of ``task`` as a markdown table, one row per setting and one column per method:
    our final goal completion on the fixed evaluation episodes, mean ± std over the finished seeds
    (their number in brackets; no std for one seed), then the paper's reading at ``env_steps``
    (its measure: the last training episodes); "-" where a run or a reading is missing."""
    if task not in FIGURE7_METHODS:
        raise ValueError(f"Figure 7 has panels for {sorted(FIGURE7_METHODS)}, not {task!r}")
    methods = FIGURE7_METHODS[task]
    ours = {(row["setting"], row["method"]): row for row in summary_rows(task, root, methods)}
    paper = paper_generalisation(task, env_steps)
    lines = ["| setting | " + " | ".join(methods) + " |", "|---" * (len(methods) + 1) + "|"]
    for setting in figure7_settings(task):
        cells = []
        for method in methods:
            row = ours.get((setting, method))
            if row is None:
                measured = "-"
            elif len(row["seeds"]) == 1:
                measured = f"{row['goal_completion_mean']:.3f} (1)"
            else:
                measured = f"{row['goal_completion_mean']:.3f} ± {row['goal_completion_std']:.3f} ({len(row['seeds'])})"
            reading = paper.get(setting, {}).get(method)
            cells.append(f"{measured} · paper {'-' if reading is None else f'≈ {reading:.2f}'}")
        lines.append(f"| {setting} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def summary_rows(task: str, root: Path = RESULTS_ROOT, methods: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """One row per (setting, method), of ``methods`` only if given, settings from easy to hard
    (as in Figure 7): final goal completion mean and std over seeds, and more."""
    rows = []
    method_dirs = sorted((root / task).glob("*/*"), key=lambda d: (_setting_order(d.parent.name), d.name))
    for method_dir in method_dirs:
        setting, method = method_dir.parent.name, method_dir.name
        if methods is not None and method not in methods:
            continue
        finals = [read_final(run) for run in finished_runs(task, setting, method, root)]
        if not finals:
            continue
        completion = np.array([f["goal_completion"] for f in finals])
        train_completion = [f.get("train_goal_completion") for f in finals]
        train_completion = np.array(train_completion) if None not in train_completion else None
        rows.append(
            {
                "setting": setting,
                "method": method,
                "seeds": [f["seed"] for f in finals],
                "goal_completion_mean": float(completion.mean()),
                "goal_completion_std": float(completion.std()),
                "goal_completion_deterministic_mean": float(
                    np.mean([f["goal_completion_deterministic"] for f in finals])
                ),
                # the authors' measure: success over the last 100 training episodes (None where not logged)
                "train_goal_completion_mean": None if train_completion is None else float(train_completion.mean()),
                "train_goal_completion_std": None if train_completion is None else float(train_completion.std()),
                "env_steps": int(np.mean([f["env_steps"] for f in finals])),
                "steps_to_95": [f["steps_to_95"] for f in finals],
                "wall_minutes": [round(f["wall_time_s"] / 60, 1) for f in finals],
            }
        )
    return rows


def summary_markdown(task: str, root: Path = RESULTS_ROOT, methods: Sequence[str] | None = None) -> str:
    """The summary rows (of ``methods`` only if given) as a markdown table (for the README and
    issue notes): goal completion on the fixed evaluation episodes, and on the last 100 training
    episodes (the authors' measure)."""
    lines = [
        "| setting | method | seeds | goal completion (mean ± std) | deterministic | last 100 training episodes "
        "| env steps | steps to 95% | minutes |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in summary_rows(task, root, methods):
        train = (
            "-"
            if row["train_goal_completion_mean"] is None
            else f"{row['train_goal_completion_mean']:.3f} ± {row['train_goal_completion_std']:.3f}"
        )
        lines.append(
            f"| {row['setting']} | {row['method']} | {','.join(map(str, row['seeds']))} | "
            f"{row['goal_completion_mean']:.3f} ± {row['goal_completion_std']:.3f} | "
            f"{row['goal_completion_deterministic_mean']:.3f} | {train} | {row['env_steps']:,} | "
            f"{', '.join('-' if s is None else f'{s:,}' for s in row['steps_to_95'])} | "
            f"{', '.join(map(str, row['wall_minutes']))} |"
        )
    return "\n".join(lines)


# --- reading a sweep back ---------------------------------------------------------------------


def _setting_order(setting: str) -> tuple[str, float]:
    """Easy to hard, as in Figure 7: coverage falling (cov1.0 first), other knobs rising."""
    prefix = setting.rstrip("0123456789.")
    number = float(setting[len(prefix) :] or 0)
    return prefix, -number if prefix == "cov" else number


def load_curves(
    task_dir: Path, methods: Sequence[str] | None = None
) -> dict[str, dict[str, list[list[dict[str, float]]]]]:
    """The metric rows of every finished run under ``task_dir`` (``<root>/<task>``), of
    ``methods`` only if given (e.g. the named methods without the variants ``goalprox+P``):
    ``curves[setting][method]`` is a list of runs, one list of rows per seed. Settings run from
    easy to hard; methods follow ``training.METHODS``, unknown names last."""
    task_dir = Path(task_dir)
    curves: dict[str, dict[str, list[list[dict[str, float]]]]] = {}
    for setting_dir in sorted((d for d in task_dir.glob("*") if d.is_dir()), key=lambda d: _setting_order(d.name)):
        names = sorted(
            (d.name for d in setting_dir.glob("*") if d.is_dir() and (methods is None or d.name in methods)),
            key=lambda m: (METHODS.index(m) if m in METHODS else len(METHODS), m),
        )
        runs = {m: finished_runs(task_dir.name, setting_dir.name, m, task_dir.parent) for m in names}
        if any(runs.values()):
            curves[setting_dir.name] = {m: [read_metrics(r) for r in found] for m, found in runs.items() if found}
    return curves


def recorded_settings(saved: dict[str, Any]) -> dict[str, Any]:
    """The settings a run's ``config.json`` records, flat: ``{"seed": 0, "proximity.lr": 0.001, ...}``,
    also for files without sections (their flat names mapped to section.field, and what they imply:
    ``compat.dotted_names``, ``compat.implied_settings``). Nothing is filled in: a setting the file does
    not record is absent."""
    flat: dict[str, Any] = {}
    for name, value in saved.items():
        if name in SECTIONS and isinstance(value, dict):
            flat.update({f"{name}.{key}": item for key, item in value.items()})
            continue
        flat.update(dict.fromkeys(compat.dotted_names(name), value))
    flat.update(compat.implied_settings(saved, flat))
    return flat


def config_differences(a: TrainConfig, b: TrainConfig) -> dict[str, tuple[Any, Any]]:
    """The settings in which ``a`` and ``b`` differ, by dotted name (``"policy.obs_stats_update"``):
    (a's value, b's value); empty where they are the same configuration. Of the sections, only those
    the method reads count (``config.METHOD_SECTIONS``: a GAIfO-s run is the same run whatever its
    ``proximity`` says). The notebooks name these when a committed run they load is not a run of
    today's configuration."""
    used = set(METHOD_SECTIONS[a.method]) | set(METHOD_SECTIONS[b.method])

    def flat(config: TrainConfig) -> dict[str, Any]:
        values: dict[str, Any] = {}
        for name, value in config.to_dict().items():
            if name in SECTIONS:
                values.update({f"{name}.{k}": v for k, v in value.items()} if name in used else {})
            else:
                values[name] = value
        return values

    first, second = flat(a), flat(b)
    return {name: (first[name], second[name]) for name in first if first[name] != second[name]}


def config_from_json(saved: dict[str, Any]) -> TrainConfig:
    """The ``TrainConfig`` of a run's ``config.json`` (``recorded_settings``). Names TrainConfig
    lacks are left out; a setting the file does not record takes TrainConfig's default, which need
    not be what that run used (e.g. a file without ``lr_schedule_steps`` gets 5M), except the
    settings added after the file was written: those read as what the run ran
    (``compat.fill_unrecorded``: ``policy.obs_stats_update``, ``proximity.step_penalty``, ANT
    REACH's ``marker_noise``, ``discriminator.inputs``)."""
    values: dict[str, Any] = {"settings_of": saved.get("task", TrainConfig.task)}
    values.update({name: {} for name in SECTIONS})
    run_fields = {f.name for f in dataclasses.fields(TrainConfig)} - set(SECTIONS)
    recorded = recorded_settings(saved)
    for name, value in recorded.items():
        section, _, key = name.rpartition(".")
        if section in SECTIONS and key in {f.name for f in dataclasses.fields(SECTIONS[section])}:
            values[section][key] = value
        elif not section and key in run_fields:
            values[key] = value
    compat.fill_unrecorded(values, recorded)
    return TrainConfig.from_dict(values)
