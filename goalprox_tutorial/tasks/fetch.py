"""FETCH PUSH and FETCH PICK: the Fetch arm of gymnasium-robotics (appendix F.1, Table 1), batched.

Introduced in ``notebooks/01b_mujoco_tasks.ipynb``.

The robot, table and block are gymnasium-robotics' ``FetchPush-v4`` / ``FetchPickAndPlace-v4``
MuJoCo models (mujoco < 3.12, see ``requirements.txt``), stepped as they step them: the action
moves the mocap that drags the gripper (``0.05 * action[:3]`` metres from the gripper's current
pose, fixed orientation) and, for PICK, sets both finger targets relative to their position
(``action[3]``); then 20 MuJoCo substeps of 2 ms. PUSH keeps the gripper closed (its fingers are
reset to 0 after every step, as gymnasium-robotics does).

State (16,) float32, ``STATE_LAYOUT``, without velocities (the paper found that better for every
learning-from-observation method): goal - object (3), gripper - object (3), and 10 robot joint
positions: torso lift, the 7 arm joints (shoulder pan ... wrist roll) and the right and left
finger -- the paper's text. ``state_layout="authors"`` gives the authors' code's state instead
(their ``EasyObsFetchWrapper``, ``AUTHORS_STATE_LAYOUT``, also 16 values): gripper, block and
block - gripper positions (absolute, world frame), the two fingers, the block's rotation about x
and y (Euler angles, as gymnasium-robotics reports it), and the goal; no arm joints.

Episodes (the authors' code): the block starts 0.10 m to the +y side of the gripper's start, in
a box of x in [-0.05, 0.05] and y in [0, 0.04] scaled by the noise factor; the goal lies 0.10 m to
the -y side, in a box of x in [-0.05, 0.05] and y in [-0.04, 0], same scaling; on the table for
PUSH, 0.15 m above the block's resting height for PICK. Success is the block within 0.05 of the
goal, and it ends the episode; otherwise episodes last 60 (PUSH) or 50 (PICK) steps.
Generalisation knob: ``noise`` (1, 1.25, 1.75, 2) scales both boxes; demonstrations use 1.

Batching: all copies are stepped by one ``mujoco.rollout`` call per step (no Python loop over
copies), from their full physics state; sensors added to the model read the gripper and block
positions. Random block and goal positions are counter-based (``counter_random``), so N copies
seeded ``seed`` are N single environments seeded ``seed, seed + 1, ...``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium.vector import AutoresetMode
from mujoco import rollout

from goalprox_tutorial.tasks.batched import BatchedTaskEnv, SingleTaskEnv, state_box
from goalprox_tutorial.tasks.counter_random import episode_random_uniforms
from goalprox_tutorial.tasks.navigation import GOAL_RGB

ROBOT_JOINTS = (
    "robot0:torso_lift_joint",
    "robot0:shoulder_pan_joint",
    "robot0:shoulder_lift_joint",
    "robot0:upperarm_roll_joint",
    "robot0:elbow_flex_joint",
    "robot0:forearm_roll_joint",
    "robot0:wrist_flex_joint",
    "robot0:wrist_roll_joint",
    "robot0:r_gripper_finger_joint",
    "robot0:l_gripper_finger_joint",
)
STATE_LAYOUT = (
    "goal_minus_object_x",
    "goal_minus_object_y",
    "goal_minus_object_z",
    "gripper_minus_object_x",
    "gripper_minus_object_y",
    "gripper_minus_object_z",
    *(name.removeprefix("robot0:").removesuffix("_joint") for name in ROBOT_JOINTS),
)
AUTHORS_STATE_LAYOUT = (
    *(f"gripper_{c}" for c in "xyz"),
    *(f"object_{c}" for c in "xyz"),
    *(f"object_minus_gripper_{c}" for c in "xyz"),
    "r_gripper_finger",
    "l_gripper_finger",
    "object_rotation_x",
    "object_rotation_y",
    *(f"goal_{c}" for c in "xyz"),
)
STATE_LAYOUTS = {"paper": STATE_LAYOUT, "authors": AUTHORS_STATE_LAYOUT}
STATE_SHAPE = (len(STATE_LAYOUT),)  # (16,), both layouts
SUCCESS_DISTANCE = 0.05
NOISE_FACTORS = (1.0, 1.25, 1.75, 2.0)
OFFSET = 0.10  # block at +y, goal at -y of the gripper's start (metres)
BOX = np.array([[-0.05, 0.05], [0.0, 0.04]])  # block box (x, y) at noise 1; the goal's y is mirrored
SUBSTEPS = 20
MAX_MOVE = 0.05  # metres of mocap motion per unit action
GRIPPER_ROTATION = np.array([1.0, 0.0, 1.0, 0.0])  # added to the gripper's quaternion, as gymnasium-robotics


@dataclass(frozen=True)
class Variant:
    """What differs between FETCH PUSH and FETCH PICK."""

    name: str
    gym_id: str
    action_dim: int
    max_steps: int
    block_gripper: bool
    goal_height: float  # above the block's resting height


VARIANTS = {
    "fetch_push": Variant("fetch_push", "FetchPush-v4", 3, 60, True, 0.0),
    "fetch_pick": Variant("fetch_pick", "FetchPickAndPlace-v4", 4, 50, False, 0.15),
}


def validate_state_layout(state_layout: str) -> str:
    """Return ``state_layout`` if it names one of ``STATE_LAYOUTS``, else raise."""
    if state_layout not in STATE_LAYOUTS:
        raise ValueError(f"unknown FETCH state_layout {state_layout!r}; expected one of {list(STATE_LAYOUTS)}")
    return state_layout


def paper_view(states: np.ndarray) -> np.ndarray:
    """States (N, 16) of ``AUTHORS_STATE_LAYOUT`` as ``STATE_LAYOUT`` for the scripted experts, which
    read goal - object, gripper - object and the fingers only (the other arm joints are left 0)."""
    states = np.asarray(states, dtype=np.float64)
    view = np.zeros_like(states)
    view[:, 0:3] = states[:, 13:16] - states[:, 3:6]
    view[:, 3:6] = -states[:, 6:9]
    view[:, 14:16] = states[:, 9:11]
    return view


def success_reward(next_states: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """The environment's reward of actions that led to states (..., 16) of ``STATE_LAYOUT``: 1 where
    the block is within ``SUCCESS_DISTANCE`` of the goal after the step (the success that ends the
    episode), else 0. ``actions`` are not used (the reward of ``task-reward``, a control)."""
    return (np.linalg.norm(next_states[..., 0:3], axis=-1) < SUCCESS_DISTANCE).astype(np.float32)


def validate_noise(noise: float) -> float:
    """Return ``noise`` as a float, or raise if it is not positive and finite."""
    noise = float(noise)
    if not noise > 0.0:  # also rejects NaN
        raise ValueError(f"noise must be a positive factor (the paper: {NOISE_FACTORS}), got {noise}")
    if not math.isfinite(noise):  # infinite boxes: NaN positions
        raise ValueError(f"noise must be a finite positive factor (the paper: {NOISE_FACTORS}), got {noise}")
    return noise


class FetchPhysics:
    """The MuJoCo model of one variant with four added sensors, its initial state, and a batched
    step. Built once per process and variant (``physics(name)``)."""

    def __init__(self, variant: Variant) -> None:
        import gymnasium_robotics  # registers the Fetch environments

        gym.register_envs(gymnasium_robotics)
        env = gym.make(variant.gym_id).unwrapped  # its setup moves the gripper to the start pose
        env.reset(seed=0)
        spec = mujoco.MjSpec.from_file(env.fullpath)
        for sensor, objtype, name in (
            (mujoco.mjtSensor.mjSENS_FRAMEPOS, mujoco.mjtObj.mjOBJ_SITE, "robot0:grip"),
            (mujoco.mjtSensor.mjSENS_FRAMEPOS, mujoco.mjtObj.mjOBJ_SITE, "object0"),
            (mujoco.mjtSensor.mjSENS_FRAMEPOS, mujoco.mjtObj.mjOBJ_XBODY, "robot0:gripper_link"),  # body frame
            (mujoco.mjtSensor.mjSENS_FRAMEQUAT, mujoco.mjtObj.mjOBJ_XBODY, "robot0:gripper_link"),  # body frame
        ):
            spec.add_sensor(type=sensor, objtype=objtype, objname=name)
        self.variant = variant
        self.model = spec.compile()
        self.model.eq_data[:] = env.model.eq_data  # the mocap weld as gymnasium-robotics resets it
        self.data = mujoco.MjData(self.model)
        self.state_spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        state = mujoco.mjtState
        self.control_spec = state.mjSTATE_CTRL | state.mjSTATE_MOCAP_POS | state.mjSTATE_MOCAP_QUAT
        # the start: gymnasium-robotics' state after its setup, the block where it left it
        self.data.time = env.initial_time
        self.data.qpos[:], self.data.qvel[:] = env.initial_qpos, env.initial_qvel
        mujoco.mj_forward(self.model, self.data)
        self.initial_state = np.zeros(mujoco.mj_stateSize(self.model, self.state_spec))
        mujoco.mj_getState(self.model, self.data, self.initial_state, self.state_spec)
        self.initial_sensors = self.data.sensordata.copy()
        self.initial_gripper = self.initial_sensors[0:3].copy()
        self.block_height = float(self.initial_sensors[5])
        self.object_qpos = 1 + self.model.jnt_qposadr[self._joint("object0:joint")]  # in the state vector (after time)
        self.robot_qpos = 1 + np.array([self.model.jnt_qposadr[self._joint(n)] for n in ROBOT_JOINTS])
        self.finger_qpos = self.robot_qpos[-2:]
        # position actuators of the fingers (PICK): targets relative to each finger's position
        self.actuated_qpos = 1 + self.model.jnt_qposadr[self.model.actuator_trnid[:, 0]]

    def _joint(self, name: str) -> int:
        return mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, name)

    def step(self, states: np.ndarray, sensors: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Apply ``actions`` (N, action_dim) in [-1, 1] to states (N, nstate) whose sensor
        readings are ``sensors`` (N, 13); returns the new states and sensor readings."""
        n = len(states)
        actions = np.clip(actions, -1.0, 1.0)
        body_pos, body_quat = sensors[:, 6:9], sensors[:, 9:13]
        mocap_pos = body_pos + MAX_MOVE * actions[:, :3]
        mocap_quat = body_quat + GRIPPER_ROTATION
        if self.model.nu:  # PICK: both fingers get the same relative target
            gripper = np.zeros(n) if self.variant.block_gripper else actions[:, 3]
            ctrl = states[:, self.actuated_qpos] + gripper[:, None]
        else:
            ctrl = np.zeros((n, 0))
        control = np.concatenate([ctrl, mocap_pos, mocap_quat], axis=1)[:, None, :]
        out, readings = rollout.rollout(
            self.model,
            self.data,
            states,
            control,
            control_spec=self.control_spec,
            nstep=SUBSTEPS,
        )
        new_states, new_sensors = out[:, -1].copy(), readings[:, -1].copy()
        if self.variant.block_gripper:
            new_states[:, self.finger_qpos] = 0.0
        return new_states, new_sensors


