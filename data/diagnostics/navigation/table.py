"""The table of data/diagnostics/navigation/README.md, from the run folders' own files.

    python data/diagnostics/navigation/table.py

For every folder with a metrics.csv (finished or not): the fixed-seed goal completion (200
evaluation episodes, stochastic policy, Table 1's 50-step episodes) at the last evaluation at or
before 1M and 2M env steps, the authors' measure (last 100 training episodes) where logged, the
commit and the flags that differ from the default.
"""

from __future__ import annotations

import csv
import json
import shlex
from pathlib import Path

HERE = Path(__file__).resolve().parent


def at(rows: list[dict[str, str]], steps: int, key: str) -> str:
    before = [r for r in rows if int(float(r["env_steps"])) <= steps and r.get(key, "") not in ("", "nan")]
    if not before or int(float(rows[-1]["env_steps"])) < steps - 50_000:
        return "-"
    return f"{float(before[-1][key]):.3f}"


COMMON = {"--task", "--method", "--seed", "--total-steps", "--torch-threads", "--out"}


def run_flags(command: str) -> str:
    """The flags of a train command other than the ones every run here has (task, method,
    coverage 0.25, seed, budget, threads, output)."""
    words, kept = shlex.split(command)[4:], []  # after "python -m goalprox_tutorial train"
    while words:
        word = words.pop(0)
        if word in COMMON or (word == "--coverage" and words[0] == "0.25"):
            words.pop(0)
        elif word != "--quiet":
            kept.append(word)
    return " ".join(kept) or "default"


def main() -> None:
    print("| run | commit | flags | goal completion at 1M | at 2M | last 100 training episodes at 1M | at 2M |")
    print("|---|---|---|---|---|---|---|")
    for metrics in sorted(HERE.rglob("metrics.csv")):
        folder = metrics.parent
        rows = list(csv.DictReader(open(metrics)))
        final = folder / "final.json"
        info = json.loads(final.read_text()) if final.is_file() else {}
        flags = run_flags(info["command"]) if "command" in info else "(running)"
        print(
            f"| `{folder.relative_to(HERE)}` | {info.get('commit', '?')[:7]} | `{flags}` | "
            f"{at(rows, 1_000_000, 'goal_completion')} | {at(rows, 2_000_000, 'goal_completion')} | "
            f"{at(rows, 1_000_000, 'train_goal_completion')} | {at(rows, 2_000_000, 'train_goal_completion')} |"
        )


if __name__ == "__main__":
    main()
