"""Does a trained MAZE2D policy reach its goal, and does it stay there?

    python data/diagnostics/maze2d/reach_and_stay.py RUN_DIR [RUN_DIR ...]

Each RUN_DIR holds the ``checkpoint.pt`` a ``train``/``sweep`` run writes (not committed: rerun the
command in its ``final.json`` to get it). Plays the 200 evaluation episodes at 100% coverage with
the stochastic policy (actions seeded with the run's seed, as the run's own evaluations) and prints, per run, the
fraction of episodes whose ball is at the goal at the last step (goal completion), the fraction
that is ever at the goal, and the median step of the first visit.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch
from gymnasium.vector import AutoresetMode

from goalprox_tutorial import make_env
from goalprox_tutorial.evaluation import DEFAULT_EVAL_EPISODES, eval_seeds
from goalprox_tutorial.ppo import ActorCritic
from goalprox_tutorial.tasks import get_task


@torch.no_grad()
def reach_and_stay(run_dir: Path, episodes: int = DEFAULT_EVAL_EPISODES) -> dict[str, float]:
    spec = get_task("maze2d")
    model = ActorCritic(spec.state_shape, spec.action_space, normalize_obs=True)
    checkpoint = torch.load(run_dir / "checkpoint.pt", weights_only=True)
    model.load_state_dict(checkpoint["policy"])
    env = make_env("maze2d", num_envs=episodes, coverage=1.0, autoreset_mode=AutoresetMode.DISABLED)
    obs, _ = env.reset(seed=eval_seeds(episodes).tolist())
    torch.manual_seed(checkpoint["config"]["seed"])
    first_visit = np.full(episodes, -1)
    for t in range(env.max_steps):
        actions, _ = model.act(torch.as_tensor(obs))
        obs, _, _, _, info = env.step(actions.numpy())
        first_visit[(first_visit < 0) & info["at_goal"]] = t + 1
    visited = first_visit > 0
    return {
        "at the goal at the last step": float(info["at_goal"].mean()),
        "ever at the goal": float(visited.mean()),
        "median first visit (step)": float(np.median(first_visit[visited])) if visited.any() else float("nan"),
    }


if __name__ == "__main__":
    torch.set_num_threads(1)
    for run in sys.argv[1:]:
        stats = reach_and_stay(Path(run))
        print(run + ": " + ", ".join(f"{key} {value:.3f}" for key, value in stats.items()))
