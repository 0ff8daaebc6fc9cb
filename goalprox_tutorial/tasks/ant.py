"""ANT REACH: a quadruped ant walks to a goal 5 m away (appendix F.1, Table 1), batched.

The authors' ``AntGoal`` task (``goal_prox/envs/ant.py`` and ``ant.xml`` in their code), built here
in code from the ant model that gymnasium installs (``gymnasium/envs/mujoco/assets/ant.xml``),
edited to the authors' settings (``ant_model``): a physics step of 0.02 s (gymnasium: 0.01) with
RK4, 5 physics steps per environment step, contact softness ``solref 0.02 1``, ``solimp 0.8 0.8
0.01`` on every geom, motors of gear 150 on the 8 hinges, and the authors' goal marker: a free
body (a pole with a green flag, and an invisible box that rests on the floor; it touches the floor
only, never the ant).

State (132,) float32, ``STATE_LAYOUT`` (the authors' observation, in their order):

- ``qpos[2:]`` (20): torso height and orientation (quaternion), the 8 joint angles, and the goal
  marker's free joint (position and quaternion) -- the torso's x and y are left out;
- ``qvel`` (20): the torso's and the joints' velocities, and the marker's;
- contact forces (90): ``clip(cfrc_ext, -1, 1)`` of the 15 bodies (6 each). With the authors'
  simulator (mujoco-py 2.0) ``cfrc_ext`` is not computed by a step and reads 0, and so it does
  here: MuJoCo fills it only on request (``mj_rnePostConstraint``). These 90 entries are always 0,
  as they most likely were in the authors' runs; ``contact_forces_after_step`` shows that a step
  leaves them at 0 and what the request would give;
- goal - torso (2) in the ground plane.

Action (8,) in [-1, 1]: torques (times 150) of the hip and ankle motors.

Episode (the authors' ``reset_model``): the ant starts from the model's ``init_qpos`` (torso 0.55 m
up, legs spread), with uniform noise in [-noise, noise] on the ant's entries of ``qpos`` (its
torso's position and orientation and its 8 joints, as the paper describes the noise) and in [-0.005,
0.005] on every velocity. The authors' code adds the noise to every entry of ``qpos``, the goal
marker's free joint included (its height and orientation), which the demonstrations, made without
noise, never show: ``marker_noise=True`` does that too. It is not the default, because it breaks a
policy trained without noise for a reason unrelated to the ant's motion: the expert fails far more
often with the noise on the marker than with it on the ant alone (evidence:
``data/diagnostics/ant_reach/``, ``noise_probe.py``). The goal lies ``GOAL_DISTANCE`` =
5 m from the origin at an angle uniform in [0, pi] (ahead of the ant or to its sides). The episode
lasts ``max_steps`` = 50 steps (5 s) and never ends early (``terminate_on_success=False``, the
authors' code); it is a success once the torso has been within ``SUCCESS_DISTANCE`` = 0.5 m of the
goal (the authors' ``found_goal``, counted once reached): ``info["at_goal"]`` is the current step's,
``info["success"]`` stays True for the rest of the episode. Demonstrations use
``terminate_on_success=True``: each ends at its first success, at the goal.
``terminate_unhealthy=True`` (for training the expert only) also ends an episode when ``unhealthy``:
the torso below 0.2 m or above 1.0 m (the bounds of the authors' expert check, ``is_expert``, which
their code leaves switched off) or upside down.
Reward (for training an expert, the authors' reaching reward): ``1 - d / 5 - 0.005 |a|^2`` (their
contact term is 0, as the forces are).
Generalisation knob: ``noise`` (0, 0.01, 0.03, 0.05) on the initial joints; demonstrations use 0
(where ``marker_noise`` changes nothing).

Batching: all copies are stepped by one ``mujoco.rollout`` call per step (no Python loop over
copies); random starts and goals are counter-based (``counter_random``), so N copies seeded
``seed`` are N single environments seeded ``seed, seed + 1, ...``.
"""

from __future__ import annotations

import functools
import os
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium.vector import AutoresetMode
from mujoco import rollout

from goalprox_tutorial.tasks.batched import BatchedTaskEnv, SingleTaskEnv, checked_noise_level, state_box
from goalprox_tutorial.tasks.counter_random import episode_random_uniforms

