"""NAVIGATION: the paper's 19x19 four-rooms grid (appendix F.1, Table 1), stepped as one array.

Introduced in ``notebooks/01_demonstrations.ipynb``.

Layout (the MiniGrid FourRooms layout the authors used): walls on the border and on row 9 and
column 9, which split the grid into four 8x8 rooms. Each of the four inner wall segments has one
door, placed at random every episode. Agent start and goal are distinct cells drawn uniformly from
the 256 room cells (or from a fixed subset of them, see *coverage* below).

State: a ``uint8`` array of shape ``(19, 19, 4)``, one-hot per cell over
``(wall, empty, agent, goal)``. When the agent stands on the goal (the final state of a successful
episode) that cell has both the agent and the goal channel set, so the goal stays visible. With
``agent_over_goal=True`` the agent is drawn over the goal instead, as MiniGrid's ``FullyObsWrapper``
in the authors' code: that cell is (0, 0, 1, 0) and no goal is visible in the goal-reached state.

Actions: ``0`` right (+column), ``1`` down (+row), ``2`` left, ``3`` up. Walking into a wall
leaves the agent where it is. Success (reaching the goal) terminates the episode with reward 1;
otherwise it is truncated after ``max_steps`` steps (50 as in Table 1; the authors' code used 100).

Randomness is *counter-based*: episode ``k`` of a copy seeded with ``s`` is a pure function of
``(s, k)``, computed for all copies in one array operation. So a batch of N copies seeded with
``seed`` behaves exactly like N single environments seeded ``seed, seed + 1, ...`` -- with no Python
loop over copies -- and evaluation episodes are reproducible from their seed alone.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

from goalprox_tutorial.tasks.batched import BatchedTaskEnv, SingleTaskEnv
from goalprox_tutorial.tasks.counter_random import episode_random_integers

GRID_SIZE = 19
WALL_INDEX = 9  # the inner walls lie on this row and this column
NUM_CHANNELS = 4
WALL, EMPTY, AGENT, GOAL = range(NUM_CHANNELS)
CHANNEL_NAMES = ("wall", "empty", "agent", "goal")
STATE_SHAPE = (GRID_SIZE, GRID_SIZE, NUM_CHANNELS)
NUM_ACTIONS = 4
ACTION_NAMES = ("right", "down", "left", "up")
ACTION_DELTAS = np.array([[0, 1], [1, 0], [0, -1], [-1, 0]], dtype=np.int64)  # (row, col) moves
DEFAULT_MAX_STEPS = 50
COVERAGE_SEED = 0  # fixes the random order of cells from which coverage subsets are taken


def _room_cells() -> np.ndarray:
    """The 256 cells inside the four rooms, row-major, shape (256, 2) of (row, col)."""
    inside = [i for i in range(1, GRID_SIZE - 1) if i != WALL_INDEX]
    return np.array([(r, c) for r in inside for c in inside], dtype=np.int64)


ROOM_CELLS = _room_cells()
NUM_ROOM_CELLS = len(ROOM_CELLS)  # 256
# Each inner wall segment spans 8 cells; its door is at one of them.
_SEGMENT_STARTS = np.array([1, WALL_INDEX + 1])
DOOR_CHOICES = WALL_INDEX - 1  # 8


def _base_walls() -> np.ndarray:
    walls = np.zeros((GRID_SIZE, GRID_SIZE), dtype=bool)
    walls[[0, -1], :] = walls[:, [0, -1]] = True
    walls[WALL_INDEX, :] = walls[:, WALL_INDEX] = True
    return walls


BASE_WALLS = _base_walls()


def coverage_cells(coverage: float) -> np.ndarray:
    """Indices into ``ROOM_CELLS`` of the cells allowed as starts and goals at ``coverage``.

    A fixed random permutation of the 256 room cells (seed ``COVERAGE_SEED``) is cut after
    ``round(coverage * 256)`` cells, so the subsets are nested: 25% is inside 50% is inside 75%.
    Returns a sorted int64 array of shape (k,).
    """
    coverage = validate_coverage(coverage)
    order = np.random.default_rng(COVERAGE_SEED).permutation(NUM_ROOM_CELLS)
    count = int(round(coverage * NUM_ROOM_CELLS))
    if count < 2:
        raise ValueError(f"coverage={coverage} leaves {count} cell(s); start and goal need 2 distinct")
    return np.sort(order[:count])


def validate_coverage(coverage: float) -> float:
    """Return ``coverage`` as a float, or raise if it is not in (0, 1]."""
    coverage = float(coverage)
    if not 0.0 < coverage <= 1.0:
        raise ValueError(f"coverage must be in (0, 1], got {coverage}")
    return coverage


# --- the dynamics, as functions of arrays -----------------------------------------------------


def sample_layouts(
    seeds: np.ndarray, episodes: np.ndarray, allowed_cells: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Doors, start and goal of episode ``episodes[i]`` of the copy seeded ``seeds[i]``.

    Returns ``doors`` (N, 4) of door offsets in 0..7 (segments: row 9 left, row 9 right,
    column 9 top, column 9 bottom), ``agent`` (N, 2) and ``goal`` (N, 2) cells as (row, col).
    Start and goal are distinct cells of ``allowed_cells`` (indices into ``ROOM_CELLS``).
    """
    k = len(allowed_cells)
    draws = episode_random_integers(seeds, episodes, (DOOR_CHOICES,) * 4 + (k, k - 1))
    start = draws[:, 4]
    goal = (start + 1 + draws[:, 5]) % k  # uniform over the k - 1 other cells
    return draws[:, :4], ROOM_CELLS[allowed_cells[start]], ROOM_CELLS[allowed_cells[goal]]


