"""MAZE2D: a point mass in the D4RL ``maze2d-medium`` maze (appendix F.1, Table 1), batched.

Introduced in ``notebooks/01b_mujoco_tasks.ipynb``.

The maze is gymnasium-robotics' ``PointMaze_Medium`` (the D4RL layout): an 8x8 grid of unit
cells whose border and 18 inner cells are walls, leaving 26 free cells. Cell (row, col) has its
centre at ``x = col + 0.5 - 4``, ``y = 4 - (row + 0.5)``. The agent is a ball of radius 0.1 on two
slide joints, pushed by two motors (gear 100); the physics is gymnasium-robotics' own MuJoCo model.

State (6,) float32, ``STATE_LAYOUT``: position x, y; velocity vx, vy; goal x, y.
Action (2,) in [-1, 1]: the motor commands along x and y (the paper's "velocity" control: the
force sets the ball's velocity, clipped to [-5, 5] before each step as gymnasium-robotics does).

Episode: start and goal are the centres of a start cell and a (different) goal cell, each moved by
uniform noise in [-0.25, 0.25] per axis (gymnasium-robotics' ``position_noise_range``). The ball
is at the goal when within ``SUCCESS_DISTANCE`` = 0.5 of it (the authors' code; gymnasium-robotics
uses 0.45). Episodes last ``max_steps`` = 400 steps (the paper shortened maze2d-medium's 600).

- Training and evaluation (``terminate_on_success=False``, the authors' code): an episode never
  ends early, and it is a success if the ball is at the goal at its last step -- so the agent
  must reach the goal *and stay*. (Counting any visit would be far easier: a random policy
  touches the goal in about a fifth of the episodes.) ``info["success"]`` is set on the last
  step only; ``info["at_goal"]`` on every step.
- Demonstrations (``terminate_on_success=True``): the episode ends when the goal is reached, so
  every demonstration ends at its goal state (as the authors cut theirs at the first success).

Coverage (the authors' code): two independent fixed permutations of the 26 free cells, the first
``ceil(coverage * 26)`` of one for starts and of the other for goals (so 25% = 7 start and 7
goal cells, nested across coverages). Agent training and evaluation always use 100%.

Batching: all copies are stepped by one ``mujoco.rollout`` call (C code, no Python loop over
copies) from their (qpos, qvel) state; random starts and goals are counter-based
(``counter_random``), so N copies seeded ``seed`` are N single environments seeded
``seed, seed + 1, ...``.
"""

from __future__ import annotations

import functools
import math
import os
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium.vector import AutoresetMode
from mujoco import rollout

from goalprox_tutorial.tasks.batched import BatchedTaskEnv, SingleTaskEnv, state_box
from goalprox_tutorial.tasks.counter_random import episode_random_uniforms
from goalprox_tutorial.tasks.navigation import AGENT_RGB, GOAL_RGB, validate_coverage

# gymnasium-robotics.envs.maze.maps.MEDIUM_MAZE (1 = wall), copied so the task is readable here
MAZE_MAP = np.array(
    [
        [1, 1, 1, 1, 1, 1, 1, 1],
        [1, 0, 0, 1, 1, 0, 0, 1],
        [1, 0, 0, 1, 0, 0, 0, 1],
        [1, 1, 0, 0, 0, 1, 1, 1],
        [1, 0, 0, 1, 0, 0, 0, 1],
        [1, 0, 1, 0, 0, 1, 0, 1],
        [1, 0, 0, 0, 1, 0, 0, 1],
        [1, 1, 1, 1, 1, 1, 1, 1],
    ],
    dtype=np.int64,
)
FREE_CELLS = np.argwhere(MAZE_MAP == 0)  # (26, 2) of (row, col), row-major
NUM_FREE_CELLS = len(FREE_CELLS)
STATE_LAYOUT = ("x", "y", "vx", "vy", "goal_x", "goal_y")
STATE_SHAPE = (len(STATE_LAYOUT),)
ACTION_SHAPE = (2,)
DEFAULT_MAX_STEPS = 400
SUCCESS_DISTANCE = 0.5
POSITION_NOISE = 0.25
MAX_SPEED = 5.0
COVERAGE_SEEDS = (0, 1)  # the permutations of free cells for starts and for goals
_CENTRE = MAZE_MAP.shape[0] / 2


