"""FETCH PUSH and PICK: state layout (16-d, no velocities), the noise factor, fidelity to
gymnasium-robotics, the experts and the committed demonstrations (batch == singles, seeding and
bad actions: test_task_contract.py)."""

from __future__ import annotations

import json
import subprocess
import sys

import gymnasium as gym
import gymnasium_robotics
import numpy as np
import pytest
import torch
from gymnasium.vector import AutoresetMode
from helpers import DEMOS_ROOT, REPO_ROOT, regenerate_demos

from goalprox_tutorial import load_demos, make_env
from goalprox_tutorial.baselines.oracle import TaskReward
from goalprox_tutorial.demos import ARRAYS_FILE
from goalprox_tutorial.experts import fetch_pick_expert_actions, fetch_push_expert_actions
from goalprox_tutorial.rollouts import collect_rollout
from goalprox_tutorial.tasks import fetch as fe
from goalprox_tutorial.tasks import get_task

gym.register_envs(gymnasium_robotics)
EXPERTS = {"fetch_push": fetch_push_expert_actions, "fetch_pick": fetch_pick_expert_actions}
VARIANTS = ("fetch_push", "fetch_pick")


@pytest.mark.parametrize("task, action_dim, max_steps", [("fetch_push", 3, 60), ("fetch_pick", 4, 50)])
def test_spec_spaces_and_episode_lengths(task, action_dim, max_steps):
    spec = get_task(task)
    assert spec.state_shape == (16,) and spec.num_actions == action_dim and not spec.discrete
    assert spec.default_max_steps == max_steps and spec.knob == "noise"
    env = make_env(task, num_envs=2, seed=0)
    assert env.single_action_space.shape == (action_dim,)
    for _ in range(max_steps):
        _, _, terminated, truncated, _ = env.step(np.zeros((2, action_dim)))
    assert (terminated | truncated).all()


@pytest.mark.parametrize("task", VARIANTS)
def test_state_layout_is_relative_positions_and_joints_without_velocities(task):
    env = fe.FetchVecEnv(task, 4, seed=1)
    rng = np.random.default_rng(0)
    for _ in range(5):
        obs, *_ = env.step(rng.uniform(-1, 1, (4, env.variant.action_dim)))
    assert obs.shape == (4, 16) and obs.dtype == np.float32
    assert len(fe.STATE_LAYOUT) == 16 and not any("vel" in name for name in fe.STATE_LAYOUT)
    np.testing.assert_allclose(obs[:, 0:3], env.goal - env.object_pos, atol=1e-6)
    np.testing.assert_allclose(obs[:, 3:6], env.gripper_pos - env.object_pos, atol=1e-6)
    p = env.physics
    np.testing.assert_allclose(obs[:, 6:], env.states[:, p.robot_qpos], atol=1e-6)
    names = [fe.STATE_LAYOUT[i] for i in range(6, 16)]
    assert names[0] == "torso_lift" and names[-2:] == ["r_gripper_finger", "l_gripper_finger"]


@pytest.mark.parametrize("task", VARIANTS)
def test_the_authors_layout_is_absolute_positions_fingers_block_rotation_and_goal(task):
    env = fe.FetchVecEnv(task, 4, seed=1, state_layout="authors")
    paper = fe.FetchVecEnv(task, 4, seed=1)
    rng = np.random.default_rng(0)
    for _ in range(5):
        action = rng.uniform(-1, 1, (4, env.variant.action_dim))
        obs, *_ = env.step(action)
        paper_obs, *_ = paper.step(action)
    assert obs.shape == (4, 16) and obs.dtype == np.float32 and len(fe.AUTHORS_STATE_LAYOUT) == 16
    np.testing.assert_allclose(obs[:, 0:3], env.gripper_pos, atol=1e-6)
    np.testing.assert_allclose(obs[:, 3:6], env.object_pos, atol=1e-6)
    np.testing.assert_allclose(obs[:, 6:9], env.object_pos - env.gripper_pos, atol=1e-6)
    np.testing.assert_allclose(obs[:, 13:16], env.goal, atol=1e-6)
    np.testing.assert_allclose(obs[:, 9:11], paper_obs[:, 14:16], atol=1e-6)  # the same physics, seen twice
    quat = env.states[:, env.physics.object_qpos + 3 : env.physics.object_qpos + 7]
    np.testing.assert_allclose(obs[:, 11:13], gymnasium_robotics.utils.rotations.quat2euler(quat)[:, :2], atol=1e-6)
    view = fe.paper_view(obs)  # what the scripted experts read
    np.testing.assert_allclose(view[:, [0, 1, 2, 3, 4, 5, 14, 15]], paper_obs[:, [0, 1, 2, 3, 4, 5, 14, 15]], atol=1e-5)
    assert env.params["state_layout"] == "authors" and "state_layout" not in paper.params
    with pytest.raises(ValueError, match="unknown FETCH state_layout 'joints'"):
        fe.FetchVecEnv(task, 1, state_layout="joints")


