"""What a trained ANT REACH policy does on the 200 evaluation episodes (noise 0): how near it gets
to the goal, whether it leaps or turns over, and its success by the goal's angle.

    python data/diagnostics/ant_reach/probe.py [RUN]    # default: data/experts/ant_reach_stage1

It plays the run's deterministic policy with ``evaluation.goal_completion`` (so its success is the
run's ``goal_completion_deterministic``) and watches steps 1-49 of every episode (at step 50 the
batch has already started its next episodes). Printed: success; the median and quartiles of the
closest distance to the goal; the mean distance every 7 steps; the share of episodes in which the
torso turned upside down (``ant.unhealthy``'s test) or rose above 1.0 m, the torso's height when it
first turned over, and success with and without a turn; success and closest distance by goal angle
(these splits count a success within steps 1-49; the printed total shows whether that is the run's).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from goalprox_tutorial import evaluation, training
from goalprox_tutorial.tasks import ant

EPISODES = evaluation.DEFAULT_EVAL_EPISODES


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", nargs="?", default="data/experts/ant_reach_stage1")
    run = Path(parser.parse_args().run)
    torch.set_num_threads(1)
    result = training.load_trained(run)
    params = {**result.config.env_params(evaluation=True), "noise": 0.0}
    distance, height, up_z, goal = [], [], [], []

    def observe(env: ant.AntReachVecEnv, obs: np.ndarray, running: np.ndarray) -> None:
        if running.all():  # steps 1-49: every episode still in its first 50 steps
            q = env.qpos
            distance.append(np.linalg.norm(env.goal - env.torso_xy, axis=1))
            height.append(q[:, 2].copy())
            up_z.append(ant.torso_up_z(q))
            goal.append(env.goal.copy())

    success_rate = evaluation.goal_completion(result.model, "ant_reach", params, EPISODES, True, observe=observe)
    distance, height, up_z = np.array(distance), np.array(height), np.array(up_z)  # (49, 200)
    goal = goal[0]  # (200, 2), the same at every step
    closest = distance.min(0)
    success = closest < ant.SUCCESS_DISTANCE  # reached within steps 1-49
    turned = (up_z < 0).any(0)
    first_turn = np.argmax(up_z < 0, axis=0)
    angle = np.arctan2(goal[:, 1], goal[:, 0])
    final = json.loads((run / "final.json").read_text())
    print(f"run {run} (commit {final['commit'][:7]}, {final['env_steps']:,} steps)")
    print(f"success {success_rate:.3f} (final.json deterministic: {final['goal_completion_deterministic']:.3f})")
    q25, q50, q75 = np.percentile(closest, [25, 50, 75])
    print(f"closest distance to the goal: median {q50:.2f} m (quartiles {q25:.2f}, {q75:.2f})")
    print("mean distance at steps 1, 8, 15, ..., 43:", np.round(distance.mean(1)[::7], 2).tolist())
    print(
        f"turned upside down: {turned.mean():.3f} of episodes, first at step {np.median(first_turn[turned]) + 1:.0f} "
        f"(median), torso height then {np.median(height[first_turn[turned], np.flatnonzero(turned)]):.2f} m (median)"
    )
    top = ant.HEALTHY_HEIGHT[1]
    print(f"torso above {top} m at some step: {(height > top).any(0).mean():.3f} of episodes")
    print(
        f"success within steps 1-49 {success.mean():.3f}; with a turn {success[turned].mean():.3f} "
        f"({turned.sum()}), without {success[~turned].mean():.3f}"
    )
    print(f"at step 49 the turned torsos are {np.median(height[-1, turned]):.3f} m high (median)")
    print("| goal angle | episodes | success | closest distance (median) |")
    print("|---|---|---|---|")
    edges = np.linspace(0.0, np.pi, 7)
    for low, high in zip(edges[:-1], edges[1:]):
        m = (angle >= low) & (angle < high)
        print(f"| {low:.2f}-{high:.2f} | {m.sum()} | {success[m].mean():.2f} | {np.median(closest[m]):.2f} |")


if __name__ == "__main__":
    main()
