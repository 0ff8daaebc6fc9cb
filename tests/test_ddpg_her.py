"""DDPG + HER on the task's success (``--method ddpg-her``, HAND ROTATE's expert trainer): HAND's
hindsight goals, the success targets, the state normaliser, and a run through the CLI."""

import csv
import subprocess
import sys

import numpy as np
import pytest
import torch
from helpers import REPO_ROOT

from goalprox_tutorial.baselines.her import (
    DeterministicActor,
    StateNormalizer,
    critic_targets,
    reached,
    relabel,
    success_targets,
)
from goalprox_tutorial.config import GoalGAILConfig, HERConfig
from goalprox_tutorial.tasks import hand, make_env


def hand_states(n: int, seed: int) -> np.ndarray:
    """HAND states (n, 68) of the first steps of random-action episodes."""
    env = make_env("hand_rotate", num_envs=n, noise=0.0)
    obs, _ = env.reset(seed=seed)
    obs, *_ = env.step(np.random.default_rng(seed).uniform(-1, 1, (n, 20)))
    return obs


def test_hand_goals_become_the_future_block_rotation():
    states = hand_states(4, seed=1)
    future = states[::-1].copy()  # other copies' blocks as the "future"
    relabelled = relabel("hand_rotate", torch.as_tensor(states), torch.as_tensor(future)).numpy()
    np.testing.assert_array_equal(relabelled[:, 64:68], future[:, 57:61])
    np.testing.assert_array_equal(np.delete(relabelled, np.s_[64:68], axis=1), np.delete(states, np.s_[64:68], axis=1))
    on_goal = relabel("hand_rotate", torch.as_tensor(states), torch.as_tensor(states))
    assert reached("hand_rotate", on_goal).tolist() == [1.0] * 4
    assert reached("hand_rotate", torch.as_tensor(states)).tolist() == [0.0] * 4  # a turn of pi/3 or more to go


def test_hand_reached_is_the_tasks_rotation_test():
    rng = np.random.default_rng(0)
    states = np.tile(hand_states(1, seed=2), (2000, 1))
    goal = rng.normal(size=(2000, 4))
    goal /= np.linalg.norm(goal, axis=1, keepdims=True)
    block = goal + rng.normal(scale=0.04, size=(2000, 4))  # close to the goal: errors around the threshold
    block /= np.linalg.norm(block, axis=1, keepdims=True)
    states[:, 57:61], states[:, 64:68] = block, goal
    expected = hand.rotation_error(block, goal) < hand.ROTATION_THRESHOLD
    assert 0.2 < expected.mean() < 0.8
    np.testing.assert_array_equal(reached("hand_rotate", torch.as_tensor(states)).numpy(), expected.astype(np.float32))


def test_success_ends_the_goals_episode():
    states = torch.tensor([[0.0, 0.0, 0, 0, 5.0, 5.0]] * 3)
    next_states = torch.tensor([[5.0, 5.2, 0, 0, 5.0, 5.0], [1.0, 1.0, 0, 0, 5.0, 5.0], [1.0, 1.0, 0, 0, 5.0, 5.0]])
    batch = {"states": states, "next_states": next_states, "terminated": torch.tensor([False, False, True])}
    rewards, continuing = success_targets("maze2d", batch)
    assert rewards.tolist() == [1.0, 0.0, 0.0] and continuing.tolist() == [0.0, 1.0, 0.0]


def test_targets_are_clipped_to_the_range_of_q_only_when_asked():
    rewards, continuing = torch.tensor([1.0, 0.0, 0.0, 0.0]), torch.tensor([0.0, 1.0, 1.0, 0.0])
    next_q = torch.tensor([3.0, 3.0, -2.0, 3.0])  # overestimates beyond Q's range [0, 1]
    clipped = critic_targets(rewards, continuing, next_q, 0.98, clip=True)
    assert clipped.tolist() == [1.0, 1.0, 0.0, 0.0]
    raw = critic_targets(rewards, continuing, next_q, 0.98, clip=False)
    np.testing.assert_allclose(raw.numpy(), [1.0, 2.94, -1.96, 0.0], rtol=1e-6)
    assert (
        HERConfig().clip_targets and not GoalGAILConfig().clip_targets
    )  # baselines' HER clips; GoalGAIL's code did not


