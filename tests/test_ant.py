"""ANT REACH: the model (the authors' settings on gymnasium's ant), the 132-d state, episodes
(goal at 5 m, success once within 0.5 m, never an early end), the noise knob, the contact
forces that a step leaves at 0, and the committed expert and demonstrations (batch == singles,
seeding and bad actions: test_task_contract.py)."""

from __future__ import annotations

import os

import gymnasium as gym
import mujoco
import numpy as np
import pytest
import torch
from gymnasium.vector import AutoresetMode
from helpers import DEMOS_ROOT, regenerate_demos

from goalprox_tutorial import demos, experiments, make_env, rendering
from goalprox_tutorial.baselines.oracle import TaskReward
from goalprox_tutorial.config import TrainConfig
from goalprox_tutorial.ppo import ActorCritic
from goalprox_tutorial.rollouts import collect_rollout
from goalprox_tutorial.tasks import ant, get_task
from goalprox_tutorial.training import train, trained_expert


def test_the_model_is_gymnasiums_ant_with_the_authors_settings():
    model = ant.ant_model()
    gymnasium_ant = mujoco.MjModel.from_xml_path(
        os.path.join(os.path.dirname(gym.__file__), "envs", "mujoco", "assets", "ant.xml")
    )
    assert model.opt.timestep == 0.02 and gymnasium_ant.opt.timestep == 0.01
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert (model.nq, model.nv, model.nu, model.nbody) == (22, 20, 8, 15)  # the ant (15, 14, 8, 14) + marker
    np.testing.assert_array_equal(model.actuator_gear[:, 0], 150.0)
    np.testing.assert_array_equal(model.actuator_ctrlrange, np.tile([-1.0, 1.0], (8, 1)))
    np.testing.assert_allclose(model.geom_solimp[:, :3], np.tile([0.8, 0.8, 0.01], (model.ngeom, 1)))
    np.testing.assert_allclose(model.geom_solref, np.tile([0.02, 1.0], (model.ngeom, 1)))
    # the ant's own bodies and masses are gymnasium's
    np.testing.assert_allclose(model.body_mass[: gymnasium_ant.nbody], gymnasium_ant.body_mass)
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(model.njnt)]
    assert names == ["root", *ant.JOINTS, "goal"]


def test_the_goal_marker_touches_the_floor_but_never_the_ant():
    model = ant.ant_model()
    marker = model.geom_bodyid == model.nbody - 1
    floor = 0
    for geom in np.flatnonzero(~marker):
        for other in np.flatnonzero(marker):
            touch = (model.geom_contype[geom] & model.geom_conaffinity[other]) or (
                model.geom_contype[other] & model.geom_conaffinity[geom]
            )
            assert bool(touch) == (geom == floor)


def test_state_layout_and_spaces():
    env = make_env("ant_reach", num_envs=3, seed=0)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (3, 132) and obs.dtype == np.float32 and len(ant.STATE_LAYOUT) == 132
    np.testing.assert_allclose(obs[:, :20], env.qpos[:, 2:], atol=1e-6)
    np.testing.assert_allclose(obs[:, 20:40], env.qvel, atol=1e-6)
    assert np.all(obs[:, ant.CONTACT] == 0.0) and ant.CONTACT.stop - ant.CONTACT.start == 90
    np.testing.assert_allclose(obs[:, -2:], env.goal - env.qpos[:, :2], atol=1e-6)
    assert ant.STATE_LAYOUT[0] == "torso_z" and ant.STATE_LAYOUT[-2:] == ("goal_minus_torso_x", "goal_minus_torso_y")
    spec = get_task("ant_reach")
    assert spec.state_shape == (132,) and spec.num_actions == 8 and not spec.discrete
    assert spec.default_max_steps == 50 and spec.num_demos == 1000 and spec.knob == "noise"
    assert spec.settings == (0.0, 0.01, 0.03, 0.05) and spec.demo_setting == 0.0


def test_goals_lie_5_m_away_ahead_or_to_the_sides():
    env = ant.AntReachVecEnv(2000, seed=0)
    distance = np.linalg.norm(env.goal, axis=1)
    np.testing.assert_allclose(distance, 5.0)
    angle = np.arctan2(env.goal[:, 1], env.goal[:, 0])
    assert angle.min() >= 0.0 and angle.max() <= np.pi
    assert angle.min() < 0.05 and angle.max() > np.pi - 0.05  # the whole half circle
    np.testing.assert_allclose(env.qpos[:, 15:17], env.goal)  # the marker stands on the goal


