"""Experts that produce the demonstrations (appendix F.1), each on a batch of environments at once.

Introduced in ``notebooks/01_demonstrations.ipynb``.

- NAVIGATION: breadth-first search over the grid, ``bfs_expert_actions``.
- MAZE2D: shortest path over the maze's cells + a PD controller towards the next cell
  (``maze_expert_actions``), the waypoint planner of D4RL's maze2d datasets.
- FETCH PUSH and PICK: scripted controllers on the 16-d state (``fetch_push_expert_actions``,
  ``fetch_pick_expert_actions``), as the authors' were.
- ANT REACH: a policy trained here with PPO on the task's reward (``training.trained_expert``).
- HAND ROTATE: a policy trained here with DDPG + HER on the task's success, as the authors trained
  theirs (``training.trained_expert``).
"""

from __future__ import annotations

import numpy as np

from goalprox_tutorial.tasks import maze2d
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


def optimal_actions(distances: np.ndarray, agent: np.ndarray) -> np.ndarray:
    """Which actions are shortest-path moves: (N, 4) bool for agents (N, 2), given
    ``shortest_distances`` maps (N, H, W).

    An action is optimal when its next cell is one move closer to the goal; an agent on its
    goal, or cut off from it, has none.
    """
    rows = np.arange(len(agent))
    here = distances[rows, agent[:, 0], agent[:, 1]]
    neighbours = agent[:, None, :] + ACTION_DELTAS[None]  # (N, 4, 2)
    there = distances[rows[:, None], neighbours[..., 0], neighbours[..., 1]]
    return (there == here[:, None] - 1) & (there != UNREACHABLE)


def bfs_expert_actions(distances: np.ndarray, agent: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
    """Shortest-path actions (N,) for agents (N, 2), given ``shortest_distances`` maps (N, H, W).

    One of the ``optimal_actions``; ties are broken at random with ``rng`` (or by the lowest
    action index without one). An agent on its goal, or cut off from it, gets action 0.
    """
    n = len(agent)
    optimal = optimal_actions(distances, agent)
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


# --- MAZE2D: shortest path over cells + PD waypoint control ----------------------------------


def maze_next_cells() -> np.ndarray:
    """``next[g, c]``: the free cell to go to from free cell ``c`` on a shortest path to free
    cell ``g`` (indices into ``maze2d.FREE_CELLS``; ``next[g, g] = g``). (26, 26) int64.

    BFS over the 4-connected free cells; among equally short moves the first in ``ACTION_DELTAS``
    order is taken, so the plan is fixed.
    """
    walls = np.broadcast_to(maze2d.MAZE_MAP == 1, (maze2d.NUM_FREE_CELLS, *maze2d.MAZE_MAP.shape))
    distances = shortest_distances(walls, maze2d.FREE_CELLS)  # (26 goals, 8, 8)
    moves = bfs_expert_actions(
        np.repeat(distances, maze2d.NUM_FREE_CELLS, axis=0), np.tile(maze2d.FREE_CELLS, (maze2d.NUM_FREE_CELLS, 1))
    ).reshape(maze2d.NUM_FREE_CELLS, maze2d.NUM_FREE_CELLS)
    following = maze2d.FREE_CELLS[None] + ACTION_DELTAS[moves]  # (26, 26, 2)
    nxt = maze2d.free_cell_index(following)
    on_goal = np.eye(maze2d.NUM_FREE_CELLS, dtype=bool)
    return np.where(on_goal, np.arange(maze2d.NUM_FREE_CELLS)[:, None], nxt)


MAZE_NEXT_CELLS = maze_next_cells()
MAZE_GAINS = (10.0, 1.0)  # PD gains (p, d) of D4RL's waypoint controller


def maze_expert_actions(states: np.ndarray, noise: float = 0.0, rng: np.random.Generator | None = None) -> np.ndarray:
    """Waypoint actions (N, 2) in [-1, 1] for MAZE2D states (N, 6).

    The target is the centre of the next cell on a shortest path to the goal's cell, or the goal
    itself once in its cell; the action is ``p * (target - position) - d * velocity``, plus
    Gaussian noise of std ``noise`` (drawn from ``rng``), clipped to [-1, 1].
    """
    states = np.asarray(states, dtype=np.float64)
    position, velocity, goal = states[:, 0:2], states[:, 2:4], states[:, 4:6]
    here = maze2d.free_cell_index(maze2d.position_cells(position))
    goal_cell = maze2d.free_cell_index(maze2d.position_cells(goal))
    if (here < 0).any() or (goal_cell < 0).any():
        raise ValueError("a position or goal lies outside the free cells of the maze")
    nxt = MAZE_NEXT_CELLS[goal_cell, here]
    target = np.where(
        (nxt == goal_cell)[:, None] & (here == goal_cell)[:, None], goal, maze2d.cell_centres(maze2d.FREE_CELLS[nxt])
    )
    p, d = MAZE_GAINS
    actions = p * (target - position) - d * velocity
    if noise > 0:
        if rng is None:
            raise ValueError("noise > 0 needs an rng")
        actions = actions + rng.normal(0.0, noise, size=actions.shape)
    return np.clip(actions, -1.0, 1.0)


# --- FETCH: scripted experts on the 16-d state (fetch.STATE_LAYOUT) ---------------------------

FETCH_GAIN = 10.0  # action per metre of position error (an action of 1 asks for 0.05 m)
PUSH_BACK = 0.05  # gripper centre behind the block centre when pushing (block half-width 0.025)
PUSH_TRAVEL = 0.10  # height above the block centre at which the gripper moves around it


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-8)