def test_the_normalizer_scales_by_the_running_statistics_and_clips():
    norm = StateNormalizer(3)
    data = torch.tensor(np.random.default_rng(0).normal([1.0, -2.0, 0.0], [2.0, 0.5, 0.0], size=(500, 3)))
    norm.update(data[:200])
    norm.update(data[200:])
    np.testing.assert_allclose(norm.mean.numpy(), data.mean(0).numpy(), rtol=1e-4)
    np.testing.assert_allclose(norm.std.numpy()[:2], data.std(0, unbiased=False).numpy()[:2], rtol=1e-5)
    assert norm.std[2] == pytest.approx(0.01)  # a constant entry is divided by 0.01, not by 0
    out = norm(torch.stack([data.mean(0), torch.tensor([100.0, -2.0, 0.0])]).float())
    assert out[0].abs().max() < 1e-5 and out[1, 0] == 5.0
    actor = DeterministicActor(3, 2, HERConfig())
    assert {"normalizer.mean", "normalizer.var"} <= set(actor.state_dict())  # the expert keeps its statistics


def test_cli_trains_ddpg_her_on_hand_without_demonstrations(tmp_path):
    flags = ["--total-steps", "2048", "--num-envs", "8", "--num-steps", "16", "--eval-interval", "8"]
    done = subprocess.run(
        [sys.executable, "-m", "goalprox_tutorial", "train", "--task", "hand_rotate", "--method", "ddpg-her"]
        + [*flags, "--noise", "0", "--her-batch-size", "32", "--her-policy-updates-per-step", "0.25"]
        + ["--eval-episodes", "4", "--torch-threads", "1", "--out", str(tmp_path), "--quiet"],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    rows = list(csv.DictReader(open(tmp_path / "metrics.csv")))
    assert [int(float(r["env_steps"])) for r in rows] == [0, 1024, 2048]
    assert rows[-1]["losses/critic"] != "" and "discriminator/loss" not in rows[-1]
    checkpoint = torch.load(tmp_path / "checkpoint.pt", weights_only=True)
    assert set(checkpoint) >= {"policy", "critic"} and "discriminator" not in checkpoint
    assert checkpoint["policy"]["normalizer.count"] > 0


def test_ddpg_her_refuses_a_task_without_goals():
    done = subprocess.run(
        [sys.executable, "-m", "goalprox_tutorial", "train", "--method", "ddpg-her", "--out", "-", "--quiet"],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode != 0 and "ddpg-her needs a goal-conditioned task" in done.stderr
    assert "Traceback" not in done.stderr


@pytest.mark.parametrize("method", ["ddpg-her", "goalgail"])
def test_a_finished_run_loads_back_as_its_actor_and_serves_as_an_expert(tmp_path, method):
    from goalprox_tutorial import training

    small = {"num_envs": 4, "num_steps": 50, "eval_interval": 2, "eval_episodes": 4, "torch_threads": 1}
    section = {"goalgail": {"goalgail": {"random_steps": 200, "batch_size": 16, "discriminator_batch": 16}}}
    own = section.get(method, {"her": {"batch_size": 16, "policy_updates_per_step": 0.25}})
    config = training.TrainConfig.for_task("maze2d", method=method, total_steps=800, **small, **own)
    trained = training.train(config, tmp_path, progress=False)
    loaded = training.load_trained(tmp_path)
    states = torch.as_tensor(make_env("maze2d", num_envs=8).reset(seed=4)[0])
    assert loaded.config == trained.config and torch.equal(loaded.model(states), trained.model(states))
    act, description = training.trained_expert(tmp_path)
    np.testing.assert_array_equal(act(states.numpy()), trained.model(states).detach().numpy())
    expected = {"ddpg-her": "ddpg_her_on_the_task_success", "goalgail": "goalgail"}[method]
    assert description["expert"] == expected and description["expert_run"] == tmp_path.name


def test_hindsight_goals_need_the_papers_fetch_state():
    from goalprox_tutorial import training

    config = training.TrainConfig.for_task("fetch_push", method="ddpg-her", state_layout="authors")
    with pytest.raises(ValueError, match="reads FETCH's paper state layout, not 'authors'"):
        training.train(config, progress=False)


def test_goalgail_refuses_target_clipping():
    from goalprox_tutorial import training

    config = training.TrainConfig.for_task("maze2d", method="goalgail", goalgail={"clip_targets": True})
    with pytest.raises(ValueError, match="goalgail.clip_targets must be False"):
        config.validate()