@pytest.mark.parametrize("noise", [0.0, 0.05])
@pytest.mark.parametrize("marker_noise", [False, True])
def test_the_noise_knob_perturbs_the_initial_joints_uniformly(noise, marker_noise):
    env = ant.AntReachVecEnv(4000, noise=noise, seed=0, marker_noise=marker_noise)
    start = np.concatenate([ant.INIT_QPOS, ant.GOAL_INIT_QPOS])
    offset = env.qpos - start
    ant_offset, marker_offset = offset[:, : ant.NQ - 7], offset[:, ant.NQ - 5 :]  # the goal's x, y are set
    assert np.abs(ant_offset).max() <= noise
    if noise:
        assert np.abs(ant_offset).max() > 0.99 * noise and abs(ant_offset.mean()) < 0.01 * noise
    # the goal marker's height and orientation: noisy only as the authors' code has it
    assert np.abs(marker_offset).max() == pytest.approx(noise if marker_noise else 0.0, rel=0.01)
    assert np.abs(env.qvel).max() <= ant.VELOCITY_NOISE and np.abs(env.qvel).max() > 0.99 * ant.VELOCITY_NOISE
    assert ("marker_noise" in env.params) == marker_noise  # demonstrations' params are unchanged


def test_marker_noise_is_a_setting_of_ant_reach_only_and_old_ant_runs_had_it():
    assert "marker_noise" not in TrainConfig.for_task("ant_reach").env_params(evaluation=True)
    authors = TrainConfig.for_task("ant_reach", preset="marker-noise")
    assert authors.env_params()["marker_noise"] and authors.env_params(evaluation=True)["marker_noise"]
    assert authors.variant == "marker-noise"
    with pytest.raises(ValueError, match="marker_noise is for ANT REACH only"):
        TrainConfig.for_task("fetch_push", marker_noise=True).validate()
    # a config.json written before the setting existed: its runs had the noise on the marker
    saved = TrainConfig.for_task("ant_reach").to_dict()
    del saved["marker_noise"]
    assert experiments.config_from_json(saved).marker_noise


@pytest.mark.parametrize("noise", [-0.01, float("nan")])
def test_bad_noise_raises(noise):
    with pytest.raises(ValueError, match="noise must be >= 0"):
        ant.AntReachVecEnv(1, noise=noise)


def test_success_counts_once_reached_and_no_episode_ends_early():
    env = ant.AntReachVecEnv(2, max_steps=10, seed=0)
    for t in range(1, 11):
        if t == 3:  # copy 0 is put on its goal for one step, then leaves it
            env.qpos[0, :2] = env.goal[0]
        if t == 4:
            env.qpos[0, :2] = 0.0
        obs, reward, terminated, truncated, info = env.step(np.zeros((2, 8)))
        assert not terminated.any() and truncated.all() == (t == 10)
        assert info["at_goal"][0] == (t == 3) and not info["at_goal"][1]
        assert info["success"][0] == (t >= 3) and not info["success"][1]
    assert not env.found_goal.any() and not env.reached_goal.any()  # reset in the same step


def test_the_reward_is_the_authors_reaching_reward():
    env = ant.AntReachVecEnv(3, seed=1)
    actions = np.array([[0.0] * 8, [0.5] * 8, [2.0] * 8])  # the last is clipped to 1
    _, reward, *_ = env.step(actions)
    distance = np.linalg.norm(env.goal - env.qpos[:, :2], axis=1)
    expected = 1 - distance / 5 - 0.005 * np.array([0.0, 8 * 0.25, 8.0])
    np.testing.assert_allclose(reward, expected, atol=1e-6)  # from the float32 state


def test_a_step_is_five_physics_steps_of_mujoco():
    qpos, qvel, _ = ant.sample_episodes(np.array([3], np.uint64), np.array([0], np.uint64), 0.05)
    action = np.random.default_rng(1).uniform(-1, 1, (1, 8))
    stepped_qpos, stepped_qvel = ant.step_physics(qpos, qvel, action)
    model = ant.ant_model()
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:], data.ctrl[:] = qpos[0], qvel[0], action[0]
    for _ in range(5):
        mujoco.mj_step(model, data)
    np.testing.assert_allclose(stepped_qpos[0], data.qpos, atol=1e-9)
    np.testing.assert_allclose(stepped_qvel[0], data.qvel, atol=1e-9)