@functools.cache
def physics(name: str) -> FetchPhysics:
    return FetchPhysics(VARIANTS[name])


def sample_episodes(
    seeds: np.ndarray,
    episodes: np.ndarray,
    noise: float,
    gripper_start: np.ndarray,
    block_height: float,
    goal_height: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Block (x, y) (N, 2) and goal (x, y, z) (N, 3) of episode ``episodes[i]`` of seed ``seeds[i]``."""
    u = episode_random_uniforms(seeds, episodes, 4)
    low, high = BOX[:, 0] * noise, BOX[:, 1] * noise
    block = gripper_start[:2] + [0.0, OFFSET] + low + u[:, 0:2] * (high - low)
    mirrored_low, mirrored_high = np.array([low[0], -high[1]]), np.array([high[0], -low[1]])
    goal_xy = gripper_start[:2] + [0.0, -OFFSET] + mirrored_low + u[:, 2:4] * (mirrored_high - mirrored_low)
    goal = np.concatenate([goal_xy, np.full((len(seeds), 1), block_height + goal_height)], axis=1)
    return block, goal


class FetchVecEnv(BatchedTaskEnv):
    """``num_envs`` copies of FETCH PUSH or PICK (``variant``) stepped together.

    The ``gymnasium.vector.VectorEnv`` of ``batched.BatchedTaskEnv`` (SAME_STEP autoreset with the
    true last observation in ``info["final_obs"]``, ``reset(seed=s)`` seeds copy ``i`` with
    ``s + i``); observations (num_envs, 16), ``info["success"]`` (num_envs,) bool.
    ``object_pos``, ``gripper_pos`` (num_envs, 3) and ``goal`` (num_envs, 3) are kept in world
    coordinates for experts and rendering; ``states`` (num_envs, nstate) is the full physics state.
    """

    def __init__(
        self,
        variant: str,
        num_envs: int = 1,
        noise: float = 1.0,
        max_steps: int | None = None,
        seed: int | None = None,
        autoreset_mode: AutoresetMode = AutoresetMode.SAME_STEP,
        state_layout: str = "paper",
    ) -> None:
        if variant not in VARIANTS:
            raise ValueError(f"unknown Fetch variant {variant!r}; expected one of {list(VARIANTS)}")
        self.variant = VARIANTS[variant]
        action_space = gym.spaces.Box(-1.0, 1.0, shape=(self.variant.action_dim,), dtype=np.float32)
        max_steps = self.variant.max_steps if max_steps is None else max_steps  # checked by the base class
        super().__init__(num_envs, max_steps, state_box(STATE_SHAPE), action_space, autoreset_mode)
        self.noise = validate_noise(noise)
        self.physics = physics(variant)
        self.state_layout = validate_state_layout(state_layout)
        if seed is not None:
            self.reset(seed=seed)

    @property
    def params(self) -> dict[str, Any]:
        """The parameters that define this task, as stored with demonstrations (``state_layout``
        only when it is not the paper's)."""
        layout = {} if self.state_layout == "paper" else {"state_layout": self.state_layout}
        return {"noise": self.noise, "max_steps": self.max_steps, "success_distance": SUCCESS_DISTANCE, **layout}

    def _allocate(self) -> None:
        p = self.physics
        self.states = np.tile(p.initial_state, (self.num_envs, 1))
        self.sensors = np.tile(p.initial_sensors, (self.num_envs, 1))
        self.goal = np.zeros((self.num_envs, 3))

    def _start_episodes(self, which: np.ndarray) -> None:
        p = self.physics
        block, goal = sample_episodes(
            self._seeds[which],
            self._episodes[which],
            self.noise,
            p.initial_gripper,
            p.block_height,
            self.variant.goal_height,
        )
        states, sensors = np.tile(p.initial_state, (len(block), 1)), np.tile(p.initial_sensors, (len(block), 1))
        states[:, [p.object_qpos, p.object_qpos + 1]] = block
        sensors[:, 3:5] = block  # the block's site is its centre
        self.states[which], self.sensors[which], self.goal[which] = states, sensors, goal

    @property
    def gripper_pos(self) -> np.ndarray:
        return self.sensors[:, 0:3]

    @property
    def object_pos(self) -> np.ndarray:
        return self.sensors[:, 3:6]

    def observe(self) -> np.ndarray:
        """The states (num_envs, 16) of ``STATE_LAYOUTS[self.state_layout]``."""
        joints = self.states[:, self.physics.robot_qpos]
        if self.state_layout == "authors":
            from gymnasium_robotics.utils import rotations  # imported with the physics already

            fingers = joints[:, -2:]
            block_quat = self.states[:, self.physics.object_qpos + 3 : self.physics.object_qpos + 7]
            rotation = rotations.quat2euler(block_quat)[:, :2]  # as gymnasium-robotics' observation
            parts = [
                self.gripper_pos,
                self.object_pos,
                self.object_pos - self.gripper_pos,
                fingers,
                rotation,
                self.goal,
            ]
        else:
            parts = [self.goal - self.object_pos, self.gripper_pos - self.object_pos, joints]
        return np.concatenate(parts, axis=1).astype(np.float32)

    def _advance(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
        """Move every gripper by ``actions`` (num_envs, action_dim) in [-1, 1] (clipped); the block
        within ``SUCCESS_DISTANCE`` of the goal ends the episode."""
        self.states, self.sensors = self.physics.step(self.states, self.sensors, actions)
        terminated = np.linalg.norm(self.object_pos - self.goal, axis=1) < SUCCESS_DISTANCE
        return terminated.astype(np.float32), terminated, {"success": terminated.copy()}


class FetchEnv(SingleTaskEnv):
    """A single FETCH environment (``gymnasium.Env``), the same dynamics as one batch copy."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(
        self,
        variant: str,
        noise: float = 1.0,
        max_steps: int | None = None,
        render_mode: str | None = None,
        state_layout: str = "paper",
    ) -> None:
        batch = FetchVecEnv(
            variant, 1, noise, max_steps, autoreset_mode=AutoresetMode.DISABLED, state_layout=state_layout
        )
        super().__init__(batch, render_mode)

    def _render(self) -> np.ndarray:
        return render_frames(self._batch.variant.name, self._batch.states[:1], self._batch.goal[:1])[0]


def render_frames(
    variant: str, states: np.ndarray, goals: np.ndarray, width: int = 320, height: int = 240
) -> np.ndarray:
    """RGB frames (N, height, width, 3) uint8 of full physics states (N, nstate) with goals (N, 3)
    (a green sphere: the goal's colour in every figure), drawn by MuJoCo (set ``MUJOCO_GL=osmesa``
    without a display)."""
    p = physics(variant)
    renderer = _renderer(variant, width, height)
    target = mujoco.mj_name2id(p.model, mujoco.mjtObj.mjOBJ_SITE, "target0")
    camera = mujoco.MjvCamera()
    camera.lookat[:] = (1.34, 0.75, 0.45)
    camera.distance, camera.azimuth, camera.elevation = 0.9, 150.0, -25.0
    p.model.site_rgba[target], p.model.site_size[target, 0] = (*np.asarray(GOAL_RGB) / 255, 1.0), 0.02
    frames = []
    for state, goal in zip(np.asarray(states), np.asarray(goals)):  # frames to draw, not a simulation
        mujoco.mj_setState(p.model, p.data, state, p.state_spec)
        mujoco.mj_forward(p.model, p.data)
        offset = p.data.site_xpos[target] - p.model.site_pos[target]  # of the body holding the site
        p.model.site_pos[target] = goal - offset
        mujoco.mj_forward(p.model, p.data)
        renderer.update_scene(p.data, camera=camera)
        frames.append(renderer.render().copy())
    return np.stack(frames)


@functools.cache
def _renderer(variant: str, width: int, height: int) -> mujoco.Renderer:
    return mujoco.Renderer(physics(variant).model, height=height, width=width)
