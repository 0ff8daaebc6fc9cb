"""HAND ROTATE: gymnasium-robotics' block model stepped as it steps it, the 68-d state, starts and
goals of the authors' noise knob, success within 0.1 rad ending the episode, the committed DDPG +
HER expert and its demonstrations (batch == singles, seeding and bad actions: test_task_contract.py)."""

from __future__ import annotations

import importlib.util
import json
import re
import sys

import gymnasium as gym
import gymnasium_robotics
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from helpers import DEMOS_ROOT, REPO_ROOT

from goalprox_tutorial import demos, experiments, make_env, rendering
from goalprox_tutorial.__main__ import main
from goalprox_tutorial.config import TrainConfig
from goalprox_tutorial.tasks import get_task, hand
from goalprox_tutorial.training import trained_expert


def test_quaternion_helpers():
    angles = np.array([0.3, -1.2, 2.0])
    np.testing.assert_allclose(
        hand.quat_mul(hand.z_rotation(angles), hand.z_rotation(-angles)), [[1, 0, 0, 0]] * 3, atol=1e-12
    )
    identity = np.tile([1.0, 0.0, 0.0, 0.0], (3, 1))
    np.testing.assert_allclose(hand.rotation_error(hand.z_rotation(angles), identity), np.abs(angles), atol=1e-9)
    x_turn = np.array([np.cos(0.25), np.sin(0.25), 0.0, 0.0])  # 0.5 rad about x: counted too
    np.testing.assert_allclose(hand.rotation_error(x_turn, identity[0]), 0.5, atol=1e-9)


def test_a_step_is_gymnasium_robotics_step():
    """From the same physics state and action, gymnasium-robotics' env and ours reach the same state."""
    gym.register_envs(gymnasium_robotics)
    theirs = gym.make(hand.GYM_ID).unwrapped
    theirs.reset(seed=0)
    env = hand.HandRotateVecEnv(1, seed=0)
    p = env.physics
    theirs.data.qpos[:] = env.states[0, 1 : 1 + p.model.nq]
    theirs.data.qvel[:] = env.states[0, 1 + p.model.nq : 1 + p.model.nq + p.model.nv]
    action = np.random.default_rng(0).uniform(-1, 1, 20)
    theirs.step(action.astype(np.float32))
    env.step(action.astype(np.float32)[None])
    np.testing.assert_allclose(env.states[0, 1 : 1 + p.model.nq][:31], theirs.data.qpos[:31], atol=1e-8)  # hand + block


def test_state_layout_and_spaces():
    env = make_env("hand_rotate", num_envs=3, seed=0)
    obs, _ = env.reset(seed=0)
    p = env.physics
    assert obs.shape == (3, 68) and obs.dtype == np.float32 and len(hand.STATE_LAYOUT) == 68
    np.testing.assert_allclose(obs[:, :24], env.states[:, p.robot_qpos], atol=1e-6)
    np.testing.assert_allclose(obs[:, 54:61], env.states[:, p.object_qpos], atol=1e-6)
    assert np.all(obs[:, 61:64] == 0.0)  # the goal's position is zeroed
    np.testing.assert_allclose(obs[:, 64:], env.goal, atol=1e-6)
    spec = get_task("hand_rotate")
    assert spec.state_shape == (68,) and spec.num_actions == 20 and spec.num_demos == 10_000
    assert spec.settings == (0.0, 0.25, 0.35, 0.5) and spec.demo_setting == 0.0 and spec.default_max_steps == 50


@pytest.mark.parametrize("noise", [0.0, 0.5])
def test_starts_and_goals_follow_the_noise_knob(noise):
    seeds, episodes = np.arange(3000, dtype=np.uint64), np.zeros(3000, dtype=np.uint64)
    _, target, initial = hand.sample_starts(seeds, episodes, noise)
    assert initial.min() >= -0.1 - noise and initial.max() <= 0.1
    assert target.min() >= np.pi / 3 - noise and target.max() <= np.pi / 2 + noise
    assert initial.min() < -0.1 - noise + 0.01 and target.max() > np.pi / 2 + noise - 0.01
    env = hand.HandRotateVecEnv(200, noise=noise, seed=0)
    error = hand.rotation_error(env.block_quat, env.goal)
    assert np.all(error > np.pi / 3 - noise - 0.05)  # the goal is the settled block turned by the target angle
    centre_height = env.physics.step(env.states, np.zeros((200, 20)), 1)[1][:, 2]
    assert np.all(centre_height > hand.ON_PALM_HEIGHT)


