"""The goal-proximity reward inside Stable-Baselines3 (``goalprox_tutorial.sb3``): the wrapper's rewards
are ``GoalProximityReward.rewards`` on the same transitions (true final states at episode ends), through
the package's batched env and through SB3's own ``DummyVecEnv`` of ``gymnasium.make`` envs; the callback
runs Eq. 1 once and Eq. 2 on every rollout; ``recipes/sb3_goalprox.py`` runs small."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from helpers import load_recipe
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import goalprox_tutorial as gp
from goalprox_tutorial import sb3
from goalprox_tutorial.config import TrainConfig
from goalprox_tutorial.demos import Demonstrations
from goalprox_tutorial.experts import bfs_expert_actions, shortest_distances
from goalprox_tutorial.methods import make_reward_source
from goalprox_tutorial.registration import env_id
from goalprox_tutorial.rollouts import collect_rollout
from goalprox_tutorial.training import load_training_demos

SMALL = {"num_envs": 4, "num_steps": 8, "torch_threads": 1}
ENCODERS = {"policy": {"encoder": "strided"}, "proximity": {"encoder": "strided", "pretrain_epochs": 1}}


def small_config(task: str, **overrides) -> TrainConfig:
    extra = ENCODERS if task == "navigation" else {"proximity": {"pretrain_epochs": 1}, "ppo": {"minibatches": 4}}
    return TrainConfig.for_task(task, **{**SMALL, **extra, **overrides})


def pretrained_source(config: TrainConfig, num_demos: int = 30):
    """The run's ``GoalProximityReward`` after one epoch of Eq. 1 on ``num_demos`` of its demonstrations."""
    demos = load_training_demos(config)
    demos = Demonstrations(demos.observations[:num_demos], None, demos.metadata)
    source = make_reward_source(config, demos, torch.Generator().manual_seed(0))
    source.pretrain()
    return source


class MostlyExpert:
    """A policy for ``collect_rollout``: on NAVIGATION the BFS expert's action with probability 0.7
    (so that some episodes reach their goal), else a random one; on the continuous tasks random actions."""

    def __init__(self, env, rng: np.random.Generator) -> None:
        self.env, self.rng = env, rng

    def act(self, states: torch.Tensor, deterministic: bool = False):
        n, space = len(states), self.env.single_action_space
        if isinstance(space, gym.spaces.Discrete):
            actions = self.rng.integers(0, space.n, n)
            expert = bfs_expert_actions(shortest_distances(self.env.walls, self.env.goal), self.env.agent, self.rng)
            actions = np.where(self.rng.random(n) < 0.7, expert, actions)
        else:
            actions = self.rng.uniform(-1, 1, (n, *space.shape)).astype(np.float32)
        return torch.as_tensor(actions), torch.zeros(n)


ROUTES = {
    "batched": lambda task, n, params: sb3.BatchedVecEnv(gp.make_env(task, num_envs=n, **params)),
    "dummy": lambda task, n, params: DummyVecEnv([lambda: gym.make(env_id(task), **params)] * n),
    "make_vec": lambda task, n, params: sb3.BatchedVecEnv(gym.make_vec(env_id(task), num_envs=n, **params)),
}


@pytest.mark.parametrize("route", sorted(ROUTES))
@pytest.mark.parametrize("task", ["navigation", "maze2d"])
def test_the_wrapper_s_rewards_are_goal_proximity_rewards_on_the_same_transitions(task, route):
    config = small_config(task)
    source = pretrained_source(config)
    params = {**config.env_params(), "max_steps": 8}  # short episodes: many ends within the rollout
    steps, n, seed = 40, 4, 7
    # the package's rollout of a policy, then the same actions through SB3's VecEnv and the wrapper
    reference_env = gp.make_env(task, num_envs=n, **params)
    obs, _ = reference_env.reset(seed=seed)
    rollout, _ = collect_rollout(reference_env, MostlyExpert(reference_env, np.random.default_rng(0)), obs, steps)
    expected, _ = source.rewards(rollout)
    assert rollout.truncated.any() and (task != "navigation" or rollout.terminated.any())

    venv = sb3.VecGoalProximityReward(ROUTES[route](task, n, params), source)
    venv.seed(seed)  # copy i plays the episodes of seed 7 + i, as the reference batch's copy i
    first = venv.reset()
    np.testing.assert_array_equal(first, rollout.states[0].numpy())
    rewards = []
    for t in range(steps):
        _, reward, dones, infos = venv.step(rollout.actions[t].numpy())
        np.testing.assert_array_equal(dones, rollout.dones[t].numpy())
        assert all("task_reward" in info for info in infos)
        rewards.append(torch.as_tensor(reward))
    torch.testing.assert_close(torch.stack(rewards), expected, rtol=1e-5, atol=1e-6)
    assert expected.abs().max() > 0  # the pretrained function gives rewards that differ from 0

    kept = venv.take_rollout()  # what Eq. 2 trains on: the same states, true next states and goal flags
    torch.testing.assert_close(kept.states, rollout.states, rtol=0, atol=0)
    torch.testing.assert_close(kept.next_states(), rollout.next_states(), rtol=0, atol=0)
    for name in ("terminated", "truncated", "after_goal", "success"):
        assert torch.equal(getattr(kept, name), getattr(rollout, name)), name
    assert venv.take_rollout() is None


