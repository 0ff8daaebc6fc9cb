"""Figure 8 across tasks: what the online update (Eq. 2) and the uncertainty penalty do, read from
the committed runs in data/results/ (no training).

    python data/diagnostics/figure8/online_update_across_tasks.py

For each task with `goalprox+no-online` or `goalprox+no-uncertainty` runs: the final fixed-seed
goal completion (mean ± std over seeds) of goalprox and of each variant on the seeds both have, and
the mean proximity the agent's own states get during training (metrics.csv `proximity/mean`, the
ensemble mean of f over each rollout; range over the evaluations after the first five, min-max
over seeds): where it stays near 1, Eq. 5's differences carry little signal. The last column names
every setting in which the variant's run differs from goalprox's: one setting is a like-for-like
ablation; NAVIGATION's committed `no-uncertainty` was made one setting away from the previous
default (`goalprox+authors-online`), so it differs in three.
"""

from __future__ import annotations

import csv
import json

import numpy as np

from goalprox_tutorial.experiments import RESULTS_ROOT, config_differences, config_from_json

SETTINGS = {
    "navigation": "cov0.25",
    "maze2d": "cov0.5",
    "fetch_push": "noise1.75",
    "fetch_pick": "noise1.75",
    "ant_reach": "noise0.05",
    "hand_rotate": "noise0.35",
}
VARIANTS = ("goalprox+no-online", "goalprox+no-uncertainty")


def finished_seeds(folder) -> dict[int, dict[str, list[float]]]:
    """seed -> {"final": [goal completion at the end], "proximity": [proximity/mean after 5 evaluations]}"""
    seeds = {}
    for run in sorted(folder.glob("seed*")):
        if not (run / "final.json").is_file():
            continue
        rows = list(csv.DictReader(open(run / "metrics.csv")))
        proximity = [float(r["proximity/mean"]) for r in rows if r.get("proximity/mean")][5:]
        seeds[int(run.name[4:])] = {"final": float(rows[-1]["goal_completion"]), "proximity": proximity}
    return seeds


def differences(variant_run, base_run) -> str:
    """The settings in which a variant's seed-0 config.json differs from goalprox's (variant's value)."""
    read = lambda run: config_from_json(json.loads((run / "config.json").read_text()))  # noqa: E731
    diff = config_differences(read(variant_run), read(base_run))
    return ", ".join(f"{name} {mine}" for name, (mine, _) in diff.items() if name != "variant")


def main() -> None:
    print("| task | run | seeds | goal completion | f of the agent's states in training | differs from goalprox in |")
    print("|---|---|---|---|---|---|")
    for task, setting in SETTINGS.items():
        root = RESULTS_ROOT / task / setting
        base = finished_seeds(root / "goalprox")
        for variant in VARIANTS:
            runs = finished_seeds(root / variant)
            shared = sorted(set(runs) & set(base))
            if not shared:
                continue
            changed = differences(root / variant / f"seed{shared[0]}", root / "goalprox" / f"seed{shared[0]}")
            for name, source in (("goalprox", base), (variant, runs)):
                finals = [source[s]["final"] for s in shared]
                prox = [v for s in shared for v in source[s]["proximity"]]
                span = f"{min(prox):.2f}-{max(prox):.2f}" if prox else "-"
                seeds = ",".join(map(str, shared))
                note = changed if name == variant else ""
                result = f"{np.mean(finals):.3f} ± {np.std(finals):.3f}"
                print(f"| {task} {setting} | {name} | {seeds} | {result} | {span} | {note} |")


if __name__ == "__main__":
    main()
