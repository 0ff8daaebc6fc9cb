"""How many shortest-path actions each state of the 100%-coverage demonstrations has, and the
lowest cross-entropy any policy can reach on them (the BFS expert breaks ties at random).

    python data/diagnostics/navigation/bc_controls/action_ties.py
"""

import numpy as np

from goalprox_tutorial import experts
from goalprox_tutorial.baselines.common import expert_transitions
from goalprox_tutorial.config import TrainConfig
from goalprox_tutorial.runs import load_training_demos
from goalprox_tutorial.tasks import navigation

states = expert_transitions(load_training_demos(TrainConfig.for_task("navigation", coverage=1.0))).states.numpy()
distances = experts.shortest_distances(
    states[..., navigation.WALL].astype(bool), experts.channel_cells(states, navigation.GOAL)
)
agent = experts.channel_cells(states, navigation.AGENT)
rows = np.arange(len(states))
here = distances[rows, agent[:, 0], agent[:, 1]]
neighbours = agent[:, None, :] + experts.ACTION_DELTAS[None]
there = distances[rows[:, None], neighbours[..., 0], neighbours[..., 1]]
optimal = ((there == here[:, None] - 1) & (there != experts.UNREACHABLE)).sum(1)
print(
    f"{len(states)} expert states; states with k shortest-path actions, k = 0..4: {np.bincount(optimal, minlength=5)}"
)
print(f"lowest reachable cross-entropy (mean log k): {np.log(np.maximum(optimal, 1)).mean():.3f} (ln 4 = 1.386)")