TIMESTEP = 0.02  # seconds per physics step (the authors' ant.xml)
FRAME_SKIP = 5  # physics steps per environment step
SOLREF = (0.02, 1.0)  # the authors' geom defaults
SOLIMP = (0.8, 0.8, 0.01, 0.5, 2.0)  # (the last two are MuJoCo's defaults, unset in their file)
GOAL_DISTANCE = 5.0
GOAL_ANGLES = (0.0, np.pi)
SUCCESS_DISTANCE = 0.5  # the authors' test: distance / 5 < 0.1
VELOCITY_NOISE = 0.005
HEALTHY_HEIGHT = (0.2, 1.0)  # torso heights (m) of the authors' is_expert check
NOISE_LEVELS = (0.0, 0.01, 0.03, 0.05)  # the paper's settings of the knob
DEFAULT_MAX_STEPS = 50
CONTROL_COST = 0.005  # the authors' 0.5 * 1e-2
# the model's init_qpos: the ant (torso x, y, z, quaternion, 8 joints), then the goal marker
INIT_QPOS = np.array([0.0, 0.0, 0.55, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0, -1.0, 0.0, 1.0])
GOAL_INIT_QPOS = np.array([0.15, 0.15, 0.15, 1.0, 1.0, 0.0, 0.0])  # (the quaternion stands the pole up)
JOINTS = ("hip_1", "ankle_1", "hip_2", "ankle_2", "hip_3", "ankle_3", "hip_4", "ankle_4")
NQ, NV, NBODY = 22, 20, 15  # the ant and its goal marker
STATE_LAYOUT = (
    "torso_z",
    *(f"torso_quat_{c}" for c in "wxyz"),
    *(f"{joint}_angle" for joint in JOINTS),
    *(f"goal_marker_{c}" for c in ("x", "y", "z", "qw", "qx", "qy", "qz")),
    *(f"torso_v{c}" for c in ("x", "y", "z", "rx", "ry", "rz")),
    *(f"{joint}_velocity" for joint in JOINTS),
    *(f"goal_marker_v{c}" for c in ("x", "y", "z", "rx", "ry", "rz")),
    *(f"contact_force_{body}_{k}" for body in range(NBODY) for k in range(6)),
    "goal_minus_torso_x",
    "goal_minus_torso_y",
)
STATE_SHAPE = (len(STATE_LAYOUT),)  # (132,)
ACTION_SHAPE = (len(JOINTS),)
CONTACT = slice(NQ - 2 + NV, NQ - 2 + NV + 6 * NBODY)  # where the contact forces sit in the state
MARKER_QPOS = slice(NQ - 7, NQ)  # the goal marker's free joint in qpos (position, quaternion)


def validate_noise(noise: float) -> float:
    """Return ``noise`` as a float, or raise if it is negative (or not a number)."""
    return checked_noise_level(noise, NOISE_LEVELS)


@functools.cache
def ant_model() -> mujoco.MjModel:
    """gymnasium's ant with the authors' settings and goal marker, built once per process."""
    path = os.path.join(os.path.dirname(gym.__file__), "envs", "mujoco", "assets", "ant.xml")
    spec = mujoco.MjSpec.from_file(path)
    spec.option.timestep = TIMESTEP  # the integrator is RK4 in both files
    goal = spec.worldbody.add_body(name="goal", pos=[0.4, 0.1, 0.04])
    goal.add_freejoint(name="goal")
    marker = {"mass": 0.2, "contype": 1, "conaffinity": 2}  # collides with the floor, not the ant
    box, cylinder = mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_CYLINDER
    goal.add_geom(name="goal_base", type=box, size=[0.5, 0.5, 0.5], rgba=[0.5, 0.6, 0.8, 0.0], **marker)
    pole = {"fromto": [0, -0.3, 0, 0, 1.3, 0], "rgba": [1, 1, 1, 1]}
    goal.add_geom(name="goal_pole", type=cylinder, size=[0.08, 0, 0], **pole, **marker)
    flag = {"pos": [0.4, 0.95, 0], "size": [0.4, 0.25, 0.05], "rgba": [0, 1, 0, 1]}
    goal.add_geom(name="goal_flag", type=box, **flag, **marker)
    for geom in spec.geoms:  # the authors' default class, so every geom of their file
        geom.solref, geom.solimp = SOLREF, SOLIMP
    model = spec.compile()
    assert (model.nq, model.nv, model.nbody, model.nu) == (NQ, NV, NBODY, len(JOINTS)), "unexpected ant model"
    return model


@functools.cache
def _rollout_data() -> mujoco.MjData:
    return mujoco.MjData(ant_model())


