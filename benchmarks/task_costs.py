"""What each task costs here: environment steps per second, and wall-clock per 1M training steps.

    python benchmarks/task_costs.py [--tasks navigation,maze2d,fetch_push,fetch_pick] [--updates 3]
                                    [--threads 1] [--method goalprox] [--precision fp32]

For every task:

- env steps/s: the batched env of the training run (32 copies, ``TrainConfig.for_task``'s
  environment parameters), stepped 200 times with random actions drawn beforehand; only
  ``env.step`` is timed (same-step autoresets included). For the MuJoCo tasks it is compared with
  gymnasium-robotics' own env (``PointMaze_Medium-v3``, ``FetchPush-v4``,
  ``FetchPickAndPlace-v4``) stepped one at a time, which is what a Python loop over copies costs.
- minutes per 1M training steps: ``--updates`` policy updates of ``training.train`` with the
  task's Table 2-3 settings (after the first, which warms up), without evaluation, extrapolated
  to 1M environment steps. Evaluation adds its own cost (200 + 200 episodes every 10 updates,
  every 20 on FETCH).

Numbers depend on the machine and its load: quote the printed machine line with them.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import time

import numpy as np

GYM_IDS = {"maze2d": "PointMaze_Medium-v3", "fetch_push": "FetchPush-v4", "fetch_pick": "FetchPickAndPlace-v4"}


def batched_rate(task: str, steps: int = 200) -> float:
    from goalprox_tutorial import make_env
    from goalprox_tutorial.training import TrainConfig

    config = TrainConfig.for_task(task)
    env = make_env(task, num_envs=config.num_envs, seed=0, **config.env_params())
    rng = np.random.default_rng(0)
    space = env.single_action_space
    shape = (steps, config.num_envs) + space.shape
    actions = rng.integers(0, space.n, size=shape) if hasattr(space, "n") else rng.uniform(-1, 1, size=shape)
    env.step(actions[0])
    start = time.perf_counter()
    for a in actions:
        env.step(a)
    return steps * config.num_envs / (time.perf_counter() - start)


def gymnasium_rate(task: str, steps: int = 2000) -> float | None:
    if task not in GYM_IDS:
        return None
    import gymnasium as gym
    import gymnasium_robotics

    gym.register_envs(gymnasium_robotics)
    env = gym.make(GYM_IDS[task])
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(steps, *env.action_space.shape))
    start = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def minutes_per_million(task: str, method: str, updates: int, precision: str, threads: int) -> float:
    from goalprox_tutorial.training import TrainConfig, train

    config = TrainConfig.for_task(task, method=method, precision=precision, torch_threads=threads)
    steps_per_update = config.num_envs * config.num_steps
    times: list[float] = []

    def on_evaluation(row: dict[str, float]) -> bool:
        times.append(time.perf_counter())
        return len(times) > updates + 1  # evaluation 0 (after pretraining), then one per update

    config = dataclasses.replace(config, total_steps=steps_per_update * (updates + 2), eval_interval=1, eval_episodes=1)
    train(config, progress=False, on_evaluation=on_evaluation)
    per_update = float(np.diff(times[1:]).mean())  # the first update warms up
    return per_update * 1e6 / steps_per_update / 60


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", default="navigation,maze2d,fetch_push,fetch_pick")
    parser.add_argument("--method", default="goalprox")
    parser.add_argument("--updates", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--precision", default="fp32", choices=["fp32", "bf16"])
    args = parser.parse_args()
    import torch

    print(
        f"machine: {platform.platform()}, {os.cpu_count()} CPUs, torch {torch.__version__}, "
        f"{args.threads} thread(s), {args.precision}, method {args.method}"
    )
    print("| task | batched env steps/s (32 copies) | gymnasium(-robotics), one env | minutes per 1M training steps |")
    print("|---|---|---|---|")
    for task in args.tasks.split(","):
        batched, single = batched_rate(task), gymnasium_rate(task)
        minutes = minutes_per_million(task, args.method, args.updates, args.precision, args.threads)
        single_text = "-" if single is None else f"{single:,.0f} (batched: {batched / single:.1f}x)"
        print(f"| {task} | {batched:,.0f} | {single_text} | {minutes:.1f} |", flush=True)


if __name__ == "__main__":
    main()
