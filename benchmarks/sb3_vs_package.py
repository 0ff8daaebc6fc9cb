"""SB3's PPO + the goal-proximity reward against the package's own Algorithm 1, NAVIGATION 25%.

    python benchmarks/sb3_vs_package.py            # --total-steps 300000 --seed 0 --threads 1

Both sides train goalprox with the same settings (``TrainConfig.for_task("navigation", fast=True)``:
coverage 0.25, Table 2-3 PPO and proximity settings, the F.2 CNN), the same demonstrations, the same
training episodes (copy i plays the episodes of seed 10_000 * seed + i) and the same number of env
steps (whole rollouts of 32 x 128 = 4,096: 299,008 of 300k), one after the other in this process,
with ``--threads`` torch threads:

- **package**: ``training.train(config)`` -- its own PPO, evaluated after Eq. 1 and at the end;
- **SB3**: ``recipes/sb3_goalprox.py``'s ``train_sb3(config)`` -- SB3 2.x's PPO (``sb3.ppo_kwargs``,
  ``sb3.policy_kwargs``) on ``sb3.VecGoalProximityReward`` over the batched env, Eq. 1/2 from
  ``sb3.GoalProximityCallback``, ``VecNormalize`` for F.3's return normalisation.

Each is scored on the package's 200 fixed evaluation episodes (``evaluation.goal_completion``, 100%
coverage, stochastic and deterministic policy). Wall-clock is end to end: setup, Eq. 1, training and
its evaluations (the package evaluates twice, stochastic and deterministic each time; SB3 once before
and twice after). The machine's load average is printed with the numbers: on a shared machine compare
the two sides of one run, not runs.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import sys
import time
from pathlib import Path

import torch

from goalprox_tutorial.artifacts import provenance
from goalprox_tutorial.config import TrainConfig
from goalprox_tutorial.training import budget_steps, train

ROOT = Path(__file__).resolve().parents[1]


def load_recipe():
    spec = importlib.util.spec_from_file_location("sb3_goalprox", ROOT / "recipes" / "sb3_goalprox.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["sb3_goalprox"] = module
    spec.loader.exec_module(module)
    return module


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--total-steps", type=int, default=300_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--only", choices=("package", "sb3"), default=None, help="run one side only")
    parser.add_argument("--out", default=None, help="write the results as JSON here")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    settings = {"total_steps": args.total_steps, "seed": args.seed, "torch_threads": args.threads, "eval_episodes": 200}
    base = TrainConfig.for_task("navigation", fast=True, **settings)
    steps = budget_steps(base)
    updates = steps // (base.num_envs * base.num_steps)  # evaluations after Eq. 1 and at the end only
    config = TrainConfig.for_task("navigation", fast=True, eval_interval=max(updates, 1), **settings)
    samples, delta = config.proximity.online_samples, config.proximity.delta
    print(
        f"NAVIGATION coverage {config.coverage:g}, goalprox (Eq. 2: {samples} + {samples} states, delta {delta}), "
        f"{steps:,} steps, seed {args.seed}, {args.threads} torch thread(s); {platform.platform()}, "
        f"{os.cpu_count()} CPUs, torch {torch.__version__}, load average {os.getloadavg()[0]:.2f}",
        flush=True,
    )
    command = "python benchmarks/sb3_vs_package.py " + " ".join(sys.argv[1:])
    results = {"config": config.to_dict(), "provenance": provenance(command.strip())}
    if args.only in (None, "package"):
        start, load = time.perf_counter(), os.getloadavg()[0]
        run = train(config, progress=False, command=command.strip())
        last = run.metrics[-1]
        results["package"] = {
            "steps": int(last["env_steps"]),
            "goal_completion": last["goal_completion"],
            "goal_completion_deterministic": last["goal_completion_deterministic"],
            "goal_completion_start": run.metrics[0]["goal_completion"],
            "seconds": time.perf_counter() - start,
            "load_average": [load, os.getloadavg()[0]],
        }
        print(f"package: {json.dumps(results['package'])}", flush=True)
    if args.only in (None, "sb3"):
        recipe = load_recipe()
        start, load = time.perf_counter(), os.getloadavg()[0]
        sb3 = recipe.train_sb3(config, eval_episodes=200, progress=False)
        results["sb3"] = {
            "steps": int(sb3["steps"]),
            "goal_completion": sb3["goal_completion"],
            "goal_completion_deterministic": sb3["goal_completion_deterministic"],
            "goal_completion_start": sb3["goal_completion_start"],
            "seconds": time.perf_counter() - start,
            "learn_seconds": sb3["seconds"],
            "load_average": [load, os.getloadavg()[0]],
        }
        print(f"sb3: {json.dumps(results['sb3'])}", flush=True)
    print("| side | env steps | goal completion (200 fixed episodes) | deterministic | minutes |")
    print("|---|---|---|---|---|")
    for side in ("package", "sb3"):
        if side in results:
            r = results[side]
            print(
                f"| {side} | {r['steps']:,} | {r['goal_completion']:.3f} (from {r['goal_completion_start']:.3f}) | "
                f"{r['goal_completion_deterministic']:.3f} | {r['seconds'] / 60:.1f} |"
            )
    if args.out:
        Path(args.out).write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