def test_a_step_leaves_the_contact_forces_at_zero():
    """As with the authors' mujoco-py 2.0: cfrc_ext is 0 unless mj_rnePostConstraint is asked for."""
    env = ant.AntReachVecEnv(1, seed=0)
    for _ in range(10):  # the ant lands on the floor
        env.step(np.ones((1, 8)))
    after_step, requested = ant.contact_forces_after_step(env.qpos[0], env.qvel[0], np.ones(8))
    assert np.all(after_step == 0.0) and np.abs(requested).max() > 1.0


def test_disabled_autoreset_keeps_the_final_state():
    env = ant.AntReachVecEnv(1, max_steps=3, seed=0, autoreset_mode=AutoresetMode.DISABLED)
    for _ in range(3):
        obs, *_ = env.step(np.zeros((1, 8)))
    assert env.elapsed_steps[0] == 3
    np.testing.assert_allclose(obs[0, :20], env.qpos[0, 2:], atol=1e-6)


@pytest.mark.skipif(rendering.rendering_problem() is not None, reason=str(rendering.rendering_problem()))
def test_frames_of_an_episode_show_the_ant_and_its_flag():
    frames, states, success = rendering.episode_frames("ant_reach", lambda obs: np.zeros((1, 8)), seed=0, every=25)
    assert frames.shape == (3, 240, 320, 3) and frames.dtype == np.uint8  # steps 0, 25 and 50
    assert states.shape == (51, 132) and not success  # standing still reaches nothing
    green = (frames[..., 1] > 100) & (frames[..., 0] < 60) & (frames[..., 2] < 60)
    assert np.all(green.sum(axis=(1, 2)) > 20)  # the flag


def test_the_settings_are_tables_2_and_3():
    config = TrainConfig.for_task("ant_reach")
    assert config.noise == 0.05 and config.num_envs * config.num_steps == 16_000 and config.max_steps == 50
    proximity = config.proximity
    assert (proximity.lr, proximity.batch_size, proximity.online_samples) == (1e-4, 128, 128)
    assert proximity.agent_buffer_size == 16_000 and proximity.uncertainty_coef == 0.01
    assert config.policy.normalize_obs and config.ppo.entropy_coef == 0.001
    assert config.demos_path().name == "ant_reach_noise0.0" and config.env_params(evaluation=True)["noise"] == 0.05


def test_a_rollout_counts_an_episode_that_reached_its_goal_as_a_success():
    """ANT episodes go on after the goal: the rollout's success (and so the last-100-episodes
    goal completion of training) is the task's, not ``terminated``."""
    env = ant.AntReachVecEnv(2, max_steps=3, seed=0)
    env.goal[0] = env.qpos[0, :2]  # copy 0's goal under its torso
    torch.manual_seed(0)
    model = ActorCritic(ant.STATE_SHAPE, get_task("ant_reach").action_space, normalize_obs=True)
    rollout, _ = collect_rollout(env, model, env.observe(), 3)
    assert not rollout.terminated.any() and rollout.truncated[2].all()
    assert rollout.success[2].tolist() == [True, False]


def test_task_reward_recomputes_the_environments_reward_from_a_rollout():
    torch.manual_seed(0)
    model = ActorCritic(ant.STATE_SHAPE, get_task("ant_reach").action_space, normalize_obs=True)
    env = ant.AntReachVecEnv(3, max_steps=4, seed=7)
    rollout, _ = collect_rollout(env, model, env.observe(), 6)  # through an autoreset
    replay = ant.AntReachVecEnv(3, max_steps=4, seed=7)
    expected = np.stack([replay.step(action.numpy())[1] for action in rollout.actions])
    rewards, _ = TaskReward("ant_reach").rewards(rollout)
    np.testing.assert_allclose(rewards.numpy(), expected, atol=1e-6)
    with pytest.raises(ValueError, match="task-reward needs a task with a reward of its own"):
        TaskReward("navigation")


def test_demonstration_episodes_end_at_the_goal():
    env = ant.AntReachVecEnv(2, seed=0, terminate_on_success=True)
    env.qpos[0, :2] = env.goal[0]
    _, _, terminated, truncated, info = env.step(np.zeros((2, 8)))
    assert terminated.tolist() == [True, False] and not truncated.any() and info["success"].tolist() == [True, False]
    assert get_task("ant_reach").demo_params == {"terminate_on_success": True}


