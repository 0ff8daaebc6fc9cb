"""Experts that produce the demonstrations. NAVIGATION: breadth-first search (appendix F.1).

Introduced in ``notebooks/01_demonstrations.ipynb``. Everything works on a batch of grids at once.
"""

from __future__ import annotations

import numpy as np

from goalprox_tutorial.tasks.navigation import (
    ACTION_DELTAS,
    AGENT,
    GOAL,
    NUM_ACTIONS,
    WALL,
    channel_cells,
)

UNREACHABLE = -1


def shortest_distances(walls: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """BFS distance (in moves) from every cell to ``goal``, for a batch of grids.

    walls: (N, H, W) bool; goal: (N, 2) as (row, col). Returns (N, H, W) int64, ``UNREACHABLE``
    for walls and cells cut off from the goal. BFS runs as a wave: each iteration grows the
    reached set by one move in all grids at once.
    """
    n = len(walls)
    distances = np.full(walls.shape, UNREACHABLE, dtype=np.int64)
    frontier = np.zeros(walls.shape, dtype=bool)
    frontier[np.arange(n), goal[:, 0], goal[:, 1]] = True
    reached = frontier.copy()
    distances[frontier] = 0
    step = 0
    while frontier.any():
        step += 1
        grown = np.zeros_like(frontier)
        grown[:, 1:, :] |= frontier[:, :-1, :]
        grown[:, :-1, :] |= frontier[:, 1:, :]
        grown[:, :, 1:] |= frontier[:, :, :-1]
        grown[:, :, :-1] |= frontier[:, :, 1:]
        frontier = grown & ~walls & ~reached
        distances[frontier] = step
        reached |= frontier
    return distances


def bfs_expert_actions(
    distances: np.ndarray, agent: np.ndarray, rng: np.random.Generator | None = None
) -> np.ndarray:
    """Shortest-path actions (N,) for agents (N, 2), given ``shortest_distances`` maps (N, H, W).

    Every action whose next cell is one move closer to the goal is optimal; ties are broken at
    random with ``rng`` (or by the lowest action index without one). An agent on its goal, or
    cut off from it, gets action 0.
    """
    n = len(agent)
    rows = np.arange(n)
    here = distances[rows, agent[:, 0], agent[:, 1]]
    neighbours = agent[:, None, :] + ACTION_DELTAS[None]  # (N, 4, 2)
    there = distances[rows[:, None], neighbours[..., 0], neighbours[..., 1]]
    optimal = (there == here[:, None] - 1) & (there != UNREACHABLE)
    # Scores in [0, 1) pick among the optimal actions; non-optimal ones score -1.
    if rng is not None:
        scores = rng.random((n, NUM_ACTIONS))
    else:
        scores = np.broadcast_to(1.0 - np.arange(NUM_ACTIONS) / NUM_ACTIONS, (n, NUM_ACTIONS))
    return np.where(optimal, scores, -1.0).argmax(axis=1)


def distances_from_states(states: np.ndarray) -> np.ndarray:
    """Shortest distance from the agent to the goal, read off one-hot NAVIGATION states.

    states: (B, 19, 19, 4). Returns (B,) int64. Used by the ``bfs-oracle`` control reward.
    """
    walls = states[..., WALL].astype(bool)
    goal, agent = channel_cells(states, GOAL), channel_cells(states, AGENT)
    return shortest_distances(walls, goal)[np.arange(len(states)), agent[:, 0], agent[:, 1]]
