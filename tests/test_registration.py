"""The six tasks registered with Gymnasium (``goalprox_tutorial.registration``): ``gymnasium.make`` with the
knob and the other settings as keyword arguments, ``gymnasium.make_vec`` giving the batched env, and
Gymnasium's and Stable-Baselines3's env checkers passing with no warning that points at a real problem."""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env as gymnasium_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import goalprox_tutorial as gp
from goalprox_tutorial.registration import ENV_NAMES, env_id, task_of

# a setting of each task's knob other than its default (Figure 7's values)
SETTINGS = {
    "navigation": {"coverage": 0.25},
    "maze2d": {"coverage": 0.5},
    "fetch_push": {"noise": 1.75},
    "fetch_pick": {"noise": 1.75},
    "ant_reach": {"noise": 0.05},
    "hand_rotate": {"noise": 0.35},
}
# Gymnasium warns about every Box with infinite bounds -- as for its own MuJoCo envs (Ant-v5, ...): a state of
# positions and velocities has none. SB3 reads any 3-d uint8 box as an image for its CnnPolicy; NAVIGATION's
# one-hot grid is not one, and sb3.policy_kwargs gives SB3 the package's CNN without rescaling (tested below).
UNBOUNDED = {"A Box observation space minimum value is -infinity", "A Box observation space maximum value is infinity"}
NOT_AN_IMAGE = {"is an image but the upper and lower bounds are not in [0, 255]", "minimal resolution for an image"}


def warned(check, *args, **kwargs) -> list[str]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check(*args, **kwargs)
    return [str(w.message) for w in caught]


def only_known(messages: list[str], known: set[str]) -> set[str]:
    """The known warnings among ``messages``; fails on any other."""
    unknown = [m for m in messages if not any(k in m for k in known)]
    assert not unknown, unknown
    return {k for k in known if any(k in m for m in messages)}


def test_importing_the_package_registers_all_six_tasks():
    assert set(ENV_NAMES) == set(gp.TASKS)
    for task in gp.TASKS:
        spec = gym.spec(env_id(task))
        assert spec.namespace == "goalprox_tutorial" and task_of(spec) == task and spec.max_episode_steps is None
        assert spec.kwargs == {gp.TASKS[task].knob: spec.kwargs[gp.TASKS[task].knob]}
        assert gym.envs.registration.EnvSpec.from_json(spec.to_json()).entry_point == spec.entry_point
    assert gp.registration.register_tasks() == [env_id(task) for task in gp.TASKS]  # again: nothing changes


@pytest.mark.parametrize("task", sorted(SETTINGS))
def test_gymnasium_make_builds_every_task_and_both_checkers_pass(task):
    env = gym.make(env_id(task), **SETTINGS[task])
    assert env.unwrapped.params.items() >= SETTINGS[task].items()
    obs, _ = env.reset(seed=0)
    reference = gp.make_single_env(task, **SETTINGS[task]).reset(seed=0)[0]
    np.testing.assert_array_equal(obs, reference)  # the package's env, seeded the same
    for _ in range(3):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs) and isinstance(reward, float)
    vector_state = task != "navigation"
    messages = warned(gymnasium_check_env, env.unwrapped, skip_render_check=vector_state)  # MuJoCo: test_rendering
    assert only_known(messages, UNBOUNDED) == (UNBOUNDED if vector_state else set())
    messages = warned(sb3_check_env, gym.make(env_id(task), **SETTINGS[task]))
    assert only_known(messages, NOT_AN_IMAGE) == (set() if vector_state else NOT_AN_IMAGE)


def test_sb3_s_image_warnings_do_not_apply_to_the_grid():
    """SB3's policy built with sb3.policy_kwargs reads NAVIGATION's grid through the package's CNN, unscaled."""
    from stable_baselines3 import PPO

    from goalprox_tutorial import sb3
    from goalprox_tutorial.config import TrainConfig

    config = TrainConfig.for_task("navigation", num_envs=2, num_steps=8, policy={"encoder": "strided"})
    venv = sb3.BatchedVecEnv(gym.make_vec(env_id("navigation"), num_envs=2))
    model = PPO("MlpPolicy", venv, policy_kwargs=sb3.policy_kwargs(config), n_steps=8, batch_size=16)
    assert isinstance(model.policy.features_extractor, sb3.GridCNN) and model.policy.normalize_images is False
    grid = torch.as_tensor(venv.reset())
    features = model.policy.extract_features(grid, model.policy.features_extractor)
    torch.testing.assert_close(features, model.policy.features_extractor.cnn(grid.float())[0])  # not divided by 255


def test_gymnasium_make_refuses_the_other_family_s_knob():
    with pytest.raises((TypeError, ValueError), match="noise"):  # tasks.make_single_env's check
        gym.make(env_id("navigation"), noise=1.0)
    with pytest.raises(ValueError, match="coverage"):
        gym.make(env_id("maze2d"), coverage=0.0)
    with pytest.raises(ValueError, match="not one of the package's ids"):
        task_of("CartPole-v1")


def test_make_vec_gives_the_batched_env_and_sync_the_same_episodes():
    batched = gym.make_vec(env_id("navigation"), num_envs=4, coverage=0.25, max_steps=5)
    assert isinstance(batched, gp.tasks.navigation.NavigationVecEnv) and batched.num_envs == 4
    assert batched.spec.kwargs["coverage"] == 0.25 and batched.params["coverage"] == 0.25
    sync = gym.make_vec(
        env_id("navigation"),
        num_envs=4,
        vectorization_mode="sync",
        vector_kwargs={"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP},
        coverage=0.25,
        max_steps=5,
    )
    assert isinstance(sync, gym.vector.SyncVectorEnv)
    np.testing.assert_array_equal(batched.reset(seed=11)[0], sync.reset(seed=11)[0])
    actions = np.random.default_rng(0).integers(0, 4, (7, 4))
    for step in actions:  # across the time limit: same-step autoresets in both
        a, b = batched.step(step), sync.step(step)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[3], b[3])
    maze = gym.make_vec(env_id("maze2d"), num_envs=2, coverage=0.5)
    assert isinstance(maze, gp.tasks.maze2d.Maze2DVecEnv) and maze.reset(seed=0)[0].shape == (2, 6)


def test_a_fresh_interpreter_finds_the_tasks_through_gymnasium():
    code = (
        "import gymnasium as gym\n"
        "env = gym.make('goalprox_tutorial:goalprox_tutorial/Navigation-v0', coverage=0.25)\n"  # imports the package
        "obs, _ = env.reset(seed=0)\n"
        "print(env.step(0)[0].shape, sorted(k for k in gym.registry if k.startswith('goalprox_tutorial/')))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == (
        "(19, 19, 4) ['goalprox_tutorial/AntReach-v0', 'goalprox_tutorial/FetchPick-v0', "
        "'goalprox_tutorial/FetchPush-v0', 'goalprox_tutorial/HandRotate-v0', 'goalprox_tutorial/Maze2D-v0', "
        "'goalprox_tutorial/Navigation-v0']"
    )