def test_a_start_that_falls_off_the_palm_is_drawn_again(monkeypatch):
    seeds, episodes = np.arange(5, dtype=np.uint64), np.zeros(5, dtype=np.uint64)
    first, _, first_angle = hand.sample_starts(seeds, episodes, 0.0, attempt=0)
    _, _, second_angle = hand.sample_starts(seeds, episodes, 0.0, attempt=1)
    assert not np.allclose(first_angle, second_angle)
    monkeypatch.setattr(hand, "ON_PALM_HEIGHT", 10.0)  # nothing counts as on the palm
    with pytest.raises(RuntimeError, match="fell off the palm in 20 draws"):
        hand.HandRotateVecEnv(2, seed=0)


def test_success_ends_the_episode():
    env = hand.HandRotateVecEnv(2, seed=0)
    env.goal[0] = env.block_quat[0]  # copy 0 already holds its goal orientation
    obs, reward, terminated, truncated, info = env.step(np.zeros((2, 20)))
    assert terminated.tolist() == [True, False] and info["success"].tolist() == [True, False]
    assert reward.tolist() == [1.0, 0.0] and info["_final_obs"][0] and not truncated.any()


def test_bad_noise_raises():
    with pytest.raises(ValueError, match="noise must be >= 0"):
        hand.HandRotateVecEnv(1, noise=-0.1)


@pytest.mark.skipif(rendering.rendering_problem() is not None, reason=str(rendering.rendering_problem()))
def test_frames_of_an_episode_show_the_hand_and_the_goal_block():
    frames, states, success = rendering.episode_frames("hand_rotate", lambda obs: np.zeros((1, 20)), seed=0, every=25)
    assert frames.shape == (3, 240, 320, 3) and states.shape == (51, 68) and not success
    assert frames.std(axis=(1, 2, 3)).min() > 10  # more than the background


def test_the_settings_are_tables_2_and_3():
    config = TrainConfig.for_task("hand_rotate")
    assert config.noise == 0.35 and config.proximity.lr == 1e-4 and config.proximity.online_samples == 4096
    assert config.proximity.batch_size == 128 and config.policy.normalize_obs
    assert config.demos_path().name == "hand_rotate_noise0.0"


def test_goal_proximity_pays_the_authors_step_penalty_and_a_preset_removes_it():
    default, without = (
        TrainConfig.for_task("hand_rotate"),
        TrainConfig.for_task("hand_rotate", preset="no-step-penalty"),
    )
    assert default.proximity.step_penalty == 0.005 and without.proximity.step_penalty == 0.0
    changed = {k for k, v in without.to_dict()["proximity"].items() if default.to_dict()["proximity"][k] != v}
    assert changed == {"step_penalty"} and without.variant == "no-step-penalty"
    assert all(
        TrainConfig.for_task(task).proximity.step_penalty == 0.0 for task in ("navigation", "fetch_push", "ant_reach")
    )
    with pytest.raises(ValueError, match="'no-step-penalty' is defined for \\('hand_rotate',\\)"):
        TrainConfig.for_task("navigation", preset="no-step-penalty")
    # the run made before the penalty existed records no such field, and reads as without it
    saved = json.loads(
        (REPO_ROOT / "data/results/hand_rotate/noise0.35/goalprox+no-step-penalty/seed0/config.json").read_text()
    )
    assert "step_penalty" not in saved["proximity"]
    assert experiments.config_from_json(saved).proximity.step_penalty == 0.0


