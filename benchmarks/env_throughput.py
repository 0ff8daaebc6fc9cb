"""Environment throughput: the batched NAVIGATION env against MiniGrid's FourRooms, one at a time.

    python benchmarks/env_throughput.py [--num-envs 256] [--steps 2000] [--minigrid-steps 20000]

NAVIGATION: ``goalprox_tutorial.make_env("navigation", num_envs=N, seed=...)`` stepped ``--steps``
times with random actions drawn beforehand with numpy; only ``env.step`` is timed (its
autoresets included). Rate = N * steps / seconds, in environment steps per second.

MiniGrid: ``MiniGrid-FourRooms-v0`` (the layout NAVIGATION re-implements) wrapped in
``minigrid.wrappers.FullyObsWrapper``, a single env stepped ``--minigrid-steps`` times with
pre-drawn random actions and reset whenever an episode is terminated or truncated; the steps and
those resets are timed, as the batched env's autoresets are.

The goal is a batched env at least 100x faster than stepping MiniGrid one env at a time.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import numpy as np

GOAL_SPEEDUP = 100.0


def _import_minigrid():
    try:
        import minigrid  # noqa: F401  (registers the MiniGrid-* environments)
        from minigrid.wrappers import FullyObsWrapper
    except ImportError:
        sys.exit(
            "error: this benchmark compares against MiniGrid, which goalprox_tutorial does not "
            "depend on.\nInstall it with:  pip install minigrid==3.2.0\n"
            "(or: pip install -r benchmarks/requirements.txt)"
        )
    return minigrid, FullyObsWrapper


def navigation_rate(num_envs: int, steps: int, seed: int) -> float:
    """Environment steps per second of the batched NAVIGATION env."""
    from goalprox_tutorial import make_env

    env = make_env("navigation", num_envs=num_envs, seed=seed)
    rng = np.random.default_rng(seed)
    actions = rng.integers(0, env.single_action_space.n, size=(steps, num_envs))
    warmup = rng.integers(0, env.single_action_space.n, size=(10, num_envs))
    for a in warmup:
        env.step(a)
    start = time.perf_counter()
    for a in actions:
        env.step(a)
    elapsed = time.perf_counter() - start
    return num_envs * steps / elapsed


def minigrid_rate(steps: int, seed: int) -> float:
    """Environment steps per second of one fully observed MiniGrid FourRooms env."""
    import gymnasium as gym

    _, FullyObsWrapper = _import_minigrid()
    env = FullyObsWrapper(gym.make("MiniGrid-FourRooms-v0"))
    rng = np.random.default_rng(seed)
    actions = rng.integers(0, env.action_space.n, size=steps)
    env.reset(seed=seed)
    for a in actions[:100]:  # warm-up, not timed
        _, _, terminated, truncated, _ = env.step(int(a))
        if terminated or truncated:
            env.reset()
    env.reset(seed=seed)
    actions = actions.tolist()
    start = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    elapsed = time.perf_counter() - start
    env.close()
    return steps / elapsed


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--num-envs", type=int, default=256, help="copies in the batched env")
    parser.add_argument("--steps", type=int, default=2000, help="batched steps to time")
    parser.add_argument("--minigrid-steps", type=int, default=20000, help="MiniGrid steps to time")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if min(args.num_envs, args.steps, args.minigrid_steps) < 1:
        parser.error("--num-envs, --steps and --minigrid-steps must be positive")

    minigrid, _ = _import_minigrid()  # fail early, before the long part
    import gymnasium

    import goalprox_tutorial

    print(
        f"machine: {platform.platform()}, {platform.machine()}, {os.cpu_count()} CPUs "
        f"({platform.processor() or 'unknown processor'})"
    )
    print(
        f"python {platform.python_version()}, numpy {np.__version__}, gymnasium "
        f"{gymnasium.__version__}, minigrid {getattr(minigrid, '__version__', '?')}, "
        f"goalprox_tutorial {goalprox_tutorial.__version__}"
    )

    nav = navigation_rate(args.num_envs, args.steps, args.seed)
    print(f"NAVIGATION batched ({args.num_envs} envs x {args.steps} steps): {nav:,.0f} env steps/s")
    mg = minigrid_rate(args.minigrid_steps, args.seed)
    print(f"MiniGrid-FourRooms-v0 + FullyObsWrapper, one env ({args.minigrid_steps} steps): {mg:,.0f} env steps/s")
    ratio = nav / mg
    verdict = "met" if ratio >= GOAL_SPEEDUP else "NOT met"
    print(f"speed-up: {ratio:,.1f}x  (goal >= {GOAL_SPEEDUP:g}x: {verdict})")


if __name__ == "__main__":
    main()