def test_unhealthy_ants_end_the_training_episodes_that_ask_for_it():
    """Too high (a leap: z > 1.0), upside down, or healthy; only ``terminate_unhealthy`` ends them."""
    for ends in (False, True):
        env = ant.AntReachVecEnv(3, seed=0, terminate_unhealthy=ends)
        env.qpos[0, 2] = 1.5
        env.qpos[1, 3:7] = (0.0, 1.0, 0.0, 0.0)  # half a turn about x: on its back
        assert ant.unhealthy(env.qpos).tolist() == [True, True, False]
        _, _, terminated, truncated, _ = env.step(np.zeros((3, 8)))
        assert terminated.tolist() == [ends, ends, False] and not truncated.any()
        assert ("terminate_unhealthy" in env.params) == ends  # demonstrations' params are unchanged
    config = TrainConfig.for_task("ant_reach", terminate_unhealthy=True, method="task-reward")
    config.validate()
    assert config.env_params()["terminate_unhealthy"] and "terminate_unhealthy" not in config.env_params(True)
    with pytest.raises(ValueError, match="terminate_unhealthy is for \\['ant_reach'\\] only; maze2d"):
        TrainConfig.for_task("maze2d", terminate_unhealthy=True).validate()


def test_the_expert_is_a_trained_run_and_its_absence_a_clear_error(tmp_path):
    with pytest.raises(
        ValueError,
        match=r"expert=lambda env, seed: trained\) with trained = "
        r"training.trained_expert\(demos.TRAINED_EXPERTS\['ant_reach'\]\)",
    ):
        demos.collect_demos("ant_reach", 2, seed=0)  # no expert of its own: a trained one is passed
    with pytest.raises(FileNotFoundError, match="train --task ant_reach --method task-reward"):
        trained_expert(tmp_path / "missing")
    small = {"num_envs": 2, "num_steps": 50, "total_steps": 100, "eval_episodes": 2, "torch_threads": 1}
    config = TrainConfig.for_task("ant_reach", method="task-reward", noise=0.0, **small)
    train(config, tmp_path / "expert", progress=False)
    act, description = trained_expert(tmp_path / "expert")
    obs = ant.AntReachVecEnv(3, seed=0).observe()
    actions = act(obs)
    assert actions.shape == (3, 8) and np.array_equal(actions, act(obs))  # deterministic
    assert description["expert"] == "ppo_on_the_task_reward"


# --- the committed expert and its demonstrations ----------------------------------------------
FRESH_SEED = 2_000_000  # neither demonstration seeds (0, 1, ...) nor evaluation seeds (1,000,000, ...)


def test_the_committed_expert_reaches_at_least_90_percent_of_fresh_goals():
    act, description = trained_expert(demos.ANT_EXPERT)
    assert description["expert"] == "ppo_on_the_task_reward"
    env = ant.AntReachVecEnv(200, seed=FRESH_SEED, autoreset_mode=AutoresetMode.DISABLED)
    obs, success = env.observe(), np.zeros(200, dtype=bool)
    for _ in range(ant.DEFAULT_MAX_STEPS):
        obs, _, _, _, info = env.step(act(obs))
        success |= info["success"]
    assert success.mean() >= 0.9


def test_the_committed_demonstrations_end_at_their_goals():
    committed = demos.load_demos(DEMOS_ROOT / "ant_reach_noise0.0", task="ant_reach")
    assert len(committed) == 1000 and committed.state_shape == ant.STATE_SHAPE
    assert committed.metadata["params"]["noise"] == 0.0
    assert committed.metadata["expert"] == "ppo_on_the_task_reward"
    for states, actions in zip(committed.observations, committed.actions):
        assert actions.shape == (len(states) - 1, *ant.ACTION_SHAPE)
        assert np.linalg.norm(states[-1, -2:]) < ant.SUCCESS_DISTANCE  # goal - torso at the last state
        assert (np.linalg.norm(states[:-1, -2:], axis=1) >= ant.SUCCESS_DISTANCE).all()


@pytest.mark.slow  # pytest -m 'not slow' skips it (CI runs it)
def test_cli_regenerates_the_committed_demonstrations_byte_for_byte(tmp_path):
    reference = DEMOS_ROOT / "ant_reach_noise0.0"
    regenerate_demos(reference, tmp_path / "regen")
    assert (tmp_path / "regen" / demos.ARRAYS_FILE).read_bytes() == (reference / demos.ARRAYS_FILE).read_bytes()
