"""Figure 10 on NAVIGATION 25%: what GAIfO-s's discriminator did with and without spectral
normalisation, read from the committed runs' logs (no training). Run from the repository root:

    python data/diagnostics/navigation/spectral_norm/discriminator_logs.py

Prints one markdown row per run: final goal completion, and the means over the logged rollouts of
the first 0.5M and of the last 0.5M steps of D's loss and of D's mean output on the agent's
transitions, and D's accuracies over the last 0.5M steps."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

RESULTS = Path("data/results/navigation/cov0.25")


def window_mean(rows: list[dict[str, str]], key: str, low: float, high: float) -> float:
    """Mean of ``key`` over the rows with low <= env_steps <= high that logged it."""
    values = [float(r[key]) for r in rows if r.get(key) and low <= int(r["env_steps"]) <= high]
    return float(np.mean(values))


print(
    "| method | seed | final | D loss, first / last 0.5M | mean D(agent), first / last 0.5M "
    "| D accuracy expert / agent, last 0.5M |"
)
print("|---|---|---|---|---|---|")
for method in ("gaifo-s", "gaifo-s+spectral-norm"):
    for run in sorted((RESULTS / method).glob("seed*")):
        rows = list(csv.DictReader((run / "metrics.csv").open()))
        end = int(rows[-1]["env_steps"])
        first, last = (0, 500_000), (end - 500_000, end)
        loss, agent = "discriminator/loss", "discriminator/agent_prob"
        expert_accuracy, agent_accuracy = "discriminator/expert_accuracy", "discriminator/agent_accuracy"
        print(
            f"| {method} | {run.name[4:]} | {float(rows[-1]['goal_completion']):.3f} "
            f"| {window_mean(rows, loss, *first):.3f} / {window_mean(rows, loss, *last):.3f} "
            f"| {window_mean(rows, agent, *first):.3f} / {window_mean(rows, agent, *last):.3f} "
            f"| {window_mean(rows, expert_accuracy, *last):.3f} / {window_mean(rows, agent_accuracy, *last):.3f} |"
        )
