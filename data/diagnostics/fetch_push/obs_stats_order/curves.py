"""Goal completion against env steps for every run in this folder (and any RUN given), one line each.

    python data/diagnostics/fetch_push/obs_stats_order/curves.py [RUN ...] --out curves.png

A run is a folder with a ``metrics.csv`` (finished or stopped runs alike); it is labelled by its
folder names, e.g. ``before_update_5M_schedule/seed0`` (a RUN from elsewhere by its last four).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from goalprox_tutorial.experiments import read_metrics  # noqa: E402

HERE = Path(__file__).resolve().parent


def curve(run: Path) -> tuple[list[float], list[float]]:
    """(env steps, stochastic goal completion) of ``run``'s evaluations."""
    rows = read_metrics(run)
    return [r["env_steps"] for r in rows], [r["goal_completion"] for r in rows]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="*", type=Path)
    parser.add_argument("--out", type=Path, default=HERE / "curves.png")
    args = parser.parse_args()
    runs = sorted(p.parent for p in HERE.glob("*/seed*/metrics.csv")) + args.runs
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for run in runs:
        steps, completion = curve(run)
        here = run.resolve().is_relative_to(HERE)
        ax.plot(steps, completion, marker=".", label="/".join(run.parts[-2:] if here else run.parts[-4:]))
    ax.set(xlabel="env steps", ylabel="goal completion (200 episodes)", ylim=(-0.02, 1.02), xlim=(0, 1.0e6))
    ax.set_title("FETCH PUSH 1.75x goalprox: when the state statistics take in a rollout")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
