"""The committed runs as the results pages read them: the run groups of each setting, the run
group a variant is compared with (the one whose configuration differs least from its own), the
tables of a setting beside the paper's numbers, and ``index.csv``, one line per run. What is read
is cached until ``forget_reads``; each page starts with it (``reports.py``).
"""

from __future__ import annotations

import csv
import functools
import io
import json
import re
from pathlib import Path
from typing import Any

from goalprox_tutorial.config import METHODS
from goalprox_tutorial.experiments import (
    RESULTS_ROOT,
    _setting_order,
    config_differences,
    config_from_json,
    finished_runs,
    paper_generalisation,
    paper_numbers,
    read_final,
    summary_rows,
)
from goalprox_tutorial.tasks import TASKS

TITLES = {
    "navigation": "NAVIGATION",
    "maze2d": "MAZE2D",
    "fetch_push": "FETCH PUSH",
    "fetch_pick": "FETCH PICK",
    "ant_reach": "ANT REACH",
    "hand_rotate": "HAND ROTATE",
}
INDEX_COLUMNS = (
    "task",
    "setting",
    "method",
    "variant",
    "seed",
    "goal_completion",
    "goal_completion_deterministic",
    "train_goal_completion",
    "env_steps",
    "steps_to_95",
    "commit",
)
# settings that say how a run was computed, not what it computes: not "what a variant changes"
_NOT_PROTOCOL = ("seed", "variant", "torch_threads", "device")
# the paper's finding for each of its ablations (a paraphrase; Figures 8-10), by preset
PAPER_FINDINGS = {
    "no-online": "lower without it on every task (Fig. 8)",
    "no-uncertainty": "lower, most on FETCH PICK and HAND ROTATE (Fig. 8)",
    "linear": "similar or slightly lower (Fig. 8)",
    "no-pretrain": "lower on most tasks (Fig. 8)",
    "ranking": "lower (Fig. 8)",
    "action-input": "no better (Fig. 8)",
    "spectral-norm": "helps GAIfO-s (Fig. 10)",
    **{f"delta{d}": "robust over a range of δ (Fig. 9)" for d in (0.8, 0.9, 0.95, 0.99)},
}


def split_method(name: str) -> tuple[str, str]:
    """A results folder's method and variant: ``"goalprox+no-online"`` -> ``("goalprox", "no-online")``."""
    method, _, variant = name.partition("+")
    return method, variant


def method_order(name: str) -> tuple[int, str, str]:
    """The sort key of a results folder: its method in ``METHODS`` order, then its variant."""
    method, variant = split_method(name)
    return (METHODS.index(method) if method in METHODS else len(METHODS), variant, name)


@functools.lru_cache(maxsize=None)
def run_groups(task: str, root: Path = RESULTS_ROOT) -> dict[str, list[str]]:
    """``groups[setting]``: the method folders with finished runs, named methods first (in
    ``METHODS`` order), then the variants; settings from easy to hard."""
    groups: dict[str, list[str]] = {}
    for setting_dir in sorted((d for d in (root / task).glob("*") if d.is_dir()), key=lambda d: _setting_order(d.name)):
        names = [
            d.name for d in setting_dir.glob("*") if d.is_dir() and finished_runs(task, setting_dir.name, d.name, root)
        ]
        if names:
            groups[setting_dir.name] = sorted(names, key=lambda n: ("+" in n, method_order(n)))
    return groups


@functools.lru_cache(maxsize=None)
def summary(task: str, root: Path) -> tuple[dict[str, Any], ...]:
    """``experiments.summary_rows`` of ``task``, read once until ``forget_reads``."""
    return tuple(summary_rows(task, root))


def forget_reads() -> None:
    """Forget what was read: each page is written from the files as they are now."""
    for cached in (run_groups, summary, run_config, reference_of):
        cached.cache_clear()


@functools.lru_cache(maxsize=None)
def run_config(task: str, setting: str, name: str, root: Path) -> Any:
    """The ``TrainConfig`` of run group ``name``'s first finished run."""
    run = finished_runs(task, setting, name, root)[0]
    return config_from_json(json.loads((run / "config.json").read_text()))


def protocol_differences(task: str, setting: str, a: str, b: str, root: Path = RESULTS_ROOT) -> dict[str, tuple]:
    """The settings in which run groups ``a`` and ``b`` differ (their first finished runs' configs),
    leaving out seed, variant name and thread count."""
    differences = config_differences(run_config(task, setting, a, root), run_config(task, setting, b, root))
    return {key: value for key, value in differences.items() if key not in _NOT_PROTOCOL}


def preset_fields(preset: str) -> set[str]:
    """The settings a preset sets, by dotted name (``{"proximity.online_update"}``); empty for a
    name ``PRESETS`` does not know."""
    from goalprox_tutorial.presets import PRESETS

    fields = set()
    for key, value in PRESETS.get(preset, {}).items():
        fields |= {f"{key}.{inner}" for inner in value} if isinstance(value, dict) else {key}
    return fields


