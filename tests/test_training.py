"""Algorithm 1 end to end on tiny budgets: files, determinism, checkpoints, the CLI."""

import csv
import dataclasses
import json
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
import torch
from helpers import TINY as BASE
from helpers import overriding, tiny_config

from goalprox_tutorial.ppo import ActorCritic
from goalprox_tutorial.training import Rollout, TrainConfig, evaluate_states, train

TINY = overriding(BASE, total_steps=2 * 8 * 16)


def tiny(**overrides) -> TrainConfig:
    """The tiny NAVIGATION run with ``overrides`` (sections as dicts, merged over TINY's)."""
    return tiny_config(TINY, **overrides)


def test_evaluate_states_uses_the_true_next_state():
    # 3 steps, 2 envs; states are numbers so we can follow them. Env 1 ends at t=1.
    states = torch.tensor([[0.0, 10.0], [1.0, 11.0], [2.0, 12.0]])[..., None]
    rollout = Rollout(
        states=states,
        actions=torch.zeros(3, 2),
        log_probs=torch.zeros(3, 2),
        terminated=torch.tensor([[False, False], [False, True], [False, False]]),
        truncated=torch.zeros(3, 2, dtype=torch.bool),
        final_states=torch.tensor([[99.0]]),
        final_index=torch.tensor([[1, 1]]),
        last_states=torch.tensor([[3.0], [13.0]]),
        after_goal=torch.zeros(3, 2, dtype=torch.bool),
        success=torch.zeros(3, 2, dtype=torch.bool),
    )
    now, following = evaluate_states(lambda s: s[:, 0], rollout, chunk=2)
    np.testing.assert_array_equal(now, states[..., 0])
    np.testing.assert_array_equal(following, [[1.0, 11.0], [2.0, 99.0], [3.0, 13.0]])


def _rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_same_seed_gives_the_same_run(tmp_path):
    first = train(tiny(), tmp_path / "a", progress=False)
    second = train(tiny(), tmp_path / "b", progress=False)
    strip = lambda rows: [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]  # noqa: E731
    assert strip(_rows(tmp_path / "a" / "metrics.csv")) == strip(_rows(tmp_path / "b" / "metrics.csv"))
    assert len(first.metrics) == 3  # before training and after each of the 2 updates
    other = train(tiny(seed=1), tmp_path / "c", progress=False)
    assert strip(other.metrics) != strip(second.metrics)


def test_checkpoint_round_trip_gives_identical_outputs(tmp_path):
    result = train(tiny(), tmp_path, progress=False)
    checkpoint = torch.load(tmp_path / "checkpoint.pt", weights_only=True)
    model = ActorCritic((19, 19, 4), gym.spaces.Discrete(4), encoder="strided")
    model.load_state_dict(checkpoint["policy"])
    states = torch.as_tensor(np.random.default_rng(0).integers(0, 2, size=(6, 19, 19, 4)), dtype=torch.uint8)
    with torch.no_grad():
        logits = model.distribution(states).logits
        torch.testing.assert_close(logits, result.model.distribution(states).logits, rtol=0, atol=0)
        torch.testing.assert_close(model.value(states), result.model.value(states), rtol=0, atol=0)
    ensemble = result.reward_source.ensemble
    assert checkpoint["reward_source"]["ensemble"].keys() == ensemble.state_dict().keys()


def test_cli_train_writes_results_with_provenance(tmp_path):
    flags = []
    for key, value in TINY.items():  # a section's fields are --<section>-<field>
        named = {f"{key}_{field}": item for field, item in value.items()} if isinstance(value, dict) else {key: value}
        for name, item in named.items():
            flags += [f"--{name.replace('_', '-')}", str(item)]
    out = tmp_path / "run"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "goalprox_tutorial",
            "train",
            "--task",
            "navigation",
            "--method",
            "goalprox",
            "--coverage",
            "0.25",
            "--seed",
            "0",
            *flags,
            "--out",
            str(out),
            "--quiet",
        ],
        check=True,
        capture_output=True,
        text=True,
    )
    rows = _rows(out / "metrics.csv")
    assert {"env_steps", "wall_time_s", "goal_completion", "losses/policy", "proximity/loss"} <= set(rows[-1])
    final = json.loads((out / "final.json").read_text())
    assert final["env_steps"] == 256 and 0.0 <= final["goal_completion"] <= 1.0
    assert {"command", "seed", "commit", "date", "machine", "versions"} <= set(final)
    assert "--seed 0" in final["command"]
    assert json.loads((out / "config.json").read_text())["coverage"] == 0.25


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--task", "chess"], "unknown task"),
        (["--method", "magic"], "unknown method"),
        (["--coverage", "0"], "(0, 1]"),
        (["--coverage", "0.3"], "no demonstration set"),
    ],
)
def test_cli_train_rejects_bad_input_clearly(tmp_path, flags, message):
    done = subprocess.run(
        [sys.executable, "-m", "goalprox_tutorial", "train", *flags, "--out", str(tmp_path)],
        capture_output=True,
        text=True,
    )
    assert done.returncode != 0 and message in done.stderr and "Traceback" not in done.stderr


def test_demos_of_another_coverage_are_refused(tmp_path):
    with pytest.raises(ValueError, match="coverage"):
        train(tiny(coverage=0.5, demos="data/demos/navigation_cov0.25"), progress=False)