def cell_centres(cells: np.ndarray) -> np.ndarray:
    """(..., 2) cells (row, col) -> (..., 2) positions (x, y) of their centres."""
    cells = np.asarray(cells, dtype=np.float64)
    return np.stack([cells[..., 1] + 0.5 - _CENTRE, _CENTRE - (cells[..., 0] + 0.5)], axis=-1)


def position_cells(positions: np.ndarray) -> np.ndarray:
    """(..., 2) positions (x, y) -> (..., 2) int64 cells (row, col) that contain them."""
    positions = np.asarray(positions, dtype=np.float64)
    col = np.floor(positions[..., 0] + _CENTRE)
    row = np.floor(_CENTRE - positions[..., 1])
    return np.stack([row, col], axis=-1).astype(np.int64)


def free_cell_index(cells: np.ndarray) -> np.ndarray:
    """(..., 2) cells -> (...) their index into ``FREE_CELLS`` (-1 for a wall cell)."""
    table = np.full(MAZE_MAP.shape, -1, dtype=np.int64)
    table[FREE_CELLS[:, 0], FREE_CELLS[:, 1]] = np.arange(NUM_FREE_CELLS)
    cells = np.clip(np.asarray(cells), 0, MAZE_MAP.shape[0] - 1)
    return table[cells[..., 0], cells[..., 1]]


def states_at_rest_over_the_maze(goal: np.ndarray, per_cell: int = 5) -> np.ndarray:
    """States with the ball at rest at ``per_cell`` x ``per_cell`` points of every free cell and
    the goal at ``goal`` (2,) (x, y): (26 * per_cell**2, 6) float32, positions in ``[:, :2]``.
    For heatmaps of a function of the state (``plotting.plot_maze_values``)."""
    offsets = (np.arange(per_cell) + 0.5) / per_cell - 0.5  # evenly inside a unit cell
    grid = np.stack(np.meshgrid(offsets, offsets, indexing="ij"), -1).reshape(-1, 2)
    positions = (cell_centres(FREE_CELLS)[:, None, :] + grid[None]).reshape(-1, 2)
    states = np.zeros((len(positions), len(STATE_LAYOUT)), dtype=np.float32)
    states[:, :2], states[:, 4:] = positions, np.asarray(goal, dtype=np.float32)
    return states


def coverage_cells(coverage: float) -> tuple[np.ndarray, np.ndarray]:
    """Indices into ``FREE_CELLS`` of the start cells and of the goal cells at ``coverage``:
    the first ``ceil(coverage * 26)`` of two fixed permutations (seeds ``COVERAGE_SEEDS``),
    each returned sorted, int64 (k,)."""
    coverage = validate_coverage(coverage)
    count = math.ceil(round(coverage * NUM_FREE_CELLS, 9))
    starts, goals = (np.random.default_rng(s).permutation(NUM_FREE_CELLS)[:count] for s in COVERAGE_SEEDS)
    if count == 1 and starts[0] == goals[0]:
        raise ValueError(f"coverage={coverage} leaves one start cell equal to the one goal cell")
    return np.sort(starts), np.sort(goals)