def door_cells(doors: np.ndarray) -> np.ndarray:
    """(row, col) of the four doors for door offsets ``doors`` (N, 4). Returns (N, 4, 2)."""
    n = len(doors)
    cells = np.empty((n, 4, 2), dtype=np.int64)
    cells[:, 0] = np.stack([np.full(n, WALL_INDEX), _SEGMENT_STARTS[0] + doors[:, 0]], axis=1)
    cells[:, 1] = np.stack([np.full(n, WALL_INDEX), _SEGMENT_STARTS[1] + doors[:, 1]], axis=1)
    cells[:, 2] = np.stack([_SEGMENT_STARTS[0] + doors[:, 2], np.full(n, WALL_INDEX)], axis=1)
    cells[:, 3] = np.stack([_SEGMENT_STARTS[1] + doors[:, 3], np.full(n, WALL_INDEX)], axis=1)
    return cells


def walls_from_doors(doors: np.ndarray) -> np.ndarray:
    """Wall maps of shape (N, 19, 19), bool, for door offsets ``doors`` (N, 4)."""
    n = len(doors)
    walls = np.broadcast_to(BASE_WALLS, (n, GRID_SIZE, GRID_SIZE)).copy()
    cells = door_cells(doors)
    walls[np.arange(n)[:, None], cells[..., 0], cells[..., 1]] = False
    return walls


def render_states(walls: np.ndarray, agent: np.ndarray, goal: np.ndarray, agent_over_goal: bool = False) -> np.ndarray:
    """One-hot states (N, 19, 19, 4) uint8 from walls (N, 19, 19), agent (N, 2) and goal (N, 2);
    ``agent_over_goal``: an agent on its goal hides it (the goal channel cleared there)."""
    n = len(walls)
    states = np.zeros((n, GRID_SIZE, GRID_SIZE, NUM_CHANNELS), dtype=np.uint8)
    states[..., WALL] = walls
    states[..., EMPTY] = ~walls
    rows = np.arange(n)
    states[rows, goal[:, 0], goal[:, 1]] = (0, 0, 0, 1)
    states[rows, agent[:, 0], agent[:, 1], EMPTY] = 0
    states[rows, agent[:, 0], agent[:, 1], AGENT] = 1
    if agent_over_goal:
        states[rows, agent[:, 0], agent[:, 1], GOAL] = 0
    return states


def draw_agent_over_goal(states: np.ndarray) -> np.ndarray:
    """States (..., 19, 19, 4) re-encoded with ``agent_over_goal``: the goal channel cleared where the
    agent stands (only goal-reached states change). For demonstrations collected without it."""
    converted = states.copy()
    converted[..., GOAL] &= 1 - states[..., AGENT]
    return converted