@pytest.mark.parametrize("task, count", [("fetch_push", 664), ("fetch_pick", 1000)])
def test_the_authors_layout_demos_are_the_same_episodes(task, count):
    demos = load_demos(DEMOS_ROOT / f"{task}_noise1.0_authors", task=task)
    paper = load_demos(DEMOS_ROOT / f"{task}_noise1.0", task=task)
    assert len(demos) == count and demos.metadata["state_layout"] == list(fe.AUTHORS_STATE_LAYOUT)
    assert demos.metadata["params"]["state_layout"] == "authors"
    np.testing.assert_array_equal(demos.lengths, paper.lengths)
    for states, reference in zip(demos.observations[:50], paper.observations[:50]):
        np.testing.assert_allclose(fe.paper_view(states)[:, 0:6], reference[:, 0:6], atol=1e-5)


def test_a_run_refuses_demos_of_the_other_layout():
    from goalprox_tutorial.config import TrainConfig
    from goalprox_tutorial.runs import load_training_demos

    config = TrainConfig.for_task("fetch_pick", demos=str(DEMOS_ROOT / "fetch_pick_noise1.0_authors"))
    with pytest.raises(ValueError, match="in the 'authors' state layout, expected 'paper'"):
        load_training_demos(config)
    authors = TrainConfig.for_task("fetch_pick", preset="authors-state")
    assert (
        authors.method_name == "goalprox+authors-state" and authors.demos_path().name == "fetch_pick_noise1.0_authors"
    )
    assert len(load_training_demos(authors)) == 1000
    with pytest.raises(ValueError, match="preset 'authors-state' is defined for"):
        TrainConfig.for_task("maze2d", preset="authors-state")


def test_gripper_motion_matches_gymnasium_robotics():
    env = fe.FetchVecEnv("fetch_pick", 1, seed=0)
    reference = gym.make("FetchPickAndPlace-v4").unwrapped
    reference.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(8):
        action = rng.uniform(-1, 1, 4)
        env.step(action[None])
        observation = reference.step(action)[0]["observation"]
        np.testing.assert_allclose(env.gripper_pos[0], observation[:3], atol=1e-4)
        np.testing.assert_allclose(env.states[0, env.physics.finger_qpos], observation[9:11], atol=1e-4)


def test_push_keeps_the_gripper_closed():
    env = fe.FetchVecEnv("fetch_push", 1, seed=0)
    for _ in range(5):
        obs, *_ = env.step(np.array([[0.0, 0.0, 1.0]]))
    assert (obs[0, 14:16] == 0).all()


