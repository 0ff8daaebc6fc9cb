"""How many shortest-path actions each state of the 100%-coverage demonstrations has, and the
lowest cross-entropy any policy can reach on them (the BFS expert breaks ties at random).

    python data/diagnostics/navigation/bc_controls/action_ties.py
"""

import numpy as np

from goalprox_tutorial import experts
from goalprox_tutorial.baselines.common import expert_transitions
from goalprox_tutorial.config import TrainConfig
from goalprox_tutorial.demos import Demonstrations
from goalprox_tutorial.runs import load_training_demos
from goalprox_tutorial.tasks import navigation


def shortest_path_actions(demos: Demonstrations) -> np.ndarray:
    """(K, 4) bool: which actions are shortest-path moves in each of the K demonstration states."""
    states = expert_transitions(demos).states.numpy()
    walls, goal = states[..., navigation.WALL].astype(bool), experts.channel_cells(states, navigation.GOAL)
    return experts.optimal_actions(
        experts.shortest_distances(walls, goal), experts.channel_cells(states, navigation.AGENT)
    )


if __name__ == "__main__":
    optimal = shortest_path_actions(load_training_demos(TrainConfig.for_task("navigation", coverage=1.0))).sum(1)
    print(
        f"{len(optimal)} expert states; states with k shortest-path actions, k = 0..4: "
        f"{np.bincount(optimal, minlength=5)}"
    )
    print(f"lowest reachable cross-entropy (mean log k): {np.log(np.maximum(optimal, 1)).mean():.3f} (ln 4 = 1.386)")