def fetch_push_expert_actions(states: np.ndarray) -> np.ndarray:
    """Scripted FETCH PUSH actions (N, 3) for states (N, 16): up, across to behind the block (on
    the goal -> block line, ``PUSH_BACK`` back) at ``PUSH_TRAVEL`` height, down, and push towards
    the goal, aiming the gripper where it will be when the block is there."""
    states = np.asarray(states, dtype=np.float64)
    to_goal, grip = states[:, 0:3], states[:, 3:6]  # goal - block, gripper - block
    u = _unit(to_goal[:, :2])  # push direction in the plane
    along = (grip[:, :2] * u).sum(axis=1)  # < 0: behind the block
    lateral = np.linalg.norm(grip[:, :2] - along[:, None] * u, axis=1)
    in_line = (along < -0.03) & (lateral < 0.015)
    height = grip[:, 2]  # of the gripper above the block centre
    behind = -PUSH_BACK * u
    target = grip.copy()  # by default: stay
    descend = in_line & (height > 0.01)
    push = in_line & ~descend
    rise = ~in_line & (height < PUSH_TRAVEL - 0.02)
    across = ~in_line & ~rise
    target[descend, :2], target[descend, 2] = behind[descend], 0.0
    target[push, :2], target[push, 2] = to_goal[push, :2] + behind[push], 0.0
    target[rise, 2] = PUSH_TRAVEL
    target[across, :2], target[across, 2] = behind[across], PUSH_TRAVEL
    return np.clip(FETCH_GAIN * (target - grip), -1.0, 1.0)


def fetch_pick_expert_actions(states: np.ndarray) -> np.ndarray:
    """Scripted FETCH PICK actions (N, 4) for states (N, 16): above the block with the gripper
    open, down, close, then carry the block to the goal."""
    states = np.asarray(states, dtype=np.float64)
    to_goal, grip, fingers = states[:, 0:3], states[:, 3:6], states[:, 14:16]
    aligned = np.linalg.norm(grip[:, :2], axis=1) < 0.01
    at_block = aligned & (np.abs(grip[:, 2]) < 0.01)
    width = fingers.sum(axis=1)
    grasped = at_block & (width < 0.06)  # closed on the block (5 cm wide) rather than open (~0.1)
    actions = np.zeros((len(states), 4))
    # approach: above the block, then down, gripper open
    target = np.where(aligned[:, None], [0.0, 0.0, 0.0], [0.0, 0.0, 0.05])
    actions[:, :3] = FETCH_GAIN * (target - grip)
    actions[:, 3] = 1.0
    actions[at_block, :3] = 0.0
    actions[at_block, 3] = -1.0  # close
    actions[grasped, :3] = FETCH_GAIN * to_goal[grasped]  # carry: the block follows the gripper
    return np.clip(actions, -1.0, 1.0)
