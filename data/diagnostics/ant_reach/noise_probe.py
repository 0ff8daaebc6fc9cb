"""Which part of ANT REACH's initial-state noise a policy trained without it fails on.

    python data/diagnostics/ant_reach/noise_probe.py [RUN ...]    # default: data/experts/ant_reach

The authors' ``reset_model`` adds the noise knob's uniform noise to every entry of the initial
``qpos``: the ant's torso position and orientation, its 8 joints, and the goal marker's free joint
(its height and orientation; its x and y are then set to the goal). The package's default puts it
on the ant's entries only; ``marker_noise=True`` is the authors' version. This plays each run's
deterministic policy on the 200 evaluation episodes at noise 0.05 with that noise kept on only
some of the entries, the rest at their noiseless values (``ant.sample_episodes`` restricted), and
prints the success of each, then that of the environment itself with and without ``marker_noise``.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from goalprox_tutorial import evaluation, training
from goalprox_tutorial.tasks import ant

NOISE = 0.05
ENTRIES = {  # qpos entries that keep their noise
    "none (noise 0)": [],
    "all (the authors' code)": list(range(ant.NQ)),
    "torso height and orientation": list(range(2, 7)),
    "8 joints": list(range(7, ant.MARKER_QPOS.start)),
    "ant (torso and joints; the default)": list(range(ant.MARKER_QPOS.start)),
    "goal marker (height, orientation)": list(
        range(ant.MARKER_QPOS.start + 2, ant.MARKER_QPOS.stop)
    ),  # x, y: set to the goal
}


def restricted(keep: list[int]):
    """``ant.sample_episodes`` with the qpos noise kept on ``keep`` only."""
    original = ant.sample_episodes

    def sample(seeds: np.ndarray, episodes: np.ndarray, noise: float, marker_noise: bool = False):
        qpos, qvel, goal = original(seeds, episodes, noise, marker_noise=True)  # the noise on every entry
        clean, _, _ = original(seeds, episodes, 0.0)
        mask = np.zeros(ant.NQ, dtype=bool)
        mask[keep] = True
        return np.where(mask, qpos, clean), qvel, goal

    return sample


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="*", default=["data/experts/ant_reach"])
    runs = parser.parse_args().runs
    torch.set_num_threads(1)
    original = ant.sample_episodes
    for run in runs:
        result = training.load_trained(run)
        params = {**result.config.env_params(evaluation=True), "noise": NOISE}
        print(f"{run} ({result.config.method}), deterministic, noise {NOISE} on:")
        for name, keep in ENTRIES.items():
            ant.sample_episodes = restricted(keep)
            try:
                success = evaluation.goal_completion(result.model, "ant_reach", params, deterministic=True)
            finally:
                ant.sample_episodes = original
            print(f"  {name:<36} {success:.3f}")
        for marker_noise in (False, True):  # the environment itself, unpatched
            success = evaluation.goal_completion(
                result.model, "ant_reach", {**params, "marker_noise": marker_noise}, deterministic=True
            )
            print(f"  {f'the environment, marker_noise={marker_noise}':<36} {success:.3f}")


if __name__ == "__main__":
    main()