def move_agents(walls: np.ndarray, agent: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """Agents (N, 2) after ``actions`` (N,); a move into a wall leaves the agent in place."""
    target = agent + ACTION_DELTAS[actions]
    blocked = walls[np.arange(len(agent)), target[:, 0], target[:, 1]]
    return np.where(blocked[:, None], agent, target)


def first_invalid_state(states: np.ndarray, final: np.ndarray) -> tuple[int, str] | None:
    """The index and a one-line reason of the first state in ``states`` (T, 19, 19, 4) that breaks
    the encoding of the module docstring, or None if all keep it. ``final`` (T,) bool marks the
    states that end a trajectory: only there may one cell hold both the agent and the goal.

    Every channel is 0 or 1; every cell is exactly one of wall, empty, agent, goal (or agent and
    goal together in a final state); each state has exactly one agent cell and one goal cell, except
    that a final state drawn with ``agent_over_goal`` has none (the agent hides it).
    A few array operations over all states; a Python look at the one state it reports.
    """
    binary = ((states == 0) | (states == 1)).all(axis=(1, 2, 3))
    sums = states.sum(axis=-1, dtype=np.int64)  # (T, 19, 19)
    agent_and_goal = (states[..., AGENT] == 1) & (states[..., GOAL] == 1) & (sums == 2)
    cells_ok = ((sums == 1) | (agent_and_goal & final[:, None, None])).all(axis=(1, 2))
    agents = (states[..., AGENT] == 1).sum(axis=(1, 2))
    goals = (states[..., GOAL] == 1).sum(axis=(1, 2))
    hidden_goal = final & (goals == 0)  # agent_over_goal's goal-reached state
    valid = binary & cells_ok & (agents == 1) & ((goals == 1) | hidden_goal)
    if valid.all():
        return None
    i = int(np.argmin(valid))
    state = states[i]
    if not binary[i]:
        row, col, channel = (int(x) for x in np.argwhere((state != 0) & (state != 1))[0])
        return i, f"channel {CHANNEL_NAMES[channel]} of cell ({row}, {col}) is {state[row, col, channel]}, not 0 or 1"
    if not cells_ok[i]:
        ok = (sums[i] == 1) | (agent_and_goal[i] & final[i])
        row, col = (int(x) for x in np.argwhere(~ok)[0])
        channels = tuple(int(x) for x in state[row, col])
        together = "" if final[i] else " (agent and goal share a cell only in a trajectory's final state)"
        return i, (
            f"cell ({row}, {col}) has (wall, empty, agent, goal) = {channels}, "
            f"expected exactly one of them set{together}"
        )
    name, count = ("agent", agents[i]) if agents[i] != 1 else ("goal", goals[i])
    hidden = " (or 0 in a final state drawn with agent_over_goal)" if name == "goal" else ""
    return i, f"{count} {name} cells, expected exactly 1{hidden}"


AGENT_RGB = (220, 40, 40)  # the agent red and the goal green, in every figure (plotting.AGENT_COLOR, GOAL_COLOR)
GOAL_RGB = (40, 170, 60)


def states_to_rgb(states: np.ndarray) -> np.ndarray:
    """Colour images (..., 19, 19, 3) uint8 of one-hot states (..., 19, 19, 4), for plots: walls
    grey, empty cells white, the agent red, the goal green (the agent on its goal: their mix)."""
    palette = np.array([[70, 70, 70], [245, 245, 245], AGENT_RGB, GOAL_RGB], dtype=np.float32)
    colours = states.astype(np.float32) @ palette
    return (colours / np.maximum(states.sum(-1, keepdims=True), 1)).astype(np.uint8)


# --- environments -----------------------------------------------------------------------------


def _observation_space() -> gym.spaces.Box:
    return gym.spaces.Box(0, 1, shape=STATE_SHAPE, dtype=np.uint8)


class NavigationVecEnv(BatchedTaskEnv):
    """``num_envs`` copies of NAVIGATION stepped together as array operations.

    The ``gymnasium.vector.VectorEnv`` of ``batched.BatchedTaskEnv`` (SAME_STEP autoreset with the
    true last observation in ``info["final_obs"]``, ``reset(seed=s)`` seeds copy ``i`` with
    ``s + i``); observations (num_envs, 19, 19, 4). ``info["success"]`` (num_envs,) bool marks
    copies that reached their goal on this step. ``walls`` (num_envs, 19, 19), ``agent`` and
    ``goal`` (num_envs, 2) hold the layout.
    """

    def __init__(
        self,
        num_envs: int = 1,
        coverage: float = 1.0,
        max_steps: int = DEFAULT_MAX_STEPS,
        seed: int | None = None,
        autoreset_mode: AutoresetMode = AutoresetMode.SAME_STEP,
        agent_over_goal: bool = False,
    ) -> None:
        super().__init__(num_envs, max_steps, _observation_space(), gym.spaces.Discrete(NUM_ACTIONS), autoreset_mode)
        self.coverage = validate_coverage(coverage)
        self.allowed_cells = coverage_cells(self.coverage)
        if not isinstance(agent_over_goal, bool):
            raise ValueError(f"agent_over_goal must be True or False, got {agent_over_goal!r}")
        self.agent_over_goal = agent_over_goal
        if seed is not None:
            self.reset(seed=seed)

    @property
    def params(self) -> dict[str, Any]:
        """The parameters that define this task, as stored with demonstrations."""
        drawn = {"agent_over_goal": True} if self.agent_over_goal else {}
        return {"coverage": self.coverage, "max_steps": self.max_steps, "coverage_seed": COVERAGE_SEED, **drawn}

    def _allocate(self) -> None:
        self.walls = np.zeros((self.num_envs, GRID_SIZE, GRID_SIZE), dtype=bool)
        self.agent = np.zeros((self.num_envs, 2), dtype=np.int64)
        self.goal = np.zeros((self.num_envs, 2), dtype=np.int64)

    def _start_episodes(self, which: np.ndarray) -> None:
        doors, agent, goal = sample_layouts(self._seeds[which], self._episodes[which], self.allowed_cells)
        self.walls[which] = walls_from_doors(doors)
        self.agent[which] = agent
        self.goal[which] = goal

    def observe(self) -> np.ndarray:
        """The one-hot states (num_envs, 19, 19, 4)."""
        return render_states(self.walls, self.agent, self.goal, self.agent_over_goal)

    def _observe_copies(self, which: np.ndarray) -> np.ndarray:
        return render_states(self.walls[which], self.agent[which], self.goal[which], self.agent_over_goal)

    def _advance(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
        """Move every agent by ``actions`` (num_envs,) in 0..3; reaching the goal ends the episode."""
        self.agent = move_agents(self.walls, self.agent, actions)
        terminated = (self.agent == self.goal).all(axis=1)
        return terminated.astype(np.float32), terminated, {"success": terminated.copy()}


class NavigationEnv(SingleTaskEnv):
    """A single NAVIGATION environment (``gymnasium.Env``), the same dynamics as one batch copy.

    ``reset(seed=s)`` then plays episodes 0, 1, 2, ... of seed ``s``, exactly as copy ``i`` of a
    ``NavigationVecEnv`` reset with seed ``s - i``. ``render()`` returns an RGB image (19, 19, 3).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        coverage: float = 1.0,
        max_steps: int = DEFAULT_MAX_STEPS,
        render_mode: str | None = None,
        agent_over_goal: bool = False,
    ) -> None:
        batch = NavigationVecEnv(
            1, coverage, max_steps, autoreset_mode=AutoresetMode.DISABLED, agent_over_goal=agent_over_goal
        )
        super().__init__(batch, render_mode)

    def state(self) -> np.ndarray:
        """The current one-hot state (19, 19, 4)."""
        return self._batch.observe()[0]

    def _render(self) -> np.ndarray:
        return states_to_rgb(self.state())


def channel_cells(states: np.ndarray, channel: int) -> np.ndarray:
    """(row, col) of the single cell with ``channel`` set, for states (..., 19, 19, 4) -> (..., 2)."""
    flat = states[..., channel].reshape(*states.shape[:-3], GRID_SIZE * GRID_SIZE).argmax(-1)
    return np.stack(np.divmod(flat, GRID_SIZE), axis=-1)


def agent_cells(states: np.ndarray) -> np.ndarray:
    """Agent (row, col) in each state: (..., 19, 19, 4) -> (..., 2)."""
    return channel_cells(states, AGENT)


def goal_cells(states: np.ndarray) -> np.ndarray:
    """Goal (row, col) in each state: (..., 19, 19, 4) -> (..., 2)."""
    return channel_cells(states, GOAL)


def states_for_every_agent_cell(walls: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The states of one layout with the agent placed on each room cell in turn.

    walls: (19, 19) bool; goal: (2,). Returns states (256, 19, 19, 4) and the agent cells
    (256, 2) -- the cell equal to the goal gives the final (goal-reached) state. For heatmaps.
    """
    count = NUM_ROOM_CELLS
    states = render_states(np.broadcast_to(walls, (count, *walls.shape)), ROOM_CELLS, np.broadcast_to(goal, (count, 2)))
    return states, ROOM_CELLS
