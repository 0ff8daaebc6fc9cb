"""``onefile/goalprox_navigation.py``, the whole method in one file, against the package: its defaults are
the package's NAVIGATION defaults, it imports none of the package's training code, and its first
updates give the package's numbers exactly (``training.train``, same seed and settings): every logged
loss (PPO's policy, value and entropy losses, approximate KL, clip fraction, explained variance; Eq. 1's
pretraining loss; Eq. 2's online loss and predictions), the rewards (Eq. 5's raw mean, proximity mean
and uncertainty), the training episodes and every evaluation's goal completion, compared with ``==``.

The equality needs the package's order of random draws (global generator: policy init, ensemble init,
the policy's actions; ``torch.Generator``: pretraining order, PPO's minibatches, Eq. 2's expert then agent
draws) and its order of floating-point sums: the ensemble's grouped convolutions and batched linear
layers, rewards scored in the same chunks of 256 states, V of the last and final states in the same
batches, PPO's microbatches of 256, and the entropy taken before log pi (autograd sums the actor's
gradient in the order the graph was built; log pi first moved the losses in their 7th significant digit).
"""

import ast
import csv
import dataclasses
import importlib.util
import math
import sys

import pytest
from helpers import REPO_ROOT

from goalprox_tutorial import load_demos
from goalprox_tutorial.demos import Demonstrations, save_demos
from goalprox_tutorial.training import TrainConfig, train

SCRIPT = REPO_ROOT / "onefile" / "goalprox_navigation.py"
# Settings fields -> the package's: the run's own, then ppo's and proximity's (field, or field under another name)
PPO_FIELDS = ("learning_rate", "anneal_lr", "epochs", "minibatches", "gamma", "gae_lambda", "clip_coef")
PPO_FIELDS += ("value_coef", "entropy_coef", "max_grad_norm")
PROXIMITY_FIELDS = {"proximity_lr": "lr", "proximity_batch": "batch_size", "ensemble_size": "ensemble_size"}
PROXIMITY_FIELDS |= {name: name for name in ("pretrain_epochs", "online_samples", "agent_buffer_size", "delta")}
PROXIMITY_FIELDS["uncertainty_coef"] = "uncertainty_coef"
NOT_PACKAGE = ("out",)  # the script's own


def onefile():
    spec = importlib.util.spec_from_file_location("goalprox_navigation", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules["goalprox_navigation"] = module
    spec.loader.exec_module(module)
    return module


def package_config(settings) -> TrainConfig:
    """The package's ``TrainConfig`` of the script's ``Settings``."""
    values = dataclasses.asdict(settings)
    ppo = {name: values.pop(name) for name in PPO_FIELDS}
    proximity = {theirs: values.pop(mine) for mine, theirs in PROXIMITY_FIELDS.items()}
    for name in NOT_PACKAGE:
        values.pop(name)
    return TrainConfig.for_task("navigation", **values, ppo=ppo, proximity=proximity)


def assert_same_rows(mine: list[dict], package: list[dict]) -> None:
    """The same rows, keys in the same order, every value equal (not close); wall-clock time aside."""
    assert len(mine) == len(package)
    for row, expected in zip(mine, package):
        assert list(row) == list(expected)
        for key, value in expected.items():
            if key == "wall_time_s":
                continue
            both_nan = isinstance(value, float) and math.isnan(value) and math.isnan(row[key])
            assert row[key] == value or both_nan, f"env_steps {expected['env_steps']}, {key}: {row[key]} != {value}"


@pytest.fixture(scope="module")
def few_demos(tmp_path_factory):
    """The first 25 of NAVIGATION's 25%-coverage demonstrations (a tenth of them: pretraining in a second)."""
    demos = load_demos(REPO_ROOT / "data" / "demos" / "navigation_cov0.25", task="navigation")
    subset = Demonstrations(demos.observations[:25], demos.actions[:25], demos.metadata)
    return str(save_demos(subset, tmp_path_factory.mktemp("demos") / "navigation_cov0.25_first25"))


def test_its_defaults_are_the_package_s_navigation_defaults():
    """Every setting the script has is the package's default, and every one it leaves out (ablations,
    encoders, normalisation, protocols) is at the package's default, the only value it implements."""
    assert package_config(onefile().Settings()) == TrainConfig()


def test_it_imports_no_training_code_of_the_package():
    tree = ast.parse(SCRIPT.read_text())
    imported = {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    imported |= {alias.name for node in ast.walk(tree) if isinstance(node, ast.Import) for alias in node.names}
    ours = {name for name in imported if name.split(".")[0] == "goalprox_tutorial"}
    assert ours == {"goalprox_tutorial", "goalprox_tutorial.evaluation"}  # make_env, load_demos; goal_completion
    assert len(SCRIPT.read_text().splitlines()) <= 450  # one sitting


def test_its_first_updates_give_the_package_s_numbers_exactly(few_demos):
    """3 updates of 8 envs x 16 steps, 10-step episodes (so episodes end inside a rollout, through the
    true final states), 2 Adam steps of Eq. 2 per update, an evaluation after pretraining and after
    every update. Seed 4: some episodes reach the goal (terminated: no bootstrap), others time out."""
    script = onefile()
    settings = script.Settings(
        seed=4,
        demos=few_demos,
        total_steps=3 * 8 * 16,
        num_envs=8,
        num_steps=16,
        max_steps=10,
        eval_interval=1,
        eval_episodes=8,
        torch_threads=1,
        pretrain_epochs=2,
        online_samples=64,
    )
    package = train(package_config(settings), progress=False).metrics
    mine = script.train(settings, log=None)
    assert_same_rows(mine, package)
    assert "proximity/pretrain_loss" in mine[0] and "losses/policy" in mine[-1] and "proximity/loss" in mine[-1]
    assert all(row["train/episodes"] >= 8 for row in mine[1:])  # every copy's episode ended in every rollout
    assert any(row["train/success_rate"] > 0 for row in mine[1:])  # and some at the goal


@pytest.mark.slow  # pytest -m 'not slow' skips it (CI runs it); the quick test above checks the same code
def test_larger_updates_give_the_package_s_numbers_exactly():
    """The committed 250 demonstrations, 2 updates of 16 envs x 80 steps: PPO minibatches of 320 states,
    each gradient summed over microbatches of 256 and 64 as the package's; 50-step episodes."""
    script = onefile()
    settings = script.Settings(
        total_steps=2 * 16 * 80, num_envs=16, num_steps=80, eval_interval=1, eval_episodes=16, torch_threads=1
    )
    settings = dataclasses.replace(settings, pretrain_epochs=1, online_samples=128)
    package = train(package_config(settings), progress=False).metrics
    assert_same_rows(script.train(settings, log=None), package)


def test_the_command_line_trains_and_writes_metrics_csv(few_demos, tmp_path, capsys):
    script = onefile()
    flags = ["--demos", few_demos, "--out", str(tmp_path), "--total-steps", "256", "--num-envs", "8"]
    flags += ["--num-steps", "16", "--eval-episodes", "4", "--pretrain-epochs", "1", "--no-anneal-lr"]
    settings = script.parse_settings(flags)
    assert (settings.total_steps, settings.anneal_lr, settings.delta) == (256, False, script.Settings().delta)
    rows = script.train(settings)
    with open(tmp_path / "metrics.csv", newline="") as file:
        written = list(csv.DictReader(file))
    assert [int(row["env_steps"]) for row in written] == [0, 256] == [row["env_steps"] for row in rows]
    assert float(written[-1]["losses/value"]) == pytest.approx(rows[-1]["losses/value"])
    assert "goal completion" in capsys.readouterr().out
