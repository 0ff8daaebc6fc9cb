"""An interrupted run resumes where it stopped, to the same numbers as one never stopped
(resume.py): NAVIGATION goalprox and GAIfO-s, MAZE2D GAIfO-s (D on the policy's normalised
states), FETCH PUSH goalprox (MuJoCo); a resume file of another config or commit, or a broken one,
starts the run over."""

from __future__ import annotations

import json

import pytest
import torch
from helpers import TINY, tiny_config

from goalprox_tutorial import resume, training
from goalprox_tutorial.experiments import read_metrics


class Interrupted(Exception):
    pass


def interrupt_at(steps: int):
    def on_evaluation(row: dict[str, float]) -> None:
        if row["env_steps"] == steps:
            raise Interrupted

    return on_evaluation


def same_run(a, b) -> None:
    """The same metrics (apart from wall time) and the same final policy and reward source."""
    rows_a, rows_b = read_metrics(a), read_metrics(b)
    assert len(rows_a) == len(rows_b)
    for row_a, row_b in zip(rows_a, rows_b):
        assert {k: v for k, v in row_a.items() if k != "wall_time_s"} == {
            k: v for k, v in row_b.items() if k != "wall_time_s"
        }
    checkpoint_a = torch.load(a / "checkpoint.pt", weights_only=True)
    checkpoint_b = torch.load(b / "checkpoint.pt", weights_only=True)
    for part in ("policy", "reward_source"):
        flat_a, flat_b = (
            torch.utils._pytree.tree_flatten(checkpoint_a[part])[0],
            torch.utils._pytree.tree_flatten(checkpoint_b[part])[0],
        )
        assert all(torch.equal(x, y) for x, y in zip(flat_a, flat_b))


def fetch_config():
    small = {"num_envs": 4, "num_steps": 50, "eval_interval": 1, "eval_episodes": 4, "torch_threads": 1}
    return training.TrainConfig.for_task(
        "fetch_push", total_steps=800, proximity={"pretrain_epochs": 1, "online_samples": 64, "batch_size": 32}, **small
    )


def maze2d_gaifo_config():
    """GAIfO-s on MAZE2D: D reads the policy's normalised states, whose statistics the policy's state holds."""
    small = {"num_envs": 4, "num_steps": 16, "eval_interval": 1, "eval_episodes": 4, "torch_threads": 1}
    return training.TrainConfig.for_task(
        "maze2d", method="gaifo-s", total_steps=4 * 16 * 4, seed=2, discriminator={"batch_size": 16}, **small
    )


@pytest.mark.parametrize(
    "config",
    [
        tiny_config(TINY, total_steps=8 * 16 * 6, eval_interval=2, seed=1),
        tiny_config(TINY, method="gaifo-s", total_steps=8 * 16 * 4, seed=2),
        maze2d_gaifo_config(),
        pytest.param(fetch_config(), marks=pytest.mark.slow),
    ],
    ids=["goalprox", "gaifo-s", "maze2d-gaifo-s-policy-inputs", "fetch_push"],
)
def test_an_interrupted_run_resumes_to_the_numbers_of_an_uninterrupted_one(tmp_path, config):
    steps = config.num_envs * config.num_steps
    training.train(config, tmp_path / "straight", progress=False)
    with pytest.raises(Interrupted):  # stopped in the evaluation after update 3 (4): resume.pt is of the one before
        training.train(config, tmp_path / "resumed", progress=False, on_evaluation=interrupt_at(4 * steps))
    assert (tmp_path / "resumed" / resume.RESUME_FILE).is_file() and not (tmp_path / "resumed" / "final.json").exists()
    training.train(config, tmp_path / "resumed", progress=False)
    same_run(tmp_path / "straight", tmp_path / "resumed")
    final = json.loads((tmp_path / "resumed" / "final.json").read_text())
    assert [r["env_steps"] for r in final["restarts"]] == [2 * steps if config.eval_interval == 2 else 3 * steps]
    assert not (tmp_path / "resumed" / resume.RESUME_FILE).exists()  # gone once the run is finished
    assert "restarts" not in json.loads((tmp_path / "straight" / "final.json").read_text())


