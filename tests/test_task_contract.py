"""What every continuous task promises, checked the same way for each (MAZE2D, FETCH PUSH and
PICK, ANT REACH, HAND ROTATE): a batch steps exactly as its copies stepped alone, through an
autoreset; copy i of a batch seeded s is seed s + i; stepping before a reset or with a wrongly
shaped or non-finite action is a clear error; gymnasium's ``check_env`` passes on the single env.
Each task's own file tests what is particular to it (its model, state layout, episodes, knob)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from goalprox_tutorial import make_env, make_single_env
from goalprox_tutorial.tasks import get_task

# task -> its knob at a value other than 0 (so the knob's noise is part of what is compared)
TASKS = {
    "maze2d": {"coverage": 0.5},
    "fetch_push": {"noise": 1.75},
    "fetch_pick": {"noise": 1.75},
    "ant_reach": {"noise": 0.05},
    "hand_rotate": {"noise": 0.35},
}
MAX_STEPS = 6  # short episodes, so a few steps pass an autoreset


@pytest.mark.parametrize("task", TASKS)
def test_batch_equals_single_envs_step_for_step(task):
    batch = make_env(task, num_envs=3, seed=10, max_steps=MAX_STEPS, **TASKS[task])
    singles = [make_env(task, num_envs=1, seed=10 + i, max_steps=MAX_STEPS, **TASKS[task]) for i in range(3)]
    rng = np.random.default_rng(0)
    action_dim = get_task(task).num_actions
    for _ in range(MAX_STEPS + 3):  # through an autoreset
        actions = rng.uniform(-1, 1, (3, action_dim))
        obs, reward, terminated, truncated, _ = batch.step(actions)
        for i, env in enumerate(singles):
            single_obs, single_reward, single_terminated, single_truncated, _ = env.step(actions[i : i + 1])
            np.testing.assert_array_equal(single_obs[0], obs[i])
            assert (single_reward[0], single_terminated[0], single_truncated[0]) == (
                reward[i],
                terminated[i],
                truncated[i],
            )


@pytest.mark.parametrize("task", TASKS)
def test_same_seed_same_episodes_and_different_seeds_differ(task):
    a, _ = make_env(task, num_envs=3, **TASKS[task]).reset(seed=5)
    b, _ = make_env(task, num_envs=3, **TASKS[task]).reset(seed=5)
    c, _ = make_env(task, num_envs=3, **TASKS[task]).reset(seed=6)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    np.testing.assert_array_equal(a[1:], c[:-1])  # copy i is seed + i


@pytest.mark.parametrize("task", TASKS)
def test_step_before_reset_and_bad_actions_raise(task):
    action_dim = get_task(task).num_actions
    env = make_env(task, num_envs=2, **TASKS[task])
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros((2, action_dim)))
    env.reset(seed=0)
    with pytest.raises(ValueError, match=rf"\(2, {action_dim}\)"):
        env.step(np.zeros((2, action_dim + 1)))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.full((2, action_dim), np.nan))


@pytest.mark.parametrize("task", TASKS)
def test_check_env_passes(task):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(make_single_env(task, **TASKS[task]), skip_render_check=True)