@pytest.mark.parametrize("noise", [1.0, 1.75, 2.0])
def test_noise_scales_the_block_and_goal_boxes(noise):
    env = fe.FetchVecEnv("fetch_push", 3000, noise=noise, seed=0)
    start = env.physics.initial_gripper
    block = env.object_pos[:, :2] - start[:2] - [0.0, fe.OFFSET]
    goal = env.goal[:, :2] - start[:2] - [0.0, -fe.OFFSET]
    for offsets, y_range in ((block, (0.0, 0.04)), (goal, (-0.04, 0.0))):
        assert np.abs(offsets[:, 0]).max() <= 0.05 * noise + 1e-9
        assert np.abs(offsets[:, 0]).max() > 0.045 * noise  # fills the box
        assert offsets[:, 1].min() >= y_range[0] * noise - 1e-9 and offsets[:, 1].max() <= y_range[1] * noise + 1e-9
        assert offsets[:, 1].max() - offsets[:, 1].min() > 0.036 * noise
    np.testing.assert_allclose(env.goal[:, 2], env.physics.block_height)  # PUSH: on the table
    pick = fe.FetchVecEnv("fetch_pick", 10, noise=noise, seed=0)
    np.testing.assert_allclose(pick.goal[:, 2], pick.physics.block_height + 0.15)


@pytest.mark.parametrize("noise", [0.0, -1.0, float("nan")])
def test_bad_noise_raises(noise):
    with pytest.raises(ValueError, match="noise"):
        fe.FetchVecEnv("fetch_push", noise=noise)


def test_unknown_variant_raises():
    with pytest.raises(ValueError, match="fetch_push"):
        fe.FetchVecEnv("fetch_slide")


def test_success_ends_the_episode_and_autoresets():
    env = fe.FetchVecEnv("fetch_push", 1, seed=0)
    env.sensors[:, 3:6] = env.goal  # as if the block had just been pushed onto the goal
    p = env.physics
    env.states[:, [p.object_qpos, p.object_qpos + 1, p.object_qpos + 2]] = env.goal
    _, reward, terminated, truncated, info = env.step(np.zeros((1, 3)))
    assert terminated[0] and info["success"][0] and reward[0] == 1.0 and not truncated[0]
    assert np.linalg.norm(info["final_obs"][0, 0:3]) < fe.SUCCESS_DISTANCE
    assert env.elapsed_steps[0] == 0


def test_task_reward_is_the_environments_success_reward():
    # FETCH's reward is 1 at the success that ends an episode, so on a rollout it equals `terminated`
    env = fe.FetchVecEnv("fetch_pick", 16, seed=3)
    rollout, _ = collect_rollout(env, _Scripted(fetch_pick_expert_actions), env.observe(), 60)  # through autoresets
    rewards, _ = TaskReward("fetch_pick").rewards(rollout)
    assert rollout.terminated.sum() >= 16
    np.testing.assert_array_equal(rewards.numpy(), rollout.terminated.float().numpy())
    with pytest.raises(ValueError, match="task-reward reads the paper's state layout"):
        TaskReward("fetch_pick", "authors")


@pytest.mark.slow  # pytest -m 'not slow' skips it (CI runs it)
@pytest.mark.parametrize("task", VARIANTS)
def test_the_expert_succeeds_on_fresh_seeds_at_noise_1(task):
    env = fe.FetchVecEnv(task, 200, autoreset_mode=AutoresetMode.DISABLED)
    obs, _ = env.reset(seed=777_000)
    done = np.zeros(200, dtype=bool)
    success = np.zeros(200, dtype=bool)
    for _ in range(env.max_steps):
        obs, _, terminated, truncated, _ = env.step(EXPERTS[task](obs))
        success |= terminated & ~done
        done |= terminated | truncated
    assert success.mean() >= 0.95


@pytest.mark.parametrize("task, count", [("fetch_push", 664), ("fetch_pick", 1000)])
def test_committed_fetch_demos(task, count):
    demos = load_demos(DEMOS_ROOT / f"{task}_noise1.0", task=task)
    meta = demos.metadata
    assert len(demos) == count and demos.state_shape == (16,)
    assert meta["state_layout"] == list(fe.STATE_LAYOUT) and meta["params"]["noise"] == 1.0
    for states, actions in zip(demos.observations, demos.actions):
        assert actions.shape == (len(states) - 1, get_task(task).num_actions)
        assert np.linalg.norm(states[-1, 0:3]) < fe.SUCCESS_DISTANCE  # ends with the block on the goal
        assert (np.linalg.norm(states[:-1, 0:3], axis=1) >= fe.SUCCESS_DISTANCE).all()


