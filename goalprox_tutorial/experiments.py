"""The results layout and reading it back: ``data/results/<task>/<setting>/<method>/seed<k>/``.

Each run directory holds what ``training.train`` writes: ``metrics.csv``, ``config.json``,
``final.json`` (and an uncommitted ``checkpoint.pt``). Plots and notebooks read only these files.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np

RESULTS_ROOT = Path(__file__).resolve().parents[1] / "data" / "results"


def run_dir(task: str, setting: str, method: str, seed: int, root: Path = RESULTS_ROOT) -> Path:
    """Where one run lives; ``setting`` is e.g. ``"cov0.25"`` or ``"noise1.75"``."""
    return root / task / setting / method / f"seed{seed}"


def read_metrics(directory: Path) -> list[dict[str, float]]:
    """The rows of a run's ``metrics.csv`` as floats (empty cells are dropped)."""
    with open(directory / "metrics.csv", newline="") as f:
        return [{k: float(v) for k, v in row.items() if v != ""} for row in csv.DictReader(f)]


def finished_runs(task: str, setting: str, method: str, root: Path = RESULTS_ROOT) -> list[Path]:
    """Run directories of one method and setting that have a ``final.json``, by seed."""
    base = root / task / setting / method
    runs = [d for d in base.glob("seed*") if (d / "final.json").is_file()]
    return sorted(runs, key=lambda d: int(d.name.removeprefix("seed")))


def read_final(directory: Path) -> dict[str, Any]:
    return json.loads((directory / "final.json").read_text())


def summary_rows(task: str, root: Path = RESULTS_ROOT) -> list[dict[str, Any]]:
    """One row per (setting, method): final goal completion mean and std over seeds, and more."""
    rows = []
    for method_dir in sorted((root / task).glob("*/*")):
        setting, method = method_dir.parent.name, method_dir.name
        finals = [read_final(run) for run in finished_runs(task, setting, method, root)]
        if not finals:
            continue
        completion = np.array([f["goal_completion"] for f in finals])
        rows.append({
            "setting": setting, "method": method, "seeds": [f["seed"] for f in finals],
            "goal_completion_mean": float(completion.mean()), "goal_completion_std": float(completion.std()),
            "goal_completion_deterministic_mean": float(np.mean([f["goal_completion_deterministic"] for f in finals])),
            "env_steps": int(np.mean([f["env_steps"] for f in finals])),
            "steps_to_95": [f["steps_to_95"] for f in finals],
            "wall_minutes": [round(f["wall_time_s"] / 60, 1) for f in finals],
        })
    return rows


def summary_markdown(task: str, root: Path = RESULTS_ROOT) -> str:
    """The summary rows as a markdown table (for the README and issue notes)."""
    lines = [
        "| setting | method | seeds | goal completion (mean ± std) | deterministic | env steps "
        "| steps to 95% | minutes |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in summary_rows(task, root):
        lines.append(
            f"| {row['setting']} | {row['method']} | {','.join(map(str, row['seeds']))} | "
            f"{row['goal_completion_mean']:.3f} ± {row['goal_completion_std']:.3f} | "
            f"{row['goal_completion_deterministic_mean']:.3f} | {row['env_steps']:,} | "
            f"{', '.join('-' if s is None else f'{s:,}' for s in row['steps_to_95'])} | "
            f"{', '.join(map(str, row['wall_minutes']))} |"
        )
    return "\n".join(lines)
