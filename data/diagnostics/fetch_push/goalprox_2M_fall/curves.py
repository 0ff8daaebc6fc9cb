"""FETCH PUSH 1.75x goalprox at 1M and 2M env steps: goal completion beside what PPO and the
proximity function did, one line per run.

    python data/diagnostics/fetch_push/goalprox_2M_fall/curves.py [--out curves.png]

Finds every goalprox run of FETCH PUSH 1.75x under ``data/results`` and
``data/diagnostics/fetch_push`` (wherever the 1M and 2M sets live) and labels it by its budget
(``config.json``'s ``total_steps``) and seed, and adds this folder's controls (``lr5e-4/seed2``),
labelled by their folder. Panels: goal completion (200 evaluation episodes, stochastic policy);
PPO's learning rate (linear decay over ``lr_schedule_steps``, or over the run when it is 0); PPO's
approximate KL and clip fraction of the last update before each evaluation; the proximity function's
mean on the update's expert and agent states.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from goalprox_tutorial.experiments import read_metrics  # noqa: E402

HERE = Path(__file__).resolve().parent
DATA = HERE.parents[2]
FETCH_PUSH = DATA / "diagnostics" / "fetch_push"
SETS = [DATA / "results", FETCH_PUSH / "superseded_1M"]  # the 2M set, the 1M set


def goalprox_runs() -> dict[str, Path]:
    """``"2M seed 0"`` -> run directory, for every goalprox FETCH PUSH 1.75x run with a metrics.csv."""
    runs = {}
    for root in SETS:
        for run in sorted((root / "fetch_push" / "noise1.75" / "goalprox").glob("seed*")):
            if (run / "metrics.csv").exists():
                config = json.loads((run / "config.json").read_text())
                runs[f"{config['total_steps'] / 1e6:g}M {run.name.replace('seed', 'seed ')}"] = run
    for run in sorted(HERE.glob("*/seed*")):  # this page's controls, by folder: "lr5e-4 seed 2"
        runs[f"{run.parent.name} {run.name.replace('seed', 'seed ')}"] = run
    return dict(sorted(runs.items()))


def learning_rate(run: Path, steps: list[float]) -> list[float]:
    """PPO's learning rate at each of ``steps``: the linear decay of ``training.train`` (which sets it per
    update, from the steps done before it)."""
    config = json.loads((run / "config.json").read_text())
    lr, horizon = config["ppo"]["learning_rate"], config["lr_schedule_steps"] or config["total_steps"]
    return [lr * max(1.0 - s / horizon, 0.0) for s in steps]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=HERE / "curves.png")
    args = parser.parse_args()
    panels = [
        ("goal_completion", "goal completion"),
        (None, "PPO learning rate"),
        ("losses/approx_kl", "PPO approx. KL"),
        ("losses/clip_fraction", "PPO clip fraction"),
        ("proximity/agent_prediction", "f on agent states"),
        ("proximity/expert_prediction", "f on expert states"),
    ]
    fig, axes = plt.subplots(2, 3, figsize=(13, 6.5), sharex=True)
    for label, run in goalprox_runs().items():
        rows = read_metrics(run)
        style = {"1M": ":", "2M": "-"}.get(label[:2], "--")
        for ax, (key, title) in zip(axes.flat, panels):
            if key is None:  # the learning rate is not logged: the schedule's value at each evaluation
                steps = [r["env_steps"] for r in rows]
                points = list(zip(steps, learning_rate(run, steps)))
            else:
                points = [(r["env_steps"], r[key]) for r in rows if key in r]
            ax.plot(*zip(*points), style, marker=".", label=label)
            ax.set_title(title, fontsize=10)
    for ax in axes[1]:
        ax.set_xlabel("env steps")
    axes[0, 0].legend(fontsize=7, loc="lower right")
    fig.suptitle("FETCH PUSH 1.75x goalprox: the 1M set (dotted), the 2M re-run (solid), controls (dashed)")
    fig.tight_layout()
    fig.savefig(args.out, dpi=100)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
