"""FETCH PICK 1.75x: where the method stops, from the behaviour probe logged at every evaluation.

    python data/diagnostics/fetch_pick/probe_curves.py RUN [RUN ...] --out probe_curves.png

Each RUN is a finished or running run directory (its ``metrics.csv`` with the ``probe/*`` columns
of ``evaluation.FetchPickProbe``), labelled by its method, PPO learning rate (if not FETCH's
1e-3), seed and commit. One panel per measure (200 evaluation episodes, stochastic policy): goal
completion, the gripper within 2 cm of the block, there with both fingers open, the block lifted
5 cm, and the proximity function's mean prediction on the agent's states (how much reward there
is to follow).
It prints, per run, the last evaluation's values and the largest of each probe over the run.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from goalprox_tutorial.experiments import read_metrics  # noqa: E402
from goalprox_tutorial.plotting import plot_curves  # noqa: E402

MEASURES = {
    "goal_completion": "goal completion",
    "probe/reached_block": "gripper within 2 cm of the block",
    "probe/open_at_block": "... with the fingers open",
    "probe/lifted_5cm": "block lifted 5 cm",
    "proximity/agent_prediction": "mean f on the agent's states",
}


def label(run: Path) -> str:
    """The run's method (with its variant), seed and commit; and its budget, if it has finished."""
    config = json.loads((run / "config.json").read_text())
    name = config["method"] + (f"+{config['variant']}" if config.get("variant") else "")
    changed = "" if config["ppo"]["learning_rate"] == 1e-3 else f", PPO lr {config['ppo']['learning_rate']:g}"
    final = run / "final.json"
    commit = json.loads(final.read_text())["commit"][:7] if final.is_file() else "running"
    return f"{name}{changed}, seed {config['seed']} ({commit})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    runs = {label(run): [read_metrics(run)] for run in args.runs}
    fig, axes = plt.subplots(1, len(MEASURES), figsize=(4.2 * len(MEASURES), 3.6))
    for ax, (key, title) in zip(axes, MEASURES.items()):
        plot_curves(runs, key, ax=ax, title=title, ylabel="mean f" if key.startswith("proximity") else "fraction")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    for name, (rows,) in runs.items():
        logged = [key for key in MEASURES if key in rows[-1]]  # runs before the probe have none of it
        last, best = rows[-1], {key: max(float(r[key]) for r in rows if r.get(key) is not None) for key in logged}
        print(
            f"{name}: {int(last['env_steps']):,} steps; last "
            + ", ".join(f"{key.split('/')[-1]} {float(last[key]):.3f}" for key in logged)
            + "; largest "
            + ", ".join(f"{key.split('/')[-1]} {value:.3f}" for key, value in best.items())
        )


if __name__ == "__main__":
    main()
