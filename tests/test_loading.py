"""Trained runs load back without retraining (``training.load_trained``), committed checkpoints
are the files SHA256SUMS records, and the notebooks' modes read their environment variables."""

import hashlib
import json

import numpy as np
import pytest
import torch
from helpers import REPO_ROOT, TINY, overriding

from goalprox_tutorial import evaluation, modes, rendering, runs, training
from goalprox_tutorial.experts import distances_from_states
from goalprox_tutorial.training import TrainConfig


@pytest.mark.parametrize("method", ["goalprox", "gaifo-s", "bc"])
def test_a_loaded_run_acts_and_rewards_as_the_trained_one(tmp_path, method):
    config = TrainConfig.for_task(
        "navigation", **overriding(TINY, method=method, total_steps=2 * 8 * 16, discriminator={"encoder": "strided"})
    )
    trained = training.train(config, tmp_path, progress=False)
    loaded = training.load_trained(tmp_path)
    assert loaded.config == trained.config
    assert [row["goal_completion"] for row in loaded.metrics] == [row["goal_completion"] for row in trained.metrics]
    states = torch.as_tensor(training.make_env("navigation", num_envs=16).reset(seed=5)[0])
    with torch.no_grad():
        assert torch.equal(loaded.model.distribution(states).logits, trained.model.distribution(states).logits)
    if method != "bc":
        env = training.make_env("navigation", num_envs=4)
        rollout, _ = training.collect_rollout(env, trained.model, env.reset(seed=3)[0], 8)
        assert torch.equal(loaded.reward_source.rewards(rollout)[0], trained.reward_source.rewards(rollout)[0])


def test_the_committed_goalprox_run_loads_and_evaluates_to_its_recorded_number():
    directory = REPO_ROOT / "data/results/navigation/cov0.25/goalprox/seed0"
    loaded = training.load_trained(directory)
    recorded = json.loads((directory / "final.json").read_text())
    assert loaded.config.method == "goalprox" and loaded.metrics[-1]["env_steps"] == recorded["env_steps"]
    again = evaluation.goal_completion(
        loaded.model, "navigation", loaded.config.env_params(evaluation=True), 200, False, loaded.config.seed
    )
    assert abs(again - recorded["goal_completion"]) <= 0.02, (again, recorded["goal_completion"])


def test_the_first_successful_evaluation_episode_ends_at_its_goal_and_replays():
    loaded = training.load_trained(REPO_ROOT / "data/results/navigation/cov0.25/goalprox/seed0")
    params = loaded.config.env_params(evaluation=True)
    episodes = evaluation.successful_episodes(loaded.model, "navigation", params, tries=20)
    assert 0 < len(episodes) < 20  # the run's deterministic goal completion is 0.515
    for _, states in episodes:
        distances = distances_from_states(states)
        assert distances[-1] == 0 and (distances[:-1] > 0).all()  # the goal state ends it, and only it
    seed, states = episodes[-1]

    def act(obs):
        return loaded.model.act(torch.as_tensor(obs), deterministic=True)[0].numpy()

    _, replayed, success = rendering.episode_frames("navigation", act, seed, **params)
    assert success and np.array_equal(replayed, states)


def test_no_successful_episode_is_an_empty_list():
    class Still:
        def act(self, states, deterministic=False):
            return torch.zeros(len(states), 2), torch.zeros(len(states))

    assert evaluation.successful_episodes(Still(), "maze2d", {"coverage": 1.0, "max_steps": 20}, tries=8) == []


def test_the_committed_checkpoints_are_the_files_sha256sums_records():
    lines = runs.COMMITTED_SUMS.read_text().splitlines()
    assert lines
    for line in lines:
        digest, name = line.split(maxsplit=1)
        path = runs.COMMITTED_SUMS.parent / name.strip()
        assert hashlib.sha256(path.read_bytes()).hexdigest() == digest, path
        assert runs.committed_sha256(path) == digest


def test_a_checkpoint_that_differs_from_sha256sums_is_refused(tmp_path, monkeypatch):
    directory = tmp_path / "run"
    directory.mkdir()
    (directory / "checkpoint.pt").write_bytes(b"not the committed file")
    (directory / "final.json").write_text(
        json.dumps({"task": "navigation"})
    )  # no checkpoint_sha256: checked against SHA256SUMS instead
    sums = tmp_path / "SHA256SUMS"
    sums.write_text(f"{'0' * 64}  run/checkpoint.pt\n")
    monkeypatch.setattr(runs, "COMMITTED_SUMS", sums)
    with pytest.raises(runs.CheckpointError, match="does not match the checkpoint_sha256 in .*SHA256SUMS"):
        runs.load_checkpoint(directory)


@pytest.mark.parametrize(
    "environment, expected",
    [
        ({}, "load"),
        ({"GOALPROX_FAST": "1"}, "fast"),
        ({"GOALPROX_MODE": "full"}, "full"),
        ({"GOALPROX_MODE": "FAST", "GOALPROX_FAST": "1"}, "fast"),
        ({"GOALPROX_MODE": "quick"}, "GOALPROX_MODE must be one of"),
        ({"GOALPROX_MODE": "full", "GOALPROX_FAST": "1"}, "GOALPROX_FAST=1 asks for the fast mode"),
    ],
)
def test_the_notebook_mode_comes_from_the_environment(monkeypatch, environment, expected):
    monkeypatch.delenv("GOALPROX_FAST", raising=False)
    monkeypatch.delenv("GOALPROX_MODE", raising=False)
    for name, value in environment.items():
        monkeypatch.setenv(name, value)
    if expected in modes.MODES:
        assert modes.notebook_mode() == expected
    else:
        with pytest.raises(ValueError, match=expected):
            modes.notebook_mode()


def test_pinned_threads_hold_through_a_run_that_keeps_torchs_setting():
    """``pin_threads`` sets torch's threads; ``torch_threads=0`` keeps them, a number sets them."""
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        assert modes.pin_threads("full") == 2 == torch.get_num_threads()  # as the README's train command
        assert modes.pin_threads("load") == modes.NOTEBOOK_THREADS == torch.get_num_threads() == 1
        run = runs.start_run(TrainConfig.for_task("navigation", torch_threads=0), None, "test", None)
        assert torch.get_num_threads() == 1 and run.started["machine"]["torch_threads"] == 1
        runs.start_run(TrainConfig.for_task("navigation", torch_threads=2), None, "test", None)
        assert torch.get_num_threads() == 2
        with pytest.raises(ValueError, match="mode must be one of"):
            modes.pin_threads("quick")
    finally:
        torch.set_num_threads(before)
