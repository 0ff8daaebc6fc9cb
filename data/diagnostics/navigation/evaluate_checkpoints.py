"""Goal completion of trained NAVIGATION policies at several episode lengths.

    python data/diagnostics/navigation/evaluate_checkpoints.py RUN_DIR [RUN_DIR ...] [--episodes 1000]

Loads each finished run with ``training.load_trained`` (its ``config.json`` and ``checkpoint.pt``,
checked against ``final.json``'s sha256, read with ``weights_only=True``) and plays the fixed
evaluation episodes (``evaluation.goal_completion``, the same seeds as training's evaluations)
with 50-step episodes (Table 1) and 100-step episodes (the authors' code), stochastic and
deterministic. Prints one markdown row per run.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from goalprox_tutorial.evaluation import goal_completion
from goalprox_tutorial.ppo import ActorCritic
from goalprox_tutorial.training import load_trained


def load_policy(run: Path) -> tuple[ActorCritic, dict]:
    """The run's trained policy and its config.json as a dict."""
    return load_trained(run).model, json.loads((run / "config.json").read_text())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--episodes", type=int, default=1000)
    args = parser.parse_args()
    torch.set_num_threads(1)
    lengths = (50, 100)
    print(
        "| run | trained with episodes of | "
        + " | ".join(f"{p} at {n} steps" for n in lengths for p in ("stochastic", "deterministic"))
        + " |"
    )
    print("|---|---|" + "---|" * 2 * len(lengths))
    for run in args.runs:
        model, config = load_policy(run)
        cells = []
        for max_steps in lengths:
            for deterministic in (False, True):
                completion = goal_completion(
                    model,
                    "navigation",
                    {"max_steps": max_steps, "coverage": 1.0},
                    args.episodes,
                    deterministic,
                    config["seed"],
                )
                cells.append(f"{completion:.3f}")
        print(f"| `{run}` | {config['max_steps']} steps | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
