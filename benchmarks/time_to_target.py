"""Time to target: train goalprox on NAVIGATION 25% until evaluation goal completion >= 95%.

    python benchmarks/time_to_target.py [--seed 0] [--precision fp32|bf16] [--max-steps 2000000]

Reports the environment steps and the wall-clock at the first evaluation that reaches the
target (or the best reached if it is missed), with the machine. Target on the 2-core reference
machine: <= 10 minutes and <= 2M environment steps (the paper reaches ~98% by ~2M steps).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time

import torch

from goalprox_tutorial.artifacts import machine
from goalprox_tutorial.training import TrainConfig, train


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--target", type=float, default=0.95)
    parser.add_argument("--max-steps", type=int, default=2_000_000, help="give up after this many env steps")
    parser.add_argument("--precision", default="fp32", choices=("fp32", "bf16"), help="fp32: the package's default")
    parser.add_argument("--eval-interval", type=int, default=5, help="policy updates between evaluations")
    parser.add_argument("--out", default=None, help="also write the run's files here")
    args = parser.parse_args()

    config = TrainConfig.for_task(
        "navigation",
        coverage=0.25,
        seed=args.seed,
        total_steps=args.max_steps,
        precision=args.precision,
        eval_interval=args.eval_interval,
    )
    start = time.perf_counter()
    result = train(
        config,
        out_dir=args.out,
        on_evaluation=lambda row: row["goal_completion"] >= args.target,
        command="python " + " ".join(sys.argv),
    )
    wall = time.perf_counter() - start
    best = max(result.metrics, key=lambda row: row["goal_completion"])
    reached = best["goal_completion"] >= args.target
    report = {
        "target": args.target,
        "reached": reached,
        "env_steps": int(best["env_steps"]) if reached else None,
        "minutes": round(best["wall_time_s"] / 60, 2) if reached else None,
        "best_goal_completion": best["goal_completion"],
        "best_at_env_steps": int(best["env_steps"]),
        "total_minutes": round(wall / 60, 2),
        "seed": args.seed,
        "precision": args.precision,
        "torch": torch.__version__,
        "python": platform.python_version(),
        "machine": machine(),
    }
    print(json.dumps(report, indent=2))
    if reached:
        print(
            f"reached {args.target:.0%} goal completion after {report['env_steps']:,} env steps, "
            f"{report['minutes']:.1f} min (goal: <= 2M steps and <= 10 min)"
        )
    else:
        print(
            f"MISSED: best {best['goal_completion']:.1%} at {int(best['env_steps']):,} steps "
            f"within {args.max_steps:,} steps ({wall / 60:.1f} min)"
        )


if __name__ == "__main__":
    main()