@pytest.mark.slow  # pytest -m 'not slow' skips it (CI runs it)
@pytest.mark.parametrize("name", ["fetch_push_noise1.0", "fetch_pick_noise1.0_authors"])
def test_cli_regenerates_the_committed_sets_byte_for_byte(tmp_path, name):
    reference = DEMOS_ROOT / name
    regenerate_demos(reference, tmp_path / "regen")
    assert (tmp_path / "regen" / ARRAYS_FILE).read_bytes() == (reference / ARRAYS_FILE).read_bytes()


@pytest.mark.slow  # pytest -m 'not slow' skips it (CI runs it)
@pytest.mark.parametrize(
    "task, method",
    [("fetch_push", "goalprox"), ("fetch_pick", "bco"), ("fetch_push", "sqil"), ("fetch_pick", "task-reward")],
)
def test_cli_trains_fetch(tmp_path, task, method):
    out = tmp_path / method
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "goalprox_tutorial",
            "train",
            "--task",
            task,
            "--method",
            method,
            "--noise",
            "1.75",
            "--seed",
            "0",
            "--total-steps",
            "4096",
            "--eval-episodes",
            "8",
            "--torch-threads",
            "1",
            "--ppo-epochs",
            "1",
            "--bc-max-epochs",  # BC and BCO's cloning: a few epochs test the same code as 200
            "2",
            "--out",
            str(out),
            "--quiet",
        ],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    config = json.loads((out / "config.json").read_text())
    settings = tuple(config[key] for key in ("task", "noise", "eval_interval", "max_steps"))
    settings += (config["proximity"]["uncertainty_coef"],)
    assert settings == (task, 1.75, 20, get_task(task).default_max_steps, 0.001)
    assert config["ppo"]["learning_rate"] == 1e-3  # the authors' code
    final = json.loads((out / "final.json").read_text())
    assert 0.0 <= final["goal_completion"] <= 1.0 and final["task"] == task
    header = (out / "metrics.csv").read_text().splitlines()[0].split(",")
    assert ("probe/lifted_10cm" in header) == (task == "fetch_pick")  # the behaviour probe on PICK only


class _Scripted:
    """A policy of a scripted function of the states (N, 16) -> actions (N, A)."""

    def __init__(self, actions) -> None:
        self.actions = actions

    def act(self, states, deterministic=False):
        actions = torch.as_tensor(self.actions(states.numpy()), dtype=torch.float32)
        return actions, torch.zeros(len(actions))


def test_the_pick_probe_sees_the_expert_reach_open_and_lift_and_a_still_arm_do_nothing():
    from goalprox_tutorial.evaluation import FetchPickProbe, goal_completion
    from goalprox_tutorial.tasks.fetch import physics

    params = {"noise": 1.0, "max_steps": 50}
    probe = FetchPickProbe(20, physics("fetch_pick").block_height)
    success = goal_completion(_Scripted(fetch_pick_expert_actions), "fetch_pick", params, 20, True, 0, probe)
    logs = probe.logs()
    assert success >= 0.9 and logs["probe/reached_block"] == 1.0 and logs["probe/open_at_block"] >= 0.9, logs
    assert logs["probe/lifted_5cm"] >= success and logs["probe/lifted_10cm"] >= success, logs
    still = FetchPickProbe(20, physics("fetch_pick").block_height)
    assert goal_completion(_Scripted(lambda s: np.zeros((len(s), 4))), "fetch_pick", params, 20, True, 0, still) == 0
    assert set(still.logs().values()) == {0.0}  # the block starts 10 cm from the gripper and stays on the table
    authors = FetchPickProbe(20, physics("fetch_pick").block_height)  # the same episodes in the authors' layout
    expert = _Scripted(lambda s: fetch_pick_expert_actions(fe.paper_view(s)))
    assert goal_completion(expert, "fetch_pick", {**params, "state_layout": "authors"}, 20, True, 0, authors) == success
    assert authors.logs() == logs
