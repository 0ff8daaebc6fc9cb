"""Goal completion of a finished NAVIGATION BC run at 50-, 100- and 200-step episodes (1,000
evaluation episodes at 100% coverage, stochastic and deterministic policy).

    python data/diagnostics/navigation/bc_controls/episode_length.py RUN_DIR
"""

import sys

import torch

from goalprox_tutorial import evaluation, training

torch.set_num_threads(1)
run = training.load_trained(sys.argv[1])
for max_steps in (50, 100, 200):
    params = {"coverage": 1.0, "max_steps": max_steps}
    stochastic = evaluation.goal_completion(run.model, "navigation", params, episodes=1000)
    deterministic = evaluation.goal_completion(run.model, "navigation", params, episodes=1000, deterministic=True)
    print(f"{max_steps}-step episodes: goal completion {stochastic:.3f} (deterministic {deterministic:.3f})")
