"""NAVIGATION: the paper's 19x19 four-rooms grid (appendix F.1, Table 1), stepped as one array.

Introduced in ``notebooks/01_demonstrations.ipynb``.

Layout (the MiniGrid FourRooms layout the authors used): walls on the border and on row 9 and
column 9, which split the grid into four 8x8 rooms. Each of the four inner wall segments has one
door, placed at random every episode. Agent start and goal are distinct cells drawn uniformly from
the 256 room cells (or from a fixed subset of them, see *coverage* below).

State: a ``uint8`` array of shape ``(19, 19, 4)``, one-hot per cell over
``(wall, empty, agent, goal)``. When the agent stands on the goal (the final state of a successful
episode) that cell has both the agent and the goal channel set, so the goal stays visible.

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
from gymnasium.vector import AutoresetMode, VectorEnv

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


def render_states(walls: np.ndarray, agent: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """One-hot states (N, 19, 19, 4) uint8 from walls (N, 19, 19), agent (N, 2) and goal (N, 2)."""
    n = len(walls)
    states = np.zeros((n, GRID_SIZE, GRID_SIZE, NUM_CHANNELS), dtype=np.uint8)
    states[..., WALL] = walls
    states[..., EMPTY] = ~walls
    rows = np.arange(n)
    states[rows, goal[:, 0], goal[:, 1]] = (0, 0, 0, 1)
    states[rows, agent[:, 0], agent[:, 1], EMPTY] = 0
    states[rows, agent[:, 0], agent[:, 1], AGENT] = 1
    return states


def move_agents(walls: np.ndarray, agent: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """Agents (N, 2) after ``actions`` (N,); a move into a wall leaves the agent in place."""
    target = agent + ACTION_DELTAS[actions]
    blocked = walls[np.arange(len(agent)), target[:, 0], target[:, 1]]
    return np.where(blocked[:, None], agent, target)


def states_to_rgb(states: np.ndarray) -> np.ndarray:
    """Colour images (..., 19, 19, 3) uint8 of one-hot states (..., 19, 19, 4), for plots."""
    palette = np.array(
        [[70, 70, 70], [245, 245, 245], [220, 40, 40], [40, 170, 60]], dtype=np.float32
    )  # wall grey, empty white, agent red, goal green
    colours = states.astype(np.float32) @ palette
    return (colours / np.maximum(states.sum(-1, keepdims=True), 1)).astype(np.uint8)


# --- environments -----------------------------------------------------------------------------


def _observation_space() -> gym.spaces.Box:
    return gym.spaces.Box(0, 1, shape=STATE_SHAPE, dtype=np.uint8)


class NavigationVecEnv(VectorEnv):
    """``num_envs`` copies of NAVIGATION stepped together as array operations.

    Follows ``gymnasium.vector.VectorEnv``: ``step`` returns batched
    ``(obs, reward, terminated, truncated, info)`` with termination (goal reached) and truncation
    (time limit) separate. Autoreset mode is ``SAME_STEP``: a copy whose episode ended is reset in
    the same ``step`` call, ``obs`` holds its new first observation, and the true last observation
    is in ``info["final_obs"]`` (shape (num_envs, 19, 19, 4), valid where ``info["_final_obs"]``).
    ``info["success"]`` (num_envs,) bool marks copies that reached their goal on this step.
    With ``autoreset_mode=AutoresetMode.DISABLED`` nothing is reset until ``reset()`` is called.

    ``reset(seed=s)`` seeds copy ``i`` with ``s + i`` (or ``seed[i]`` for a list of seeds).
    """

    def __init__(
        self,
        num_envs: int = 1,
        coverage: float = 1.0,
        max_steps: int = DEFAULT_MAX_STEPS,
        seed: int | None = None,
        autoreset_mode: AutoresetMode = AutoresetMode.SAME_STEP,
    ) -> None:
        if autoreset_mode not in (AutoresetMode.SAME_STEP, AutoresetMode.DISABLED):
            raise ValueError(f"autoreset_mode must be SAME_STEP or DISABLED, got {autoreset_mode}")
        self.metadata = {"autoreset_mode": autoreset_mode, "render_modes": []}
        if num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
        if max_steps < 1:
            raise ValueError(f"max_steps must be at least 1, got {max_steps}")
        self.num_envs = int(num_envs)
        self.coverage = validate_coverage(coverage)
        self.max_steps = int(max_steps)
        self.allowed_cells = coverage_cells(self.coverage)
        self.single_observation_space = _observation_space()
        self.single_action_space = gym.spaces.Discrete(NUM_ACTIONS)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)
        self._seeds = np.zeros(num_envs, dtype=np.uint64)
        self._episodes = np.zeros(num_envs, dtype=np.uint64)
        self._needs_reset = True
        if seed is not None:
            self.reset(seed=seed)

    @property
    def params(self) -> dict[str, Any]:
        """The parameters that define this task, as stored with demonstrations."""
        return {"coverage": self.coverage, "max_steps": self.max_steps, "coverage_seed": COVERAGE_SEED}

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict]:
        """Start a new episode in every copy. Returns obs (num_envs, 19, 19, 4) and info."""
        if seed is None:
            if self._needs_reset:  # never seeded: draw fresh entropy, as gymnasium does
                entropy = np.random.SeedSequence().generate_state(1, dtype=np.uint64)[0]
                self._seeds = entropy + np.arange(self.num_envs, dtype=np.uint64)
                self._episodes[:] = 0
            else:
                self._episodes += np.uint64(1)
        else:
            seeds = np.arange(self.num_envs) + seed if np.isscalar(seed) else np.asarray(seed)
            if seeds.shape != (self.num_envs,) or (seeds < 0).any():
                raise ValueError(f"seed must be a non-negative int or {self.num_envs} of them")
            self._seeds = seeds.astype(np.uint64)
            self._episodes[:] = 0
        self._needs_reset = False
        self.walls = np.zeros((self.num_envs, GRID_SIZE, GRID_SIZE), dtype=bool)
        self.agent = np.zeros((self.num_envs, 2), dtype=np.int64)
        self.goal = np.zeros((self.num_envs, 2), dtype=np.int64)
        self.elapsed_steps = np.zeros(self.num_envs, dtype=np.int64)
        self._start_episodes(np.ones(self.num_envs, dtype=bool))
        return self._observe(), {}

    def _start_episodes(self, which: np.ndarray) -> None:
        """Lay out new episodes for the copies where ``which`` (num_envs,) is True."""
        doors, agent, goal = sample_layouts(self._seeds[which], self._episodes[which], self.allowed_cells)
        self.walls[which] = walls_from_doors(doors)
        self.agent[which] = agent
        self.goal[which] = goal
        self.elapsed_steps[which] = 0

    def _observe(self) -> np.ndarray:
        return render_states(self.walls, self.agent, self.goal)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """Move every agent by ``actions`` (num_envs,) ints in 0..3."""
        if self._needs_reset:
            raise RuntimeError("call reset() before step()")
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs,) or not np.isin(actions, range(NUM_ACTIONS)).all():
            raise ValueError(f"actions must be {self.num_envs} integers in 0..3, got {actions!r}")
        self.agent = move_agents(self.walls, self.agent, actions.astype(np.int64))
        self.elapsed_steps += 1
        terminated = (self.agent == self.goal).all(axis=1)
        truncated = ~terminated & (self.elapsed_steps >= self.max_steps)
        reward = terminated.astype(np.float32)
        obs = self._observe()
        info: dict[str, Any] = {"success": terminated.copy()}
        done = terminated | truncated
        if done.any() and self.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP:
            info["final_obs"] = obs.copy()
            info["_final_obs"] = done
            self._episodes[done] += np.uint64(1)
            self._start_episodes(done)
            obs[done] = render_states(self.walls[done], self.agent[done], self.goal[done])
        return obs, reward, terminated, truncated, info


class NavigationEnv(gym.Env):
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
    ) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self._batch = NavigationVecEnv(
            num_envs=1, coverage=coverage, max_steps=max_steps, autoreset_mode=AutoresetMode.DISABLED
        )
        self.observation_space = _observation_space()
        self.action_space = gym.spaces.Discrete(NUM_ACTIONS)
        self._episode_over = False

    @property
    def params(self) -> dict[str, Any]:
        return self._batch.params

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        obs, _ = self._batch.reset(seed=seed)
        self._episode_over = False
        return obs[0], {}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self._episode_over:
            raise RuntimeError("the episode is over: call reset()")
        obs, reward, terminated, truncated, info = self._batch.step(np.array([action]))
        self._episode_over = bool(terminated[0] or truncated[0])
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), {"success": bool(terminated[0])}

    def state(self) -> np.ndarray:
        """The current one-hot state (19, 19, 4)."""
        return render_states(self._batch.walls, self._batch.agent, self._batch.goal)[0]

    def render(self) -> np.ndarray | None:
        if self.render_mode == "rgb_array":
            return states_to_rgb(self.state())
        return None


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
    states = render_states(
        np.broadcast_to(walls, (count, *walls.shape)), ROOM_CELLS, np.broadcast_to(goal, (count, 2))
    )
    return states, ROOM_CELLS
