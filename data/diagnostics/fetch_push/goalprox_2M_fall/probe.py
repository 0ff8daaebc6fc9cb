"""What the trained FETCH PUSH 1.75x goalprox policies do: a behaviour probe over the 200 evaluation
episodes of their final checkpoints (the stochastic policy, as ``goal_completion`` measures it).

    python data/diagnostics/fetch_push/goalprox_2M_fall/probe.py [RUN ...]

By default the 2M re-run's goalprox seeds with a ``checkpoint.pt`` here (seed 0's is committed; the
others are the runs' own, uncommitted: re-run the command in their ``final.json`` to get them) and
this folder's control. It prints a markdown table, one row per run: the success rate, the fraction
of episodes that ran out of time (failed), and over all episodes and over the failed ones the
fractions whose block and goal both started inside the demonstrations' boxes (noise 1), in which the
gripper came within 5 cm of the block's centre and in which the block moved 2 cm or more (from where
it was after the first step), and the median distance of the block from the goal after the first
step and at the last step before the episode ended (metres; success is < 0.05, and ends the
episode).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from goalprox_tutorial import evaluation, training
from goalprox_tutorial.tasks import fetch

HERE = Path(__file__).resolve().parent
DATA = HERE.parents[2]
RESULTS = DATA / "results"  # the 2M set
REACH, MOVED = 0.05, 0.02  # metres (the block is 5 cm wide: a pushing gripper stays > 2.5 cm from its centre)


class PushProbe:
    """Per episode: gripper near the block, block moved, block-goal distance at the first and last step."""

    def __init__(self, episodes: int) -> None:
        self.reached = np.zeros(episodes, dtype=bool)
        self.moved = np.zeros(episodes, dtype=bool)
        self.start: np.ndarray | None = None  # block position (episodes, 3) after the first step
        self.first_distance = np.zeros(episodes)
        self.last_distance = np.zeros(episodes)
        self.inside = np.zeros(episodes, dtype=bool)  # block and goal both in the demonstrations' (1x) boxes
        self.step = 0
        self.length = np.zeros(episodes, dtype=np.int64)  # steps of each episode, 0 while it runs

    def __call__(self, env, obs: np.ndarray, running: np.ndarray) -> None:
        distance = np.linalg.norm(obs[:, 0:3], axis=1)  # goal - object (the paper's state layout)
        if self.start is None:
            self.start, self.first_distance = env.object_pos.copy(), distance.copy()
            gripper = env.physics.initial_gripper[:2]
            block = self.start[:, :2] - (gripper + [0.0, fetch.OFFSET])
            goal = (env.goal[:, :2] - (gripper + [0.0, -fetch.OFFSET])) * [1.0, -1.0]  # the goal's box is mirrored
            self.inside = np.all((fetch.BOX[:, 0] <= block) & (block <= fetch.BOX[:, 1]), axis=1) & np.all(
                (fetch.BOX[:, 0] <= goal) & (goal <= fetch.BOX[:, 1]), axis=1
            )
        self.reached |= (np.linalg.norm(obs[:, 3:6], axis=1) < REACH) & running  # gripper - object
        self.moved |= (np.linalg.norm(env.object_pos - self.start, axis=1) >= MOVED) & running
        self.last_distance[running] = distance[running]
        self.step += 1
        self.length[~running & (self.length == 0)] = self.step


def probe(run: Path) -> dict[str, float]:
    result = training.load_trained(run)
    config = result.config
    if config.task != "fetch_push" or config.state_layout != "paper":
        raise ValueError(f"{run}: expected a FETCH PUSH run on the paper's state layout, got {config.task}")
    observer = PushProbe(config.eval_episodes)
    success = evaluation.goal_completion(
        result.model,
        config.task,
        config.env_params(evaluation=True),
        config.eval_episodes,
        False,
        config.seed,
        observer,
    )  # the run's own last evaluation: the same episodes and sampling seed as its final goal completion
    failed = observer.length == config.max_steps  # it ran out of time (success ends an episode)
    numbers = {"success": success, "failed": failed.mean()}
    for name, episodes in (("all", slice(None)), ("failed", failed)):
        numbers |= {
            f"{name}: in 1x boxes": observer.inside[episodes].mean(),
            f"{name}: gripper at block": observer.reached[episodes].mean(),
            f"{name}: block moved": observer.moved[episodes].mean(),
            f"{name}: distance first": float(np.median(observer.first_distance[episodes])),
            f"{name}: distance last": float(np.median(observer.last_distance[episodes])),
        }
    return numbers


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="*", type=Path)
    args = parser.parse_args()
    runs = args.runs or [
        *(run.parent for run in sorted(RESULTS.glob("fetch_push/noise1.75/goalprox/seed*/checkpoint.pt"))),
        *(run.parent for run in sorted(HERE.glob("*/seed*/checkpoint.pt"))),
    ]
    for row, run in enumerate(runs):  # a markdown table, one row per run
        numbers = probe(run)
        if row == 0:
            print("| run | " + " | ".join(numbers) + " |\n|---|" + "---|" * len(numbers))
        name = run.relative_to(DATA) if run.is_relative_to(DATA) else run
        print(f"| `{name}` | " + " | ".join(f"{value:.3f}" for value in numbers.values()) + " |")


if __name__ == "__main__":
    main()
