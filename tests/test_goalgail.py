"""GoalGAIL's pieces: hindsight goals on each task's states, the episode replay's future steps,
the behaviour policy, and a run through the CLI."""

import csv
import subprocess
import sys

import numpy as np
import pytest
import torch
from helpers import REPO_ROOT

from goalprox_tutorial.baselines.her import DeterministicActor, EpisodeReplay, Explorer, reached, relabel
from goalprox_tutorial.experts import fetch_push_expert_actions
from goalprox_tutorial.tasks import make_env


def test_maze2d_goals_are_the_ball_positions():
    states = torch.tensor([[1.0, 2.0, 0.1, 0.1, 5.0, 5.0]])
    future = torch.tensor([[1.3, 2.2, 0.0, 0.0, 5.0, 5.0]])
    relabelled = relabel("maze2d", states, future)
    assert relabelled[0, 4:6].tolist() == pytest.approx([1.3, 2.2]) and torch.equal(relabelled[0, :4], states[0, :4])
    assert reached("maze2d", relabelled).item() == 1.0 and reached("maze2d", states).item() == 0.0  # 0.36 < 0.5


def test_fetch_goals_become_the_future_block_position():
    env = make_env("fetch_push", num_envs=4, noise=1.0)
    obs, _ = env.reset(seed=3)
    states, blocks, ended = [obs], [env.object_pos.copy()], np.zeros(4, dtype=bool)
    for _ in range(25):
        obs, _, terminated, truncated, _ = env.step(fetch_push_expert_actions(obs))
        ended |= terminated | truncated
        states.append(obs)
        blocks.append(env.object_pos.copy())
    same = ~ended  # copies still in their first episode at step 25 (the block has moved by then)
    assert same.any() and not np.allclose(blocks[25][same], blocks[5][same])
    now, later = torch.as_tensor(states[5][same]), torch.as_tensor(states[25][same])
    relabelled = relabel("fetch_push", now, later)
    expected = blocks[25][same] - blocks[5][same]  # the goal is the future block, seen from the block now
    np.testing.assert_allclose(relabelled[:, 0:3].numpy(), expected, atol=1e-5)
    assert torch.equal(relabelled[:, 3:], now[:, 3:])
    assert reached("fetch_push", relabel("fetch_push", later, later)).tolist() == [1.0] * int(same.sum())


def test_the_replay_draws_future_steps_of_the_same_episode_only():
    replay = EpisodeReplay(capacity=10, state_dim=6, action_dim=2)
    for episode, length in enumerate((4, 3, 5)):  # 12 steps into 10: the first episode's first two are evicted
        states = torch.zeros(length, 6)
        states[:, 0] = episode * 100 + torch.arange(length)  # x encodes (episode, step)
        replay.add_episode(states, torch.zeros(length, 2), states + 1, torch.zeros(length, dtype=torch.bool))
    assert len(replay) == 10 and replay.count == 12
    index = torch.arange(replay.count - len(replay), replay.count).repeat(50)
    batch = replay.sample(index, "maze2d", 1.0, torch.Generator().manual_seed(0))
    now, goal = batch["states"][:, 0], batch["states"][:, 4]  # maze2d: the goal x is the future next state's x
    assert ((goal // 100) == (now // 100)).all() and (goal >= now + 1).all()
    assert set(goal[now == 204].tolist()) == {205.0} and set(goal[now == 200].tolist()) == {
        201.0,
        202.0,
        203.0,
        204.0,
        205.0,
    }
    assert replay.recent(1).tolist() == [7, 8, 9, 10, 11] and replay.recent(9).tolist() == list(range(2, 12))


def test_the_explorer_is_random_first_then_noisy_around_the_actor():
    torch.manual_seed(0)
    actor = DeterministicActor(6, 2)
    explorer = Explorer(actor, random_steps=100, random_probability=0.0, noise=0.0)
    states = torch.randn(100, 6)
    first, _ = explorer.act(states)  # 100 uniform actions
    assert not torch.allclose(first, actor(states)) and first.abs().max() <= 1
    then, _ = explorer.act(states)  # no noise, no random actions: the actor's own
    assert torch.allclose(then, actor(states))


@pytest.mark.parametrize("task", ["maze2d", pytest.param("fetch_push", marks=pytest.mark.slow)])
def test_cli_trains_goalgail(tmp_path, task):
    knob = ["--coverage", "0.5"] if task == "maze2d" else ["--noise", "1.75"]
    flags = ["--total-steps", "4096", "--num-envs", "8", "--num-steps", "16", "--eval-interval", "8"]
    done = subprocess.run(
        [sys.executable, "-m", "goalprox_tutorial", "train", "--task", task, "--method", "goalgail", *knob, *flags]
        + ["--max-steps", "64", "--goalgail-random-steps", "512", "--eval-episodes", "8", "--torch-threads", "1"]
        + ["--out", str(tmp_path), "--quiet"],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    rows = list(csv.DictReader(open(tmp_path / "metrics.csv")))
    assert [int(float(r["env_steps"])) for r in rows] == [0, 1024, 2048, 3072, 4096]
    assert {"losses/critic", "discriminator/expert_accuracy"} <= set(rows[-1]) and rows[-1]["losses/critic"] != ""
    checkpoint = torch.load(tmp_path / "checkpoint.pt", weights_only=True)
    assert {"policy", "critic", "discriminator"} <= set(checkpoint)


def test_goalgail_refuses_navigation():
    done = subprocess.run(
        [sys.executable, "-m", "goalprox_tutorial", "train", "--method", "goalgail", "--out", "-", "--quiet"],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert (
        done.returncode != 0
        and "goalgail needs a goal-conditioned task" in done.stderr
        and "Traceback" not in done.stderr
    )
