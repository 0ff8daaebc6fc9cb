"""HAND ROTATE: the Shadow hand turns a block about the vertical axis (appendix F.1, Table 1), batched.

The authors' setting (``goal_prox/envs/hand/manipulate.py`` in their code, "easy" mode) on
gymnasium-robotics' ``HandManipulateBlockRotateZ-v1`` MuJoCo model (the same block model), stepped
as gymnasium-robotics steps it: the action (20,) in [-1, 1] sets each actuator's target to the
middle of its control range plus ``action`` times its half-range (absolute control, clipped to
the range), then 20 MuJoCo substeps of 2 ms.

State (68,) float32, ``STATE_LAYOUT``: the 24 hand joint angles and their 24 velocities, the
block's velocity (6) and pose (position, quaternion: 7) -- gymnasium-robotics' 61-d observation
-- and the goal pose (7) with its position zeroed (the goal is a rotation only).

Episodes (the authors' code; ``noise`` is the paper's knob, their ``noise_ratio`` is 1 + noise):
the hand starts in gymnasium-robotics' initial pose; the block's resting pose is turned about z
by an angle uniform in [-0.1 - noise, 0.1] and moved by Gaussian noise of std 0.005 (1 + noise) m;
then 10 environment steps with the zero action let it settle (a start where the block falls off the
palm, its centre below 4 cm, is drawn again, as gymnasium-robotics does). The goal is the settled
orientation turned about z by an angle uniform in [pi/3 - noise, pi/2 + noise]. Success is the
block's rotation within ``ROTATION_THRESHOLD`` = 0.1 rad of the goal's (the whole rotation, not
only about z); it ends the episode. Otherwise episodes last 50 steps. Noise: 0, 0.25, 0.35, 0.5;
demonstrations use 0.

Batching: all copies are stepped by one ``mujoco.rollout`` call per step (no Python loop over
copies), from their full physics state; random starts and goals are counter-based
(``counter_random``), so N copies seeded ``seed`` are N single environments seeded ``seed, seed + 1, ...``.
"""

from __future__ import annotations

import functools
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium.vector import AutoresetMode
from mujoco import rollout

from goalprox_tutorial.tasks.batched import BatchedTaskEnv, SingleTaskEnv, checked_noise_level, state_box
from goalprox_tutorial.tasks.counter_random import episode_random_uniforms

GYM_ID = "HandManipulateBlockRotateZ-v1"
SUBSTEPS = 20
SETTLE_STEPS = 10  # zero-action environment steps after placing the block
ON_PALM_HEIGHT = 0.04  # the block's centre must stay above this (metres)
POSITION_NOISE = 0.005
INITIAL_ANGLES = (-0.1, 0.1)  # about z, widened below by the noise
TARGET_ANGLES = (np.pi / 3, np.pi / 2)  # relative to the settled block, widened on both sides
ROTATION_THRESHOLD = 0.1
NOISE_LEVELS = (0.0, 0.25, 0.35, 0.5)
DEFAULT_MAX_STEPS = 50
MAX_RESAMPLES = 20  # draws of a start before giving up (a fall off the palm is rare)
NUM_JOINTS, NUM_ACTUATORS = 24, 20
JOINT_NAMES = (
    "WRJ1", "WRJ0", "FFJ3", "FFJ2", "FFJ1", "FFJ0", "MFJ3", "MFJ2", "MFJ1", "MFJ0", "RFJ3", "RFJ2",
    "RFJ1", "RFJ0", "LFJ4", "LFJ3", "LFJ2", "LFJ1", "LFJ0", "THJ4", "THJ3", "THJ2", "THJ1", "THJ0",
)  # fmt: skip
POSE = ("x", "y", "z", "qw", "qx", "qy", "qz")
STATE_LAYOUT = (
    *(f"{joint}_angle" for joint in JOINT_NAMES),
    *(f"{joint}_velocity" for joint in JOINT_NAMES),
    *(f"block_v{c}" for c in ("x", "y", "z", "rx", "ry", "rz")),
    *(f"block_{c}" for c in POSE),
    *(f"goal_{c}" for c in POSE),  # goal_x, goal_y, goal_z are always 0
)
STATE_SHAPE = (len(STATE_LAYOUT),)  # (68,)
ACTION_SHAPE = (NUM_ACTUATORS,)


def validate_noise(noise: float) -> float:
    """Return ``noise`` as a float, or raise if it is negative (or not a number)."""
    return checked_noise_level(noise, NOISE_LEVELS)


# --- quaternions (w, x, y, z), batched ----------------------------------------------------------


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products a * b of quaternions (..., 4)."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def z_rotation(angles: np.ndarray) -> np.ndarray:
    """Quaternions (N, 4) of rotations by ``angles`` (N,) about z."""
    return np.stack([np.cos(angles / 2), np.zeros_like(angles), np.zeros_like(angles), np.sin(angles / 2)], axis=-1)


