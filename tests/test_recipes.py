"""The README's three recipes for reusing the helpers (``recipes/``), run small: the package's PPO
on CartPole-v1, the goal-proximity reward on MountainCar-v0, a reward source of one's own in
Algorithm 1."""

import numpy as np
import pytest
import torch
from helpers import TINY, load_recipe

from goalprox_tutorial.proximity import GoalProximityReward
from goalprox_tutorial.rollouts import evaluate_states
from goalprox_tutorial.training import TrainConfig, collect_rollout, make_env


@pytest.mark.slow  # pytest -m 'not slow' skips it (CI runs it)
def test_the_package_s_ppo_learns_cartpole():
    curve = load_recipe("ppo_cartpole").train_cartpole(total_steps=40_000)
    assert np.nanmean(curve[:3]) < 50  # a random policy balances ~20 steps
    assert np.nanmean(curve[-5:]) >= 200  # 500 is the most an episode can give


@pytest.mark.slow  # pytest -m 'not slow' skips it (CI runs it)
@pytest.mark.filterwarnings("ignore:.*precision lowered")
def test_the_proximity_reward_drives_mountaincar_to_the_flag(monkeypatch):
    mountaincar = load_recipe("proximity_mountaincar")
    demos = mountaincar.expert_demos()
    flag = 2 * (0.5 + 1.2) / 1.8 - 1 - 1e-6  # x = 0.5 on [-1.2, 0.6], rescaled to [-1, 1]
    assert len(demos) == 20 and all(o[-1, 0] >= flag > o[-2, 0] for o in demos.observations)
    curve = mountaincar.train_with_proximity(total_steps=16 * 1024)
    assert np.nanmean(curve[-4:]) >= 0.5
    # the control: the same loop and budget with a reward of 0 never reaches the flag
    monkeypatch.setattr(mountaincar.GoalProximityReward, "rewards", lambda self, r: (torch.zeros(r.actions.shape), {}))
    assert np.nansum(mountaincar.train_with_proximity(total_steps=16 * 1024)) == 0


def test_a_reward_source_of_one_s_own_runs_in_algorithm_1():
    own = load_recipe("own_reward_source")
    config = TrainConfig.for_task("navigation", **TINY, total_steps=3 * 8 * 16)
    result = own.train_with_potential(config)
    source = result.reward_source
    assert isinstance(source, own.ProximityAsPotential) and source.gamma == config.ppo.gamma
    last = result.metrics[-1]
    assert last["mine/gamma"] == config.ppo.gamma and "proximity/loss" in last  # its logs, and Eq. 2 still ran
    # its reward is Eq. 5 less (1 - gamma) fbar(s'), on a rollout of the trained policy
    env = make_env("navigation", num_envs=4, **config.env_params())
    rollout, _ = collect_rollout(env, result.model, env.reset(seed=1)[0], 8)
    shaped, _ = source.rewards(rollout)
    eq5, _ = GoalProximityReward.rewards(source, rollout)
    with torch.no_grad():
        _, following = evaluate_states(source.ensemble, rollout)
    torch.testing.assert_close(shaped, eq5 - (1 - source.gamma) * following.mean(0).clamp(0, 1))
    assert not torch.allclose(shaped, eq5)
