"""Cost of one Algorithm-1 update on NAVIGATION, phase by phase (rollout of 4,096 steps, proximity
reward, values, PPO update, proximity update), for fp32 and bf16.

    python benchmarks/update_cost.py [--updates 5] [--threads 2]

Times the phases of ``training.train``'s loop body by calling the same functions, after one
warm-up update. Prints seconds per update and the implied minutes per 1M environment steps.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import time

import numpy as np
import torch

from goalprox_tutorial.artifacts import machine
from goalprox_tutorial.demos import load_demos
from goalprox_tutorial.ppo import ActorCritic, compute_gae, ppo_update
from goalprox_tutorial.tasks import make_env
from goalprox_tutorial.training import (
    GoalProximityReward,
    ReturnNormalizer,
    TrainConfig,
    collect_rollout,
    evaluate_states,
)


def measure(precision: str, updates: int) -> dict[str, float]:
    config = TrainConfig.paper(precision=precision)
    torch.manual_seed(0)
    generator = torch.Generator().manual_seed(0)
    env = make_env("navigation", num_envs=config.num_envs, max_steps=config.max_steps)
    obs, _ = env.reset(seed=0)
    model = ActorCritic((19, 19, 4), env.single_action_space, config.encoder, config.shared_encoder)
    source = GoalProximityReward(load_demos(config.demos_path(), task="navigation"), config, generator)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.ppo.learning_rate, eps=1e-5, fused=True)
    normalizer = ReturnNormalizer(config.num_envs, config.ppo.gamma)
    autocast = (torch.autocast("cpu", dtype=torch.bfloat16, cache_enabled=False)
                if precision == "bf16" else contextlib.nullcontext())
    times: dict[str, list[float]] = {}

    def timed(name, fn, *args):
        start = time.perf_counter()
        out = fn(*args)
        times.setdefault(name, []).append(time.perf_counter() - start)
        return out

    for _ in range(updates + 1):  # the first update warms up
        with autocast:
            rollout, obs = timed("rollout", collect_rollout, env, model, obs, config.num_steps)
            raw, _ = timed("proximity reward", source.rewards, rollout)
            rewards = normalizer(raw, rollout.dones)
            values, next_values = timed("values", evaluate_states, model.value, rollout)
            advantages, returns = compute_gae(rewards, values, next_values, rollout.terminated, rollout.dones,
                                              config.ppo.gamma, config.ppo.gae_lambda)
            batch = {"states": rollout.states.flatten(0, 1), "actions": rollout.actions.flatten(0, 1),
                     "log_probs": rollout.log_probs.flatten(0, 1), "advantages": advantages.flatten(),
                     "returns": returns.flatten(), "values": values.flatten()}
            timed("PPO update", ppo_update, model, optimizer, batch, config.ppo, generator)
            timed("proximity update", source.update, rollout)
    return {name: float(np.mean(values[1:])) for name, values in times.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--updates", type=int, default=5)
    parser.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    print(f"machine: {machine()}, torch {torch.__version__}, {args.threads} threads")
    for precision in ("fp32", "bf16"):
        phases = measure(precision, args.updates)
        total = sum(phases.values())
        parts = ", ".join(f"{name} {seconds:.2f}" for name, seconds in phases.items())
        print(f"{precision}: {total:.2f} s per 4,096-step update ({parts}); "
              f"{total * 1e6 / 4096 / 60:.1f} min per 1M env steps (+ evaluation)")


if __name__ == "__main__":
    main()