def test_state_buffer_keeps_the_most_recent_states():
    from goalprox_tutorial.training import StateBuffer

    buffer = StateBuffer(capacity=5)
    buffer.add(torch.arange(3)[:, None])
    buffer.add(torch.arange(3, 7)[:, None])  # 7 states into 5 slots: 0 and 1 are gone
    assert buffer.size == 5
    assert sorted(buffer.states[:, 0].tolist()) == [2, 3, 4, 5, 6]
    sample = buffer.sample(100, torch.Generator().manual_seed(0))
    assert set(sample[:, 0].tolist()) <= {2, 3, 4, 5, 6}
    buffer.add(torch.arange(10, 20)[:, None])  # more than the capacity at once
    assert sorted(buffer.states[:, 0].tolist()) == [15, 16, 17, 18, 19]


def test_return_normalizer_divides_by_the_std_of_discounted_returns():
    from goalprox_tutorial.training import ReturnNormalizer

    normalizer = ReturnNormalizer(num_envs=2, gamma=0.5)
    rewards = torch.tensor([[1.0, -2.0], [1.0, -2.0], [1.0, -2.0]])
    dones = torch.tensor([[False, False], [True, True], [False, False]])
    out = normalizer(rewards, dones)
    # returns per env: 1, 1.5, then reset -> 1 (and -2, -3, -2); no mean subtraction, sign kept
    returns = np.array([1.0, -2.0, 1.5, -3.0, 1.0, -2.0])
    expected_std = np.sqrt(returns.var() * 6 / (6 + 1e-4) + 1e-8)  # RunningMeanStd starts at count 1e-4
    np.testing.assert_allclose(out.numpy(), rewards.numpy() / expected_std, rtol=1e-3)
    assert (out[:, 0] > 0).all() and (out[:, 1] < 0).all()


def test_results_layout_is_read_back_and_summarised(tmp_path):
    from goalprox_tutorial import experiments

    for seed in (0, 1):
        out = experiments.run_dir("navigation", "cov0.25", "goalprox", seed, root=tmp_path)
        train(tiny(seed=seed, max_steps=8), out, progress=False)
    runs = experiments.finished_runs("navigation", "cov0.25", "goalprox", root=tmp_path)
    assert [run.name for run in runs] == ["seed0", "seed1"]
    assert experiments.read_metrics(runs[0])[-1]["env_steps"] == 256
    (row,) = experiments.summary_rows("navigation", root=tmp_path)
    finals = [experiments.read_final(run)["goal_completion"] for run in runs]
    assert row["seeds"] == [0, 1] and row["goal_completion_mean"] == pytest.approx(np.mean(finals))
    table = experiments.summary_markdown("navigation", root=tmp_path)
    assert "| cov0.25 | goalprox | 0,1 |" in table and "last 100 training episodes" in table
    trains = [experiments.read_final(run)["train_goal_completion"] for run in runs]
    assert row["train_goal_completion_mean"] == pytest.approx(np.mean(trains))
    assert experiments.summary_rows("navigation", root=tmp_path, methods=["goalprox"]) == [row]
    assert "goalprox" not in experiments.summary_markdown("navigation", root=tmp_path, methods=["bc", "gail"])
    # Figure 7's table: a row per coverage, our mean ± std (seeds) beside the paper's reading at 2M
    figure7 = experiments.generalisation_markdown("navigation", root=tmp_path).splitlines()
    assert figure7[0] == "| setting | goalprox | gail | gaifo-s | bc |"
    cov25 = next(line for line in figure7 if line.startswith("| cov0.25 |"))
    paper = experiments.paper_generalisation("navigation")["cov0.25"]
    spread = f"{np.mean(finals):.3f} ± {np.std(finals):.3f} (2)"
    assert cov25.split(" | ")[1:3] == [
        f"{spread} · paper ≈ {paper['goalprox']:.2f}",
        f"- · paper ≈ {paper['gail']:.2f}",
    ]
    assert next(line for line in figure7 if line.startswith("| cov1.0 |")).count("- · paper") == 4
    with pytest.raises(ValueError, match="Figure 7 has panels for .*not 'maze2d'"):
        experiments.generalisation_markdown("maze2d", root=tmp_path)


def test_a_second_stage_starts_from_the_first_stages_policy_and_refuses_another_network(tmp_path):
    from goalprox_tutorial.training import make_learner

    first = TrainConfig.for_task("navigation", **overriding(BASE, method="bfs-oracle", total_steps=2 * 8 * 16))
    trained = train(first, tmp_path / "first", progress=False)
    second = TrainConfig.for_task(
        "navigation", **overriding(BASE, method="bfs-oracle", total_steps=8 * 16, init_policy=str(tmp_path / "first"))
    )
    model = make_learner(second, torch.Generator().manual_seed(second.seed)).model
    for name, tensor in trained.model.state_dict().items():
        assert torch.equal(model.state_dict()[name], tensor), name
    train(second, tmp_path / "second", progress=False)  # and it trains on from there
    other = TrainConfig.for_task(
        "navigation",
        **overriding(BASE, method="bfs-oracle", policy={"encoder": "spatial"}, init_policy=str(tmp_path / "first")),
    )
    with pytest.raises(ValueError, match="init_policy=.* this run needs a navigation policy"):
        make_learner(other, torch.Generator())
    with pytest.raises(FileNotFoundError):
        make_learner(dataclasses.replace(second, init_policy=str(tmp_path / "missing")), torch.Generator())
