"""FETCH PICK: does a trained run's proximity function still pay for the expert's moves?

    python data/diagnostics/fetch_pick/proximity_along_paths.py [RUN] [--episodes 200]

For a finished goalprox run (default: the seed-0 run at 1.75x with the statistics taken in after
PPO's update, ``after_update_2.5M/``, whose checkpoint is committed) it prints the ensemble's
mean f (no clipping, no uncertainty penalty) step by step along three kinds of paths, each over
``--episodes`` fresh episodes (environment seeds 10,000,000 and up, none a demonstration's or an
evaluation's): the scripted expert at noise 1 (the demonstrations' box), the scripted expert at
the run's noise, and the run's own policy (deterministic actions) at the run's noise; and f on the
demonstrations' states by steps before their end. f rising along the expert's path at the run's
noise means the reward f(s') - f(s) pays for expert-like moves there.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from goalprox_tutorial import training
from goalprox_tutorial.experts import fetch_pick_expert_actions

RUN = Path(__file__).resolve().parent / "after_update_2.5M" / "goalprox" / "seed0"
FRESH_SEED = 10_000_000
STEPS = 25  # the expert's episodes last 20-23 steps at noise 1


def mean_f_along(ensemble: torch.nn.Module, act, noise: float, episodes: int, steps: int) -> np.ndarray:
    """Mean f (steps,) over ``episodes`` fresh FETCH PICK episodes at ``noise`` played by ``act``
    (an episode that ends is replaced by the next one, as in training)."""
    env = training.make_env("fetch_pick", num_envs=episodes, noise=noise)
    obs, _ = env.reset(seed=FRESH_SEED)
    means = []
    with torch.no_grad():
        for _ in range(steps):
            means.append(ensemble(torch.as_tensor(obs)).mean(0).mean().item())
            obs, *_ = env.step(act(obs))
    return np.array(means)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", nargs="?", type=Path, default=RUN)
    parser.add_argument("--episodes", type=int, default=200)
    args = parser.parse_args()
    trained = training.load_trained(args.run)
    ensemble, noise = trained.reward_source.ensemble, trained.config.noise
    demos = training.load_training_demos(trained.config)
    with torch.no_grad():
        for before in (20, 15, 10, 5, 0):
            states = torch.stack([torch.as_tensor(o[max(len(o) - 1 - before, 0)]) for o in demos.observations])
            print(f"demonstrations, {before:2d} steps before the end: mean f {ensemble(states).mean().item():.3f}")
    policy = training.deterministic_actions(trained.model)
    for name, act, at in (
        ("expert, noise 1", fetch_pick_expert_actions, 1.0),
        (f"expert, noise {noise:g}", fetch_pick_expert_actions, noise),
        (f"trained policy, noise {noise:g}", policy, noise),
    ):
        path = mean_f_along(ensemble, act, at, args.episodes, STEPS)
        print(f"{name:28s} mean f at steps 0, 3, ..., 24: " + " ".join(f"{v:.3f}" for v in path[::3]))


if __name__ == "__main__":
    main()