def sample_episodes(
    seeds: np.ndarray, episodes: np.ndarray, noise: float, marker_noise: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Start qpos (N, 22), qvel (N, 20) and goal (N, 2) of episode ``episodes[i]`` of seed ``seeds[i]``:
    ``noise`` on the ant's qpos, and on the goal marker's too with ``marker_noise`` (the authors' code)."""
    u = episode_random_uniforms(seeds, episodes, NQ + NV + 1)
    offsets = noise * (2.0 * u[:, :NQ] - 1.0)
    if not marker_noise:
        offsets[:, MARKER_QPOS] = 0.0
    qpos = np.concatenate([INIT_QPOS, GOAL_INIT_QPOS]) + offsets
    qvel = VELOCITY_NOISE * (2.0 * u[:, NQ : NQ + NV] - 1.0)
    angle = GOAL_ANGLES[0] + u[:, -1] * (GOAL_ANGLES[1] - GOAL_ANGLES[0])
    goal = GOAL_DISTANCE * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    qpos[:, NQ - 7 : NQ - 5] = goal  # the marker stands on the goal
    return qpos, qvel, goal


def torso_up_z(qpos: np.ndarray) -> np.ndarray:
    """(N,) the world z of the torso's up axis for qpos (N, 22): 1 upright, below 0 upside down."""
    x, y = qpos[:, 4], qpos[:, 5]  # of the torso's quaternion (w, x, y, z) at qpos[:, 3:7]
    return 1.0 - 2.0 * (x**2 + y**2)


def unhealthy(qpos: np.ndarray) -> np.ndarray:
    """(N,) bool for qpos (N, 22): the torso outside ``HEALTHY_HEIGHT`` (the authors' expert check)
    or upside down, its up axis below the horizon (in place of the authors' torso-floor contact
    test, which the batched rollout does not report and which misses an ant resting on its back:
    its torso sphere, radius 0.25 m, then stays about 1.7 cm above the floor, outside the 1 cm
    contact margin)."""
    height = qpos[:, 2]
    return (height < HEALTHY_HEIGHT[0]) | (height > HEALTHY_HEIGHT[1]) | (torso_up_z(qpos) < 0.0)


def step_physics(qpos: np.ndarray, qvel: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One environment step of every copy: qpos (N, 22), qvel (N, 20), actions (N, 8) in [-1, 1]
    (clipped) -> new qpos, qvel; ``FRAME_SKIP`` physics steps, all copies in one ``mujoco.rollout``."""
    n = len(qpos)
    state = np.concatenate([np.zeros((n, 1)), qpos, qvel], axis=1)  # mjSTATE_FULLPHYSICS: time, qpos, qvel
    control = np.repeat(np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0)[:, None, :], FRAME_SKIP, axis=1)
    out, _ = rollout.rollout(ant_model(), _rollout_data(), state, control)
    return out[:, -1, 1 : 1 + NQ], out[:, -1, 1 + NQ : 1 + NQ + NV]


def contact_forces_after_step(qpos: np.ndarray, qvel: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``cfrc_ext`` (15, 6) of one copy after one ``mj_step`` from (qpos (22,), qvel (20,)) with
    ``action`` (8,), as a step leaves it, and as ``mj_rnePostConstraint`` computes it."""
    model = ant_model()
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:], data.ctrl[:] = qpos, qvel, action
    mujoco.mj_step(model, data)
    after_step = data.cfrc_ext.copy()
    mujoco.mj_rnePostConstraint(model, data)
    return after_step, data.cfrc_ext.copy()


def reaching_reward(next_states: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """The authors' reward (module docstring) of actions (..., 8) that led to states (..., 132):
    ``1 - d / 5 - 0.005 |clip(a)|^2``, d the torso's distance to the goal after the step."""
    distance = np.linalg.norm(next_states[..., -2:], axis=-1)
    return 1.0 - distance / GOAL_DISTANCE - CONTROL_COST * np.square(np.clip(actions, -1.0, 1.0)).sum(axis=-1)


class AntReachVecEnv(BatchedTaskEnv):
    """``num_envs`` copies of ANT REACH stepped together (one ``mujoco.rollout`` call per step).

    The ``gymnasium.vector.VectorEnv`` of ``batched.BatchedTaskEnv`` (SAME_STEP autoreset with the
    true last observation in ``info["final_obs"]``, ``reset(seed=s)`` seeds copy ``i`` with
    ``s + i``); observations (num_envs, 132); ``info["at_goal"]`` and ``info["success"]``
    (num_envs,) bool as in the module docstring. ``qpos`` (num_envs, 22), ``qvel`` (num_envs, 20)
    and ``goal`` (num_envs, 2) hold the simulator state.
    """

    def __init__(
        self,
        num_envs: int = 1,
        noise: float = 0.0,
        max_steps: int = DEFAULT_MAX_STEPS,
        terminate_on_success: bool = False,
        seed: int | None = None,
        autoreset_mode: AutoresetMode = AutoresetMode.SAME_STEP,
        terminate_unhealthy: bool = False,
        marker_noise: bool = False,
    ) -> None:
        action_space = gym.spaces.Box(-1.0, 1.0, shape=ACTION_SHAPE, dtype=np.float32)
        super().__init__(num_envs, max_steps, state_box(STATE_SHAPE), action_space, autoreset_mode)
        self.noise = validate_noise(noise)
        self.terminate_on_success = bool(terminate_on_success)
        self.terminate_unhealthy = bool(terminate_unhealthy)
        self.marker_noise = bool(marker_noise)
        if seed is not None:
            self.reset(seed=seed)

    @property
    def params(self) -> dict[str, Any]:
        """The parameters that define this task, as stored with demonstrations."""
        return {
            "noise": self.noise,
            "max_steps": self.max_steps,
            "terminate_on_success": self.terminate_on_success,
            "success_distance": SUCCESS_DISTANCE,
            **({"terminate_unhealthy": True} if self.terminate_unhealthy else {}),
            **({"marker_noise": True} if self.marker_noise else {}),
        }

    def _allocate(self) -> None:
        self.qpos = np.zeros((self.num_envs, NQ))
        self.qvel = np.zeros((self.num_envs, NV))
        self.goal = np.zeros((self.num_envs, 2))
        self.found_goal = np.zeros(self.num_envs, dtype=bool)

    def _start_episodes(self, which: np.ndarray) -> None:
        qpos, qvel, goal = sample_episodes(self._seeds[which], self._episodes[which], self.noise, self.marker_noise)
        self.qpos[which], self.qvel[which], self.goal[which] = qpos, qvel, goal
        self.found_goal[which] = False

    @property
    def torso_xy(self) -> np.ndarray:
        """(num_envs, 2) the torso's position in the ground plane."""
        return self.qpos[:, :2]

    def observe(self) -> np.ndarray:
        """The states (num_envs, 132) of ``STATE_LAYOUT``."""
        contact = np.zeros((self.num_envs, 6 * NBODY))  # cfrc_ext as a step leaves it (module docstring)
        return np.concatenate([self.qpos[:, 2:], self.qvel, contact, self.goal - self.torso_xy], axis=1).astype(
            np.float32
        )

    def _advance(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
        """Apply torques ``actions`` (num_envs, 8) in [-1, 1] (clipped); the reward is the authors'."""
        self.qpos, self.qvel = step_physics(self.qpos, self.qvel, actions)
        at_goal = np.linalg.norm(self.goal - self.torso_xy, axis=1) < SUCCESS_DISTANCE
        self.found_goal |= at_goal
        reward = reaching_reward(self.observe(), actions)
        terminated = at_goal if self.terminate_on_success else np.zeros(self.num_envs, dtype=bool)
        if self.terminate_unhealthy:
            terminated = terminated | unhealthy(self.qpos)
        return reward.astype(np.float32), terminated, {"success": self.found_goal.copy(), "at_goal": at_goal}


class AntReachEnv(SingleTaskEnv):
    """A single ANT REACH environment (``gymnasium.Env``), the same dynamics as one batch copy."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        noise: float = 0.0,
        max_steps: int = DEFAULT_MAX_STEPS,
        terminate_on_success: bool = False,
        render_mode: str | None = None,
        marker_noise: bool = False,
    ) -> None:
        batch = AntReachVecEnv(
            1, noise, max_steps, terminate_on_success, autoreset_mode=AutoresetMode.DISABLED, marker_noise=marker_noise
        )
        super().__init__(batch, render_mode)

    def _render(self) -> np.ndarray:
        return render_frames(self._batch.qpos[:1], self._batch.qvel[:1])[0]


def render_frames(qpos: np.ndarray, qvel: np.ndarray, width: int = 320, height: int = 240) -> np.ndarray:
    """RGB frames (N, height, width, 3) uint8 of states qpos (N, 22), qvel (N, 20), seen from behind
    the start as the authors' viewer, but higher and 15 m away so that every goal is in view (set
    ``MUJOCO_GL=osmesa`` without a display)."""
    model = ant_model()
    data = mujoco.MjData(model)
    renderer = _renderer(width, height)
    camera = mujoco.MjvCamera()
    camera.lookat[:] = (0.0, 2.5, 0.0)
    camera.distance, camera.azimuth, camera.elevation = 15.0, 90.0, -40.0
    frames = []
    for position, velocity in zip(np.asarray(qpos), np.asarray(qvel)):  # frames to draw, not a simulation
        data.qpos[:], data.qvel[:] = position, velocity
        mujoco.mj_forward(model, data)
        renderer.update_scene(data, camera=camera)
        frames.append(renderer.render().copy())
    return np.stack(frames)


@functools.cache
def _renderer(width: int, height: int) -> mujoco.Renderer:
    return mujoco.Renderer(ant_model(), height=height, width=width)