def test_the_wrapper_refuses_the_action_input_ablation():
    config = small_config("navigation", proximity={"encoder": "strided", "action_input": True})
    source = make_reward_source(config, load_training_demos(config), torch.Generator().manual_seed(0))
    with pytest.raises(ValueError, match="a_"):
        sb3.VecGoalProximityReward(sb3.BatchedVecEnv(gp.make_env("navigation", num_envs=2)), source)


def test_the_callback_pretrains_once_and_runs_eq2_on_every_rollout(monkeypatch):
    config = small_config("navigation", total_steps=3 * 4 * 8, max_steps=6)  # episodes end in every rollout
    source = pretrained_source(config)
    calls = {"pretrain": 0, "update": 0}
    pretrain, update = source.pretrain, source.update

    def counted(name, method):
        def call(*args):
            calls[name] += 1
            return method(*args)

        return call

    monkeypatch.setattr(source, "pretrain", counted("pretrain", pretrain))
    monkeypatch.setattr(source, "update", counted("update", update))
    env = gp.make_env("navigation", num_envs=config.num_envs, **config.env_params())
    venv = sb3.normalized(sb3.VecGoalProximityReward(sb3.BatchedVecEnv(env), source), config)
    assert isinstance(venv, VecNormalize) and not venv.norm_obs and venv.norm_reward
    model = PPO("MlpPolicy", venv, policy_kwargs=sb3.policy_kwargs(config), seed=0, **sb3.ppo_kwargs(config))
    callback = sb3.GoalProximityCallback()
    model.learn(config.total_steps, callback=callback)
    assert calls == {"pretrain": 1, "update": 3} and callback.updates == 3
    assert {"proximity/loss", "proximity/mean", "train/success_rate"} <= set(callback.last_logs)
    model.learn(config.total_steps, callback=sb3.GoalProximityCallback(), reset_num_timesteps=False)
    assert calls == {"pretrain": 1, "update": 6}  # Eq. 1 once per wrapper
    assert source.agent_buffer.size == 6 * 4 * 8  # every acted state went to Eq. 2's buffer
    completion = gp.evaluation.goal_completion(sb3.SB3Policy(model), "navigation", config.env_params(), episodes=8)
    assert 0.0 <= completion <= 1.0


def test_ppo_kwargs_follow_the_config_and_its_learning_rate_schedule():
    config = TrainConfig.for_task("navigation", total_steps=300_000)
    kwargs = sb3.ppo_kwargs(config)
    assert (kwargs["n_steps"], kwargs["batch_size"], kwargs["n_epochs"]) == (128, 1024, 4)
    assert kwargs["clip_range_vf"] is None and kwargs["vf_coef"] == 0.25 and kwargs["ent_coef"] == 0.01
    schedule, rollout = kwargs["learning_rate"], 32 * 128
    # SB3 asks after each rollout; the package's update u (1, 2, ...) uses lr * (1 - (u - 1) * rollout / 5M)
    for update in (1, 2, 50):
        remaining = 1 - update * rollout / 300_000
        assert schedule(remaining) == pytest.approx(1e-3 * (1 - (update - 1) * rollout / 5_000_000))
    assert sb3.policy_kwargs(TrainConfig.for_task("maze2d"))["activation_fn"] is torch.nn.Tanh


def test_the_batched_vec_env_gives_sb3_s_episode_ends():
    venv = sb3.BatchedVecEnv(gp.make_env("navigation", num_envs=3, max_steps=2))
    venv.seed(5)
    obs = venv.reset()
    reference = gp.make_env("navigation", num_envs=3, max_steps=2, seed=5).observe()
    np.testing.assert_array_equal(obs, reference)
    for _ in range(2):
        obs, rewards, dones, infos = venv.step(np.zeros(3, dtype=np.int64))
    assert dones.all() and rewards.dtype == np.float32
    for info in infos:
        assert info["TimeLimit.truncated"] and "success" in info and info["is_success"] is False
        assert info["terminal_observation"].shape == (19, 19, 4)
    assert venv.get_attr("num_envs") == [3, 3, 3] and venv.env_is_wrapped(gym.Wrapper) == [False] * 3
    with pytest.raises(ValueError, match="SAME_STEP"):
        sb3.BatchedVecEnv(gp.make_env("navigation", num_envs=2, autoreset_mode=gym.vector.AutoresetMode.DISABLED))


@pytest.mark.parametrize("task", ["navigation", "maze2d"])
def test_the_sb3_recipe_runs_small(task):
    result = load_recipe("sb3_goalprox").train_sb3(
        small_config(task, total_steps=2 * 4 * 8, eval_episodes=8), eval_episodes=8, progress=False
    )
    assert result["steps"] == 2 * 4 * 8 and result["rollouts"] == 2
    assert 0.0 <= result["goal_completion_start"] <= 1.0 and 0.0 <= result["goal_completion"] <= 1.0
    assert "proximity/pretrain_loss" in result["pretrain"] and "proximity/loss" in result["last_logs"]
