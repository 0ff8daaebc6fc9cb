"""The results layout and reading it back: ``data/results/<task>/<setting>/<method>/seed<k>/``.

Each run directory holds what ``training.train`` writes: ``metrics.csv``, ``config.json``,
``final.json`` (and an uncommitted ``checkpoint.pt``). Plots and notebooks read only these files.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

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