def rotation_error(quat: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """The angle (...,) in [0, 2 pi] of ``quat * conj(goal)``, as gymnasium-robotics and the authors
    measure it (the sign of the quaternions is kept as the simulator leaves it)."""
    conjugate = goal * np.array([1.0, -1.0, -1.0, -1.0])
    return 2.0 * np.arccos(np.clip(quat_mul(quat, conjugate)[..., 0], -1.0, 1.0))


def _normals(uniforms: np.ndarray) -> np.ndarray:
    """Standard normals (N, k) from uniforms (N, 2k) in [0, 1) (Box-Muller)."""
    u1, u2 = np.split(uniforms, 2, axis=1)
    return np.sqrt(-2.0 * np.log1p(-u1)) * np.cos(2.0 * np.pi * u2)


class HandPhysics:
    """gymnasium-robotics' block model with a sensor on the block's centre, its initial state and
    a batched step. Built once per process (``physics()``)."""

    def __init__(self) -> None:
        import gymnasium_robotics  # registers the hand environments

        gym.register_envs(gymnasium_robotics)
        env = gym.make(GYM_ID).unwrapped
        spec = mujoco.MjSpec.from_file(env.fullpath)
        spec.add_sensor(
            type=mujoco.mjtSensor.mjSENS_FRAMEPOS, objtype=mujoco.mjtObj.mjOBJ_SITE, objname="object:center"
        )
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.state_spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.data.time = env.initial_time
        self.data.qpos[:], self.data.qvel[:] = env.initial_qpos, env.initial_qvel
        mujoco.mj_forward(self.model, self.data)
        self.initial_state = np.zeros(mujoco.mj_stateSize(self.model, self.state_spec))
        mujoco.mj_getState(self.model, self.data, self.initial_state, self.state_spec)
        joint = lambda name: mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, name)  # noqa: E731
        self.robot_qpos = 1 + np.array([self.model.jnt_qposadr[joint(f"robot0:{n}")] for n in JOINT_NAMES])
        nq = self.model.nq
        self.robot_qvel = 1 + nq + np.array([self.model.jnt_dofadr[joint(f"robot0:{n}")] for n in JOINT_NAMES])
        self.object_qpos = 1 + self.model.jnt_qposadr[joint("object:joint")] + np.arange(7)
        self.object_qvel = 1 + nq + self.model.jnt_dofadr[joint("object:joint")] + np.arange(6)
        self.target_qpos = self.model.jnt_qposadr[joint("target:joint")] + np.arange(7)  # in data.qpos
        low, high = self.model.actuator_ctrlrange.T
        self.actuation_center, self.actuation_range = (high + low) / 2.0, (high - low) / 2.0
        self.ctrl_low, self.ctrl_high = low, high

    def step(self, states: np.ndarray, actions: np.ndarray, nstep: int = SUBSTEPS) -> tuple[np.ndarray, np.ndarray]:
        """Hold the controls of ``actions`` (N, 20) in [-1, 1] (clipped) for ``nstep`` substeps
        from full physics states (N, nstate); returns the new states and the block centres (N, 3)."""
        actions = np.clip(actions, -1.0, 1.0)
        ctrl = np.clip(self.actuation_center + actions * self.actuation_range, self.ctrl_low, self.ctrl_high)
        out, sensors = rollout.rollout(self.model, self.data, states, ctrl[:, None, :], nstep=nstep)
        return out[:, -1].copy(), sensors[:, -1, -3:].copy()  # the added sensor is the model's last


@functools.cache
def physics() -> HandPhysics:
    return HandPhysics()


