"""Cost of one Algorithm-1 update on NAVIGATION, phase by phase (rollout of 4,096 steps, proximity
reward, values of the final and last states, PPO update, proximity update), for fp32 and bf16.

    python benchmarks/update_cost.py [--updates 5] [--threads 2]

Runs ``training.algorithm1_iteration`` itself -- the loop body of ``training.train`` -- with each
phase's function wrapped in a timer, after one warm-up update. Prints seconds per update (the
whole iteration and its phases; "other" is GAE, reward normalisation and logging) and the
implied minutes per 1M environment steps.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import time
from typing import Any, Callable

import numpy as np
import torch

from goalprox_tutorial import training
from goalprox_tutorial.artifacts import machine


def measure(precision: str, updates: int) -> dict[str, float]:
    config = training.TrainConfig.for_task("navigation", precision=precision)
    torch.manual_seed(0)
    learner = training.make_learner(config, torch.Generator().manual_seed(0))
    learner.reward_source.pretrain()
    autocast = (
        torch.autocast("cpu", dtype=torch.bfloat16, cache_enabled=False)
        if precision == "bf16"
        else contextlib.nullcontext()
    )
    times: dict[str, list[float]] = {}

    def timed(name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            start = time.perf_counter()
            out = fn(*args, **kwargs)
            times.setdefault(name, []).append(time.perf_counter() - start)
            return out

        return wrapper

    source, rollout_class = learner.reward_source, training.Rollout
    source.rewards = timed("proximity reward", source.rewards)
    source.update = timed("proximity update", source.update)
    originals = {
        "collect_rollout": training.collect_rollout,
        "ppo_update": training.ppo_update,
        "next_values": rollout_class.next_values,
    }
    training.collect_rollout = timed("rollout", originals["collect_rollout"])
    training.ppo_update = timed("PPO update", originals["ppo_update"])
    rollout_class.next_values = timed("values", originals["next_values"])
    try:
        for _ in range(updates + 1):  # the first update warms up
            with autocast:
                timed("whole iteration", training.algorithm1_iteration)(learner)
    finally:
        training.collect_rollout, training.ppo_update = originals["collect_rollout"], originals["ppo_update"]
        rollout_class.next_values = originals["next_values"]
    phases = {name: float(np.mean(values[1:])) for name, values in times.items()}
    whole = phases.pop("whole iteration")
    return {"whole": whole, **phases, "other": whole - sum(phases.values())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--updates", type=int, default=5)
    parser.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    print(f"machine: {machine()}, torch {torch.__version__}, {args.threads} threads")
    for precision in ("fp32", "bf16"):
        phases = measure(precision, args.updates)
        whole = phases.pop("whole")
        parts = ", ".join(f"{name} {seconds:.2f}" for name, seconds in phases.items())
        print(
            f"{precision}: {whole:.2f} s per 4,096-step update ({parts}); "
            f"{whole * 1e6 / 4096 / 60:.1f} min per 1M env steps (+ evaluation)"
        )


if __name__ == "__main__":
    main()