@pytest.mark.parametrize("spoil", ["config", "broken"])
def test_a_resume_file_of_another_config_or_a_broken_one_starts_the_run_over(tmp_path, spoil):
    config = tiny_config(TINY, total_steps=8 * 16 * 3, seed=1)
    with pytest.raises(Interrupted):
        training.train(config, tmp_path / "run", progress=False, on_evaluation=interrupt_at(8 * 16 * 2))
    if spoil == "config":  # the same directory, now for another seed
        config = tiny_config(TINY, total_steps=8 * 16 * 3, seed=4)
    else:
        path = tmp_path / "run" / resume.RESUME_FILE
        path.write_bytes(path.read_bytes()[:100])
    training.train(config, tmp_path / "run", progress=False)
    training.train(config, tmp_path / "fresh", progress=False)
    same_run(tmp_path / "run", tmp_path / "fresh")
    assert "restarts" not in json.loads((tmp_path / "run" / "final.json").read_text())


def test_capture_and_rebuild_keep_shared_objects_shared():
    generator = torch.Generator().manual_seed(3)
    first = training.ReturnNormalizer(2, 0.99)
    state = resume.capture({"a": first, "b": first, "g": generator, "d": __import__("collections").deque([1, 2], 5)})
    assert state["dict"]["b"] == {resume._SEEN: True}
    first.returns += 1.0
    generator.manual_seed(9)
    restored = resume.rebuilt(state, {"a": first, "b": first, "g": generator, "d": None})
    assert restored["a"] is restored["b"] is first and torch.equal(first.returns, torch.zeros(2, dtype=torch.float64))
    assert torch.equal(generator.get_state(), torch.Generator().manual_seed(3).get_state())
    assert list(restored["d"]) == [1, 2] and restored["d"].maxlen == 5


@pytest.mark.parametrize("method", ["goalgail", "ddpg-her", "sqil", "sqil-discrete"])
def test_goalgail_ddpg_her_and_sqil_resume_too(tmp_path, method):
    small = {
        "num_envs": 4,
        "num_steps": 50,
        "eval_interval": 2,
        "eval_episodes": 4,
        "torch_threads": 1,
        "max_steps": 50,
    }
    own = {
        "goalgail": {"goalgail": {"random_steps": 200, "batch_size": 16, "discriminator_batch": 16}},
        "ddpg-her": {"her": {"batch_size": 16, "policy_updates_per_step": 0.25}},
        "sqil": {"sqil": {"batch_size": 16}},
    }
    if method == "sqil-discrete":  # NAVIGATION's SQIL, a soft Q-network
        config = tiny_config(TINY, method="sqil", total_steps=8 * 16 * 6, eval_interval=1, sqil={"batch_size": 16})
    else:
        config = training.TrainConfig.for_task("maze2d", method=method, total_steps=2000, **small, **own[method])
    every = config.eval_interval * config.num_envs * config.num_steps
    training.train(config, tmp_path / "straight", progress=False)
    with pytest.raises(Interrupted):
        training.train(config, tmp_path / "resumed", progress=False, on_evaluation=interrupt_at(2 * every))
    training.train(config, tmp_path / "resumed", progress=False)
    rows_a, rows_b = read_metrics(tmp_path / "straight"), read_metrics(tmp_path / "resumed")
    assert [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows_a] == [
        {k: v for k, v in r.items() if k != "wall_time_s"} for r in rows_b
    ]
    policy_a = torch.load(tmp_path / "straight" / "checkpoint.pt", weights_only=True)["policy"]
    policy_b = torch.load(tmp_path / "resumed" / "checkpoint.pt", weights_only=True)["policy"]
    assert all(torch.equal(policy_a[k], policy_b[k]) for k in policy_a)
    final = json.loads((tmp_path / "resumed" / "final.json").read_text())
    assert [r["env_steps"] for r in final["restarts"]] == [every]