@functools.lru_cache(maxsize=None)
def reference_of(task: str, setting: str, name: str, root: Path = RESULTS_ROOT) -> tuple[str | None, dict[str, tuple]]:
    """The run group a variant is compared with: of the same method, the one whose configuration
    differs from the variant's in the fewest settings besides its preset's own (the plain method
    first among equals, then the fewest settings in all), and the settings that differ."""
    method, preset = split_method(name)
    if not preset:
        return None, {}  # a plain method is what variants are compared with
    own = preset_fields(preset)
    candidates = [n for n in run_groups(task, root).get(setting, []) if n != name and split_method(n)[0] == method]
    best, best_key = None, None
    for candidate in candidates:
        differences = protocol_differences(task, setting, name, candidate, root)
        key = (len(set(differences) - own), "+" in candidate, len(differences), candidate)
        if best_key is None or key < best_key:
            best, best_key = (candidate, differences), key
    return best or (None, {})


# --- index.csv ---------------------------------------------------------------------------------


def index_rows(root: Path = RESULTS_ROOT) -> list[dict[str, Any]]:
    """One row per finished run under ``root`` (``INDEX_COLUMNS``), by task, setting, method, seed."""
    rows = []
    for task in TASKS:
        for setting, names in run_groups(task, root).items():
            for name in sorted(names, key=method_order):
                method, variant = split_method(name)
                for run in finished_runs(task, setting, name, root):
                    final = read_final(run)
                    rows.append(
                        {
                            "task": task,
                            "setting": setting,
                            "method": method,
                            "variant": variant,
                            "seed": final["seed"],
                            "goal_completion": final["goal_completion"],
                            "goal_completion_deterministic": final["goal_completion_deterministic"],
                            "train_goal_completion": final.get("train_goal_completion"),
                            "env_steps": final["env_steps"],
                            "steps_to_95": final.get("steps_to_95"),
                            "commit": final.get("commit", ""),
                        }
                    )
    return rows


def index_csv(root: Path = RESULTS_ROOT) -> str:
    """``data/results/index.csv``: every finished run, one line each (empty cells: not logged)."""
    forget_reads()
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=INDEX_COLUMNS, lineterminator="\n")
    writer.writeheader()
    for row in index_rows(root):
        writer.writerow({k: "" if v is None else v for k, v in row.items()})
    return buffer.getvalue()


# --- tables --------------------------------------------------------------------------------------


def paper_reading(task: str, setting: str) -> dict[str, float]:
    """The paper's goal completion at 5M steps: Figure 5 for its setting, Figure 7 for the others."""
    return paper_numbers(task, setting) or paper_generalisation(task, 5_000_000).get(setting, {})


def _mean_std(row: dict[str, Any], key: str = "goal_completion") -> str:
    if row[f"{key}_mean"] is None:
        return "-"
    return f"{row[f'{key}_mean']:.3f} ± {row[f'{key}_std']:.3f}"


def _cells(row: dict[str, Any]) -> list[str]:
    return [
        ",".join(map(str, row["seeds"])),
        _mean_std(row),
        f"{row['goal_completion_deterministic_mean']:.3f}",
        _mean_std(row, "train_goal_completion"),
        f"{row['env_steps']:,}",
        ", ".join("-" if s is None else f"{s:,}" for s in row["steps_to_95"]),
        ", ".join(map(str, row["wall_minutes"])),
    ]


_COLUMNS = "seeds | goal completion | deterministic | last 100 training episodes | env steps | steps to 95% | minutes"


def methods_table(task: str, setting: str, root: Path = RESULTS_ROOT) -> str:
    """The named methods of one setting, each beside the paper's number at 5M steps."""
    paper = paper_reading(task, setting)
    rows = [r for r in summary(task, root) if r["setting"] == setting and "+" not in r["method"]]
    lines = [f"| method | {_COLUMNS} | paper |", "|---" * 9 + "|"]
    for row in rows:
        reading = paper.get(row["method"])
        cells = [row["method"], *_cells(row), "-" if reading is None else f"≈ {reading:.2f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def format_value(value: Any) -> str:
    """A setting's value as the tables show it (floats in ``g`` format)."""
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def variants_table(task: str, setting: str, root: Path = RESULTS_ROOT) -> str:
    """The variants of one setting: what each changes against the run group it is compared with
    (``reference_of``), its results, and the paper's finding for the ablations it ran."""
    rows = [r for r in summary(task, root) if r["setting"] == setting and "+" in r["method"]]
    lines = [f"| variant | what it changes (against) | {_COLUMNS} | the paper |", "|---" * 10 + "|"]
    for row in rows:
        reference, differences = reference_of(task, setting, row["method"], root)
        changes = "; ".join(
            f"{key} {format_value(ours)} ({format_value(theirs)})" for key, (ours, theirs) in differences.items()
        )
        against = f"{changes or 'nothing'} (against {reference})" if reference else "-"
        finding = PAPER_FINDINGS.get(split_method(row["method"])[1], "-")
        lines.append("| " + " | ".join([row["method"], against, *_cells(row), finding]) + " |")
    return "\n".join(lines)


def setting_title(task: str, setting: str) -> str:
    """``"coverage 25%"``, FETCH's ``"noise 1.75x"`` (a factor), ``"noise 0.05"`` elsewhere."""
    value = float(re.sub(r"^[a-z]+", "", setting))
    if TASKS[task].knob == "coverage":
        return f"coverage {value:.0%}"
    return f"noise {value:g}x" if task.startswith("fetch") else f"noise {value:g}"


def setting_heading(task: str, setting: str) -> str:
    """A setting's section heading on the page: ``"NAVIGATION, coverage 25%"``."""
    return f"{TITLES[task]}, {setting_title(task, setting)}"