def sample_episodes(
    seeds: np.ndarray, episodes: np.ndarray, start_cells: np.ndarray, goal_cells: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Start and goal positions (N, 2) of episode ``episodes[i]`` of the copy seeded ``seeds[i]``.

    The start cell is uniform over ``start_cells``, the goal cell uniform over the ``goal_cells``
    other than the start cell (indices into ``FREE_CELLS``); each position is its cell centre
    plus uniform noise in [-0.25, 0.25]^2.
    """
    u = episode_random_uniforms(seeds, episodes, 6)
    start = start_cells[np.minimum((u[:, 0] * len(start_cells)).astype(np.int64), len(start_cells) - 1)]
    # goal: uniform over the goal cells without the start cell, at position p if it is one of them
    is_goal = goal_cells[None, :] == start[:, None]  # (N, k_g)
    p = np.where(is_goal.any(axis=1), is_goal.argmax(axis=1), len(goal_cells))
    choices = len(goal_cells) - is_goal.sum(axis=1)
    j = np.minimum((u[:, 1] * choices).astype(np.int64), choices - 1)
    goal = goal_cells[j + (j >= p)]
    noise = (u[:, 2:6] * 2 - 1) * POSITION_NOISE
    return (cell_centres(FREE_CELLS[start]) + noise[:, :2], cell_centres(FREE_CELLS[goal]) + noise[:, 2:])


@functools.cache
def _point_maze(render_mode: str | None = None) -> Any:
    """gymnasium-robotics' PointMazeEnv on the medium maze: its MuJoCo model and renderer."""
    from gymnasium_robotics.envs.maze.point_maze import PointMazeEnv

    env = PointMazeEnv(maze_map=MAZE_MAP.tolist(), render_mode=render_mode, continuing_task=False)
    # gymnasium-robotics writes the maze's XML to a file in the temp directory and leaves it there;
    # the model is loaded, so the file is not needed any more.
    os.remove(env.tmp_xml_file_path)
    return env


def maze_model() -> mujoco.MjModel:
    """The MuJoCo model of the maze (walls, floor and the ball), built once per process."""
    return _point_maze().model


def step_physics(qpos: np.ndarray, qvel: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One physics step of every copy: qpos, qvel (N, 2) and actions (N, 2) -> new qpos, qvel.

    As gymnasium-robotics' ``PointEnv.step``: clip the action to [-1, 1] and the velocity to
    [-5, 5], then one MuJoCo step (dt 0.01), all copies in one ``mujoco.rollout`` call.
    """
    model = maze_model()
    n = len(qpos)
    state = np.zeros((n, 1 + 2 + 2))  # mjSTATE_FULLPHYSICS here: time, qpos, qvel
    state[:, 1:3] = qpos
    state[:, 3:5] = np.clip(qvel, -MAX_SPEED, MAX_SPEED)
    control = np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0).reshape(n, 1, 2)
    out, _ = rollout.rollout(model, _rollout_data(), state, control, nstep=1)
    return out[:, 0, 1:3], out[:, 0, 3:5]


@functools.cache
def _rollout_data() -> mujoco.MjData:
    return mujoco.MjData(maze_model())


class Maze2DVecEnv(BatchedTaskEnv):
    """``num_envs`` copies of MAZE2D stepped together (one ``mujoco.rollout`` call per step).

    The ``gymnasium.vector.VectorEnv`` of ``batched.BatchedTaskEnv`` (SAME_STEP autoreset with the
    true last observation in ``info["final_obs"]``, ``reset(seed=s)`` seeds copy ``i`` with
    ``s + i``); observations (num_envs, 6). ``info["success"]`` and ``info["at_goal"]``
    (num_envs,) bool as in the module docstring. The attributes ``qpos``, ``qvel``, ``goal``
    (num_envs, 2) hold the simulator state.
    """

    def __init__(
        self,
        num_envs: int = 1,
        coverage: float = 1.0,
        max_steps: int = DEFAULT_MAX_STEPS,
        terminate_on_success: bool = False,
        seed: int | None = None,
        autoreset_mode: AutoresetMode = AutoresetMode.SAME_STEP,
    ) -> None:
        action_space = gym.spaces.Box(-1.0, 1.0, shape=ACTION_SHAPE, dtype=np.float32)
        super().__init__(num_envs, max_steps, state_box(STATE_SHAPE), action_space, autoreset_mode)
        self.coverage = validate_coverage(coverage)
        self.terminate_on_success = bool(terminate_on_success)
        self.start_cells, self.goal_cells = coverage_cells(self.coverage)
        if seed is not None:
            self.reset(seed=seed)

    @property
    def params(self) -> dict[str, Any]:
        """The parameters that define this task, as stored with demonstrations."""
        return {
            "coverage": self.coverage,
            "max_steps": self.max_steps,
            "terminate_on_success": self.terminate_on_success,
            "coverage_seeds": list(COVERAGE_SEEDS),
            "success_distance": SUCCESS_DISTANCE,
        }

    def _allocate(self) -> None:
        self.qpos = np.zeros((self.num_envs, 2))
        self.qvel = np.zeros((self.num_envs, 2))
        self.goal = np.zeros((self.num_envs, 2))

    def _start_episodes(self, which: np.ndarray) -> None:
        start, goal = sample_episodes(self._seeds[which], self._episodes[which], self.start_cells, self.goal_cells)
        self.qpos[which], self.qvel[which], self.goal[which] = start, 0.0, goal

    def observe(self) -> np.ndarray:
        """The states (num_envs, 6): position, velocity, goal."""
        return np.concatenate([self.qpos, self.qvel, self.goal], axis=1).astype(np.float32)

    def _advance(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
        """Push every ball by ``actions`` (num_envs, 2) in [-1, 1] (clipped); reward = at the goal."""
        self.qpos, self.qvel = step_physics(self.qpos, self.qvel, actions)
        at_goal = np.linalg.norm(self.qpos - self.goal, axis=1) <= SUCCESS_DISTANCE
        if self.terminate_on_success:
            terminated = success = at_goal
        else:  # a success only if at the goal at the episode's last step
            terminated = np.zeros(self.num_envs, dtype=bool)
            success = at_goal & (self.elapsed_steps >= self.max_steps)
        return at_goal.astype(np.float32), terminated, {"success": success, "at_goal": at_goal}


class Maze2DEnv(SingleTaskEnv):
    """A single MAZE2D environment (``gymnasium.Env``), the same dynamics as one batch copy.

    ``render()`` (``render_mode="rgb_array"``) draws the maze with gymnasium-robotics' renderer
    (needs ``MUJOCO_GL=osmesa`` or ``egl`` without a display; see ``goalprox_tutorial.rendering``).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(
        self,
        coverage: float = 1.0,
        max_steps: int = DEFAULT_MAX_STEPS,
        terminate_on_success: bool = False,
        render_mode: str | None = None,
    ) -> None:
        batch = Maze2DVecEnv(1, coverage, max_steps, terminate_on_success, autoreset_mode=AutoresetMode.DISABLED)
        super().__init__(batch, render_mode)

    def _render(self) -> np.ndarray:
        return render_states(self._batch.observe())[0]


def render_states(states: np.ndarray, width: int = 240, height: int = 240) -> np.ndarray:
    """RGB frames (N, height, width, 3) uint8 of MAZE2D states (N, 6): the ball (red, the agent)
    and the goal (green) in the maze, seen from above, drawn by MuJoCo."""
    env = _point_maze("rgb_array")
    renderer = _renderer(width, height)
    model, data = env.model, env.data
    ball = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "particle_site")
    model.site_rgba[ball] = (*np.asarray(AGENT_RGB) / 255, 1.0)  # the package's colours, not
    model.site_rgba[env.target_site_id] = (*np.asarray(GOAL_RGB) / 255, 0.8)  # gymnasium-robotics'
    frames = []
    for state in np.asarray(states, dtype=np.float64):  # a loop over frames to draw, not a simulation
        data.qpos[:2], data.qvel[:2] = state[:2], state[2:4]
        model.site_pos[env.target_site_id, :2] = state[4:6]
        mujoco.mj_forward(model, data)
        renderer.update_scene(data, camera=_top_camera())
        frames.append(renderer.render().copy())
    return np.stack(frames)


@functools.cache
def _renderer(width: int, height: int) -> mujoco.Renderer:
    return mujoco.Renderer(_point_maze("rgb_array").model, height=height, width=width)


@functools.cache
def _top_camera() -> mujoco.MjvCamera:
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.lookat[:] = (0.0, 0.0, 0.0)
    camera.distance, camera.elevation, camera.azimuth = 9.0, -90.0, 90.0
    return camera