def sample_starts(
    seeds: np.ndarray, episodes: np.ndarray, noise: float, attempt: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For episode ``episodes[i]`` of seed ``seeds[i]``: the full physics states (N, nstate) with
    the blocks as placed (before settling), the angles (N,) the goals are turned by, and the
    blocks' initial turns (N,) about z. ``attempt`` counts the draws (after a start that fell off
    the palm, the next draw is another one)."""
    p = physics()
    u = episode_random_uniforms(seeds, episodes, 8, stream=8 * attempt)  # each draw its own streams
    n = len(seeds)
    states = np.tile(p.initial_state, (n, 1))
    low, high = INITIAL_ANGLES[0] - noise, INITIAL_ANGLES[1]
    initial_angle = low + u[:, 0] * (high - low)
    quat = quat_mul(states[:, p.object_qpos[3:]], z_rotation(initial_angle))
    states[:, p.object_qpos[3:]] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    states[:, p.object_qpos[:3]] += POSITION_NOISE * (1.0 + noise) * _normals(u[:, 1:7])
    low, high = TARGET_ANGLES[0] - noise, TARGET_ANGLES[1] + noise
    return states, low + u[:, 7] * (high - low), initial_angle


class HandRotateVecEnv(BatchedTaskEnv):
    """``num_envs`` copies of HAND ROTATE stepped together (one ``mujoco.rollout`` call per step).

    The ``gymnasium.vector.VectorEnv`` of ``batched.BatchedTaskEnv`` (SAME_STEP autoreset with the
    true last observation in ``info["final_obs"]``, ``reset(seed=s)`` seeds copy ``i`` with
    ``s + i``); observations (num_envs, 68); ``info["success"]`` (num_envs,) bool. ``states``
    (num_envs, nstate) is the full physics state, ``goal`` (num_envs, 4) the goal quaternions.
    """

    def __init__(
        self,
        num_envs: int = 1,
        noise: float = 0.0,
        max_steps: int = DEFAULT_MAX_STEPS,
        seed: int | None = None,
        autoreset_mode: AutoresetMode = AutoresetMode.SAME_STEP,
    ) -> None:
        action_space = gym.spaces.Box(-1.0, 1.0, shape=ACTION_SHAPE, dtype=np.float32)
        super().__init__(num_envs, max_steps, state_box(STATE_SHAPE), action_space, autoreset_mode)
        self.noise = validate_noise(noise)
        self.physics = physics()
        if seed is not None:
            self.reset(seed=seed)

    @property
    def params(self) -> dict[str, Any]:
        """The parameters that define this task, as stored with demonstrations."""
        return {"noise": self.noise, "max_steps": self.max_steps, "rotation_threshold": ROTATION_THRESHOLD}

    def _allocate(self) -> None:
        self.states = np.tile(self.physics.initial_state, (self.num_envs, 1))
        self.goal = np.zeros((self.num_envs, 4))

    def _start_episodes(self, which: np.ndarray) -> None:
        p, index = self.physics, np.flatnonzero(which)
        states = np.zeros((len(index), len(p.initial_state)))
        target_angle = np.zeros(len(index))
        pending = np.ones(len(index), dtype=bool)
        for attempt in range(MAX_RESAMPLES):
            placed, angle, _ = sample_starts(
                self._seeds[index[pending]], self._episodes[index[pending]], self.noise, attempt
            )
            settled, centre = p.step(placed, np.zeros((len(placed), NUM_ACTUATORS)), SETTLE_STEPS * SUBSTEPS)
            states[pending], target_angle[pending] = settled, angle
            pending[np.flatnonzero(pending)[centre[:, 2] > ON_PALM_HEIGHT]] = False
            if not pending.any():
                break
        else:
            raise RuntimeError(f"the block fell off the palm in {MAX_RESAMPLES} draws of a start")
        self.states[index] = states
        self.goal[index] = quat_mul(z_rotation(target_angle), states[:, p.object_qpos[3:]])
        self.goal[index] /= np.linalg.norm(self.goal[index], axis=1, keepdims=True)

    @property
    def block_quat(self) -> np.ndarray:
        """(num_envs, 4) the block's orientation."""
        return self.states[:, self.physics.object_qpos[3:]]

    def observe(self) -> np.ndarray:
        """The states (num_envs, 68) of ``STATE_LAYOUT``."""
        p = self.physics
        goal = np.concatenate([np.zeros((self.num_envs, 3)), self.goal], axis=1)
        parts = [self.states[:, p.robot_qpos], self.states[:, p.robot_qvel], self.states[:, p.object_qvel]]
        return np.concatenate([*parts, self.states[:, p.object_qpos], goal], axis=1).astype(np.float32)

    def _advance(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
        """Move every hand by ``actions`` (num_envs, 20) in [-1, 1] (clipped); a block within
        ``ROTATION_THRESHOLD`` of its goal rotation ends the episode."""
        self.states, _ = self.physics.step(self.states, actions)
        success = rotation_error(self.block_quat, self.goal) < ROTATION_THRESHOLD
        return success.astype(np.float32), success, {"success": success.copy()}


class HandRotateEnv(SingleTaskEnv):
    """A single HAND ROTATE environment (``gymnasium.Env``), the same dynamics as one batch copy."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(self, noise: float = 0.0, max_steps: int = DEFAULT_MAX_STEPS, render_mode: str | None = None) -> None:
        super().__init__(HandRotateVecEnv(1, noise, max_steps, autoreset_mode=AutoresetMode.DISABLED), render_mode)

    def _render(self) -> np.ndarray:
        return render_frames(self._batch.states[:1], self._batch.goal[:1])[0]


def render_frames(states: np.ndarray, goals: np.ndarray, width: int = 320, height: int = 240) -> np.ndarray:
    """RGB frames (N, height, width, 3) uint8 of full physics states (N, nstate) with goal
    quaternions (N, 4): the goal block is drawn beside the hand, as gymnasium-robotics does."""
    p = physics()
    renderer = _renderer(width, height)
    camera = mujoco.MjvCamera()
    camera.lookat[:] = (1.0, 0.96, 0.14)  # gymnasium-robotics' hand camera
    camera.distance, camera.azimuth, camera.elevation = 0.5, 55.0, -25.0
    frames = []
    for state, goal in zip(np.asarray(states), np.asarray(goals)):  # frames to draw, not a simulation
        mujoco.mj_setState(p.model, p.data, state, p.state_spec)
        block = state[p.object_qpos]
        p.data.qpos[p.target_qpos] = np.concatenate([block[:3] + [0.15, 0.0, 0.0], goal])
        mujoco.mj_forward(p.model, p.data)
        renderer.update_scene(p.data, camera=camera)
        frames.append(renderer.render().copy())
    return np.stack(frames)


@functools.cache
def _renderer(width: int, height: int) -> mujoco.Renderer:
    return mujoco.Renderer(physics().model, height=height, width=width)