def test_the_abandoned_gait_search_still_runs_and_records_itself(tmp_path, monkeypatch):
    """The finger-gait search (an expert route REPRODUCTION.md tells) is a diagnostics script, not
    part of the package: bounded periodic actions, a seeded search, and the record it writes."""
    spec = importlib.util.spec_from_file_location(
        "gait_search", REPO_ROOT / "data/diagnostics/hand_rotate/gait_search.py"
    )
    script = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "gait_search", script)  # for its dataclass
    spec.loader.exec_module(script)
    params = np.random.default_rng(0).normal(size=(3, script.GAIT_PARAMS))
    actions = np.stack([script.gait_actions(params, t) for t in range(30)])
    assert actions.shape == (30, 3, 20) and np.abs(actions).max() <= 1.0
    params[:, -1] = -50.0  # the shortest period, 4 steps
    np.testing.assert_allclose(script.gait_actions(params, 1), script.gait_actions(params, 5), atol=1e-9)
    small = dict(generations=2, population=6, elites=2, episodes=2, seed=3)
    a, b = script.search_gait(**small), script.search_gait(**small)
    np.testing.assert_array_equal(a.params, b.params)
    assert [row["generation"] for row in a.history] == [0, 1]
    out = tmp_path / "gait"
    script.main(
        [
            *"--generations 2 --population 6 --elites 2 --episodes 2 --seed 3 --check-episodes 3".split(),
            "--out",
            str(out),
        ]
    )
    record = json.loads((out / "gait.json").read_text())
    np.testing.assert_array_equal(record["params"], a.params)
    assert set(record["success_fresh_episodes"]) == {"0.0", "0.25", "0.35", "0.5"}
    assert record["command"].startswith("python data/diagnostics/hand_rotate/gait_search.py") and "commit" in record


def test_demonstrations_need_the_committed_trained_expert(tmp_path, monkeypatch):
    with pytest.raises(ValueError, match=r"hand_rotate's expert is a trained policy"):
        demos.collect_demos("hand_rotate", 2, seed=0)  # no expert of its own: a trained one is passed
    monkeypatch.setitem(demos.TRAINED_EXPERTS, "hand_rotate", tmp_path / "missing")
    with pytest.raises(SystemExit, match="--task hand_rotate --method ddpg-her --noise 0"):
        main(["demos", "--task", "hand_rotate", "--num-demos", "2", "--out", str(tmp_path / "demos")])


# --- the committed expert and its demonstrations ----------------------------------------------
FRESH_SEED = 2_000_000  # neither demonstration seeds (0, 1, ...) nor evaluation seeds (1,000,000, ...)


def test_the_committed_expert_turns_at_least_90_percent_of_fresh_blocks():
    act, description = trained_expert(demos.HAND_EXPERT)
    assert description["expert"] == "ddpg_her_on_the_task_success"
    env = hand.HandRotateVecEnv(200, noise=0.0, seed=FRESH_SEED, autoreset_mode=AutoresetMode.DISABLED)
    obs, success = env.observe(), np.zeros(200, dtype=bool)
    for _ in range(hand.DEFAULT_MAX_STEPS):
        obs, _, terminated, _, info = env.step(act(obs))
        success |= info["success"]
        if terminated.all():
            break
    assert success.mean() >= 0.9


HAND_DEMOS = DEMOS_ROOT / "hand_rotate_noise0.0"  # metadata.json committed, demos.npz regenerated (40 MiB)


def test_the_demonstrations_metadata_is_committed_and_names_the_regenerating_command(tmp_path):
    metadata = json.loads((HAND_DEMOS / demos.METADATA_FILE).read_text())
    assert (metadata["task"], metadata["num_demos"], metadata["params"]["noise"]) == ("hand_rotate", 10_000, 0.0)
    (tmp_path / demos.METADATA_FILE).write_text(json.dumps(metadata))
    with pytest.raises(FileNotFoundError, match=re.escape(f"{metadata['command']} --out {tmp_path}")):
        demos.load_demos(tmp_path, task="hand_rotate")


@pytest.mark.skipif(not (HAND_DEMOS / demos.ARRAYS_FILE).is_file(), reason="HAND's demonstrations not regenerated here")
def test_the_regenerated_demonstrations_end_at_their_goals():
    committed = demos.load_demos(HAND_DEMOS, task="hand_rotate")
    assert len(committed) == 10_000 and committed.state_shape == hand.STATE_SHAPE
    assert committed.metadata["params"]["noise"] == 0.0
    assert committed.metadata["expert"] == "ddpg_her_on_the_task_success"
    for states, actions in zip(committed.observations[:500], committed.actions[:500]):
        assert actions.shape == (len(states) - 1, hand.NUM_ACTUATORS)
        block, goal = states[:, 57:61], states[:, 64:68]  # block_qw..qz, goal_qw..qz (hand.STATE_LAYOUT)
        reached = hand.rotation_error(block, goal) < hand.ROTATION_THRESHOLD
        assert reached[-1] and not reached[:-1].any()
