"""Demonstrations as Minari datasets (``goalprox_tutorial.minari_format``, ``demos --format minari``): the
round trip keeps states, actions (where present) and metadata exactly; Minari itself reads the dataset and
rebuilds its env; a corrupted or edited dataset is refused; a dataset recorded with ``minari.DataCollector``
from a registered env is read too. Every dataset is local (a temporary directory): nothing is downloaded."""

from __future__ import annotations

import json

import gymnasium as gym
import h5py
import minari
import numpy as np
import pytest
from helpers import DEMOS_ROOT

from goalprox_tutorial import load_demos
from goalprox_tutorial.__main__ import main
from goalprox_tutorial.demos import DemoFileError, Demonstrations
from goalprox_tutorial.minari_format import PACKAGE_KEY, default_dataset_id, is_minari_dataset, save_minari


def assert_same_demos(loaded: Demonstrations, original: Demonstrations) -> None:
    assert len(loaded) == len(original)
    for a, b in zip(loaded.observations, original.observations):
        assert a.dtype == b.dtype and np.array_equal(a, b)
    if original.actions is None:
        assert loaded.actions is None
    else:
        for a, b in zip(loaded.actions, original.actions):
            assert np.array_equal(a, b)
    # the same arrays give the same hash as the .npz set's; task, params, expert and command carry over
    for key in ("task", "params", "seed", "expert", "command", "sha256", "state_layout"):
        assert loaded.metadata.get(key) == original.metadata.get(key), key


@pytest.mark.parametrize("name", ["navigation_cov0.25", "maze2d_cov0.5"])
def test_a_committed_set_round_trips_through_minari(tmp_path, monkeypatch, name):
    original = load_demos(DEMOS_ROOT / name)
    dataset_id = default_dataset_id(original.metadata)
    out = save_minari(original, tmp_path / dataset_id)  # where minari.load_dataset looks under MINARI_DATASETS_PATH
    assert is_minari_dataset(out) and not is_minari_dataset(DEMOS_ROOT / name)
    loaded = load_demos(out, task=original.task)
    assert_same_demos(loaded, original)
    assert loaded.metadata["has_actions"] and "metadata_sha256" in loaded.metadata

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    dataset = minari.load_dataset(dataset_id)  # Minari's own reader, local
    assert dataset.total_episodes == len(original) and dataset.total_steps == original.num_transitions
    episode = dataset[3]
    assert np.array_equal(episode.observations, original.observations[3])
    assert episode.terminations[-1] and not episode.terminations[:-1].any() and not episode.truncations.any()
    assert np.array_equal(episode.actions, original.actions[3])
    env = dataset.recover_environment()  # the registered env with the set's parameters
    assert env.spec.id.startswith("goalprox_tutorial/") and env.unwrapped.params == original.metadata["params"]
    evaluation = dataset.recover_environment(eval_env=True).unwrapped.params
    assert evaluation["coverage"] == 1.0 and not evaluation.get("terminate_on_success", False)


def test_an_observation_only_set_round_trips_without_actions(tmp_path):
    original = load_demos(DEMOS_ROOT / "navigation_cov0.5").without_actions()
    original = Demonstrations(original.observations[:20], None, original.metadata)
    loaded = load_demos(save_minari(original, tmp_path / "lfo"))
    assert loaded.actions is None and not loaded.metadata["has_actions"]
    for a, b in zip(loaded.observations, original.observations):
        assert np.array_equal(a, b)


def test_the_cli_writes_a_minari_dataset_and_refuses_to_overwrite_it(tmp_path, capsys):
    out = tmp_path / "nav"
    flags = ["demos", "--task", "navigation", "--coverage", "0.25", "--num-demos", "6", "--format", "minari"]
    main([*flags, "--out", str(out)])
    assert (out / "data" / "main_data.hdf5").is_file() and "wrote 6 demonstrations" in capsys.readouterr().out
    demos = load_demos(out, task="navigation")
    assert len(demos) == 6 and demos.metadata["params"]["coverage"] == 0.25
    with pytest.raises(SystemExit, match="never overwritten"):  # the CLI's one-line error, before collecting
        main([*flags, "--out", str(out)])
    with pytest.raises(DemoFileError, match="expected 'maze2d'"):
        load_demos(out, task="maze2d")


def test_a_changed_state_or_edited_metadata_is_refused(tmp_path):
    original = load_demos(DEMOS_ROOT / "navigation_cov0.25")
    original = Demonstrations(original.observations[:10], original.actions[:10], original.metadata)
    out = save_minari(original, tmp_path / "set")
    with h5py.File(out / "data" / "main_data.hdf5", "a") as file:
        states = file["episode_2/observations"]
        changed = states[()]
        changed[0, 0, 0] = changed[0, 0, 0][::-1]  # a wall cell becomes an "empty" one
        states[...] = changed
    with pytest.raises(DemoFileError, match="sha256"):
        load_demos(out)

    out = save_minari(original, tmp_path / "edited")
    metadata_file = out / "data" / "metadata.json"
    raw = json.loads(metadata_file.read_text())
    package = json.loads(raw[PACKAGE_KEY])
    package["params"]["coverage"] = 1.0  # claims another coverage than the set was collected at
    raw[PACKAGE_KEY] = json.dumps(package)
    metadata_file.write_text(json.dumps(raw))
    with pytest.raises(DemoFileError, match="metadata_sha256"):
        load_demos(out)


def test_a_dataset_recorded_elsewhere_from_a_registered_env_is_read(tmp_path, monkeypatch):
    """Episodes played in ``gymnasium.make("goalprox_tutorial/Navigation-v0", ...)`` and written with Minari's
    own ``create_dataset_from_buffers``: task and parameters come from the env spec, actions are kept."""
    from minari.data_collector import EpisodeBuffer

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    env = gym.make("goalprox_tutorial/Navigation-v0", coverage=0.5, max_steps=10)
    rng, episodes = np.random.default_rng(0), []
    for i in range(3):  # random episodes of 10 steps (or fewer, if the goal is reached)
        obs, _ = env.reset(seed=3 + i)
        states, actions, rewards, terminations, truncations = [obs], [], [], [], []
        terminated = truncated = False
        while not (terminated or truncated):
            action = int(rng.integers(4))
            obs, reward, terminated, truncated, _ = env.step(action)
            states.append(obs)
            actions.append(action)
            rewards.append(reward)
            terminations.append(terminated)
            truncations.append(truncated)
        episodes.append(
            EpisodeBuffer(
                id=i,
                observations=np.stack(states),
                actions=np.array(actions),
                rewards=np.array(rewards),
                terminations=np.array(terminations),
                truncations=np.array(truncations),
            )  # fmt: skip
        )
    minari.create_dataset_from_buffers(
        "goalprox_tutorial/navigation/random-v0", episodes, env=env, algorithm_name="random", author="tests",
        author_email="-", code_permalink="-", description="random actions", eval_env=env.spec,
    )  # fmt: skip
    demos = load_demos(tmp_path / "goalprox_tutorial" / "navigation" / "random-v0", task="navigation")
    assert len(demos) == 3 and demos.metadata["params"]["coverage"] == 0.5 and demos.metadata["source"] == "minari"
    assert demos.lengths.tolist() == [len(e.rewards) for e in episodes]
    for loaded, episode in zip(demos.actions, episodes):
        assert np.array_equal(loaded, episode.actions)
