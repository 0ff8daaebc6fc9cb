"""Every training input is checked before anything runs: one line naming the field and what it may be."""

import dataclasses
import errno
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import STRIDED_FLAGS

from goalprox_tutorial import __main__ as cli
from goalprox_tutorial.config import TrainConfig
from goalprox_tutorial.experiments import config_from_json
from goalprox_tutorial.proximity import proximity_labels
from goalprox_tutorial.tasks import TASKS

ROOT = Path(__file__).resolve().parents[1]
TINY_FLAGS = [
    "--num-envs",
    "8",
    "--num-steps",
    "16",
    "--eval-episodes",
    "4",
    *STRIDED_FLAGS,
    "--proximity-pretrain-epochs",
    "1",
    "--torch-threads",
    "1",
    "--total-steps",
    "128",
]

BAD_CONFIGS = [
    # (task, TrainConfig.for_task overrides: run fields by name, sections as dicts, fragment of the message)
    ("navigation", {"num_envs": 0}, "num_envs must be an integer >= 1, got 0"),
    ("navigation", {"num_steps": -3}, "num_steps must be an integer >= 1"),
    ("navigation", {"num_envs": 2.5}, "num_envs must be an integer >= 1, got 2.5"),
    ("navigation", {"num_envs": True}, "num_envs must be an integer"),
    ("navigation", {"proximity": {"ensemble_size": 0}}, "proximity.ensemble_size must be an integer >= 1"),
    ("navigation", {"proximity": {"batch_size": 0}}, "proximity.batch_size must be an integer >= 1"),
    ("navigation", {"proximity": {"online_samples": 0}}, "proximity.online_samples must be an integer >= 1"),
    ("navigation", {"proximity": {"agent_buffer_size": -1}}, "proximity.agent_buffer_size must be an integer >= 1"),
    ("navigation", {"discriminator": {"batch_size": 0}}, "discriminator.batch_size must be an integer >= 1"),
    ("navigation", {"bc": {"batch_size": 0}}, "bc.batch_size must be an integer >= 1"),
    ("navigation", {"bc": {"patience": 0}}, "bc.patience must be an integer >= 1"),
    ("navigation", {"bc": {"max_epochs": 0}}, "bc.max_epochs must be an integer >= 1"),
    ("navigation", {"bco": {"pre_steps": 0}}, "bco.pre_steps must be an integer >= 1"),
    ("navigation", {"bco": {"inverse_batch_size": 0}}, "bco.inverse_batch_size must be an integer >= 1"),
    ("navigation", {"sqil": {"batch_size": 0}}, "sqil.batch_size must be an integer >= 1"),
    ("navigation", {"sqil": {"buffer_size": 0}}, "sqil.buffer_size must be an integer >= 1"),
    ("navigation", {"eval_interval": 0}, "eval_interval must be an integer >= 1"),
    ("navigation", {"eval_episodes": 0}, "eval_episodes must be an integer >= 1"),
    ("navigation", {"max_steps": 0}, "max_steps must be an integer >= 1"),
    ("navigation", {"total_steps": 100}, "less than one rollout"),
    ("navigation", {"proximity": {"pretrain_epochs": -1}}, "proximity.pretrain_epochs must be an integer >= 0"),
    ("navigation", {"lr_schedule_steps": -5}, "lr_schedule_steps must be an integer >= 0, got -5"),
    ("navigation", {"eval_max_steps": -1}, "eval_max_steps must be an integer >= 0"),
    ("navigation", {"torch_threads": -1}, "torch_threads must be an integer >= 0"),
    ("navigation", {"seed": -1}, "seed must be an integer in [0, 214748)"),
    ("navigation", {"seed": 2**31 // 10_000}, "seed must be an integer in [0, 214748)"),
    ("navigation", {"coverage": 0.0}, "coverage must be in (0, 1]"),
    ("navigation", {"coverage": math.nan}, "coverage must be a finite number in (0, 1], got nan"),
    ("navigation", {"noise": 1.75}, "navigation has no noise knob (its knob is coverage); got noise=1.75"),
    ("maze2d", {"noise": 2.0}, "maze2d has no noise knob"),
    ("fetch_push", {"coverage": 0.5}, "fetch_push has no coverage knob (its knob is noise); got coverage=0.5"),
    ("fetch_pick", {"noise": 0.0}, "noise must be a positive factor (the paper: (1.0, 1.25, 1.75, 2.0)), got 0.0"),
    ("ant_reach", {"noise": -0.01}, "noise must be >= 0, got -0.01"),
    ("fetch_pick", {"noise": math.inf}, "noise must be a finite number >= 0, got inf"),
    ("navigation", {"proximity": {"delta": 0.0}}, "proximity.delta must be in (0, 1]"),
    ("navigation", {"proximity": {"delta": 1.5}}, "proximity.delta must be in (0, 1], got 1.5"),
    ("navigation", {"proximity": {"uncertainty_coef": -0.1}}, "proximity.uncertainty_coef must be >= 0"),
    ("navigation", {"proximity": {"lr": 0.0}}, "proximity.lr must be > 0"),
    ("navigation", {"proximity": {"lr": math.inf}}, "proximity.lr must be a finite number > 0, got inf"),
    ("navigation", {"discriminator": {"lr": -1e-4}}, "discriminator.lr must be > 0"),
    ("navigation", {"bc": {"lr": math.nan}}, "bc.lr must be a finite number > 0, got nan"),
    ("navigation", {"bco": {"inverse_lr": 0.0}}, "bco.inverse_lr must be > 0"),
    ("navigation", {"sqil": {"lr": -1.0}}, "sqil.lr must be > 0"),
    ("navigation", {"bc": {"validation_fraction": 1.0}}, "bc.validation_fraction must be in (0, 1)"),
    ("navigation", {"bc": {"validation_fraction": 0.0}}, "bc.validation_fraction must be in (0, 1)"),
    ("navigation", {"bco": {"alpha": 1.5}}, "bco.alpha must be in [0, 1]"),
    ("navigation", {"bco": {"alpha": -0.1}}, "bco.alpha must be in [0, 1]"),
    ("navigation", {"sqil": {"temperature": 0.0}}, "sqil.temperature must be > 0"),
    ("navigation", {"sqil": {"target_tau": 0.0}}, "sqil.target_tau must be in (0, 1]"),
    ("navigation", {"sqil": {"target_tau": 2.0}}, "sqil.target_tau must be in (0, 1]"),
    ("navigation", {"proximity": {"label_kind": "cosine"}}, "unknown proximity.label_kind 'cosine'"),
    ("navigation", {"policy": {"encoder": "resnet"}}, "unknown policy.encoder 'resnet'"),
    # each network has its own encoder setting
    ("navigation", {"proximity": {"encoder": "resnet"}}, "unknown proximity.encoder 'resnet'"),
    ("navigation", {"discriminator": {"encoder": "resnet"}}, "unknown discriminator.encoder 'resnet'"),
    ("navigation", {"bco": {"inverse_encoder": "resnet"}}, "unknown bco.inverse_encoder 'resnet'"),
    ("navigation", {"policy": {"heads": "big"}}, "unknown policy.heads 'big'"),
    ("navigation", {"proximity": {"head": "big"}}, "unknown proximity.head 'big'"),
    ("navigation", {"method": "magic"}, "unknown method 'magic'"),
    ("navigation", {"precision": "fp16"}, "unknown precision 'fp16'; expected one of ['fp32', 'bf16']"),
    ("navigation", {"proximity": {"agent_data": "all"}}, "unknown proximity.agent_data 'all'"),
    ("navigation", {"policy": {"normalize_obs": "yes"}}, "policy.normalize_obs must be True or False"),
    ("navigation", {"ppo": {"learning_rate": 0.0}}, "ppo.learning_rate must be > 0"),
    ("navigation", {"ppo": {"learning_rate": math.nan}}, "ppo.learning_rate must be a finite number > 0, got nan"),
    ("navigation", {"ppo": {"gamma": 2.0}}, "ppo.gamma must be in (0, 1], got 2.0"),
    ("navigation", {"ppo": {"gamma": 0.0}}, "ppo.gamma must be in (0, 1]"),
    ("navigation", {"ppo": {"gae_lambda": 1.01}}, "ppo.gae_lambda must be in (0, 1]"),
    ("navigation", {"ppo": {"clip_coef": 0.0}}, "ppo.clip_coef must be > 0"),
    ("navigation", {"ppo": {"value_coef": -0.5}}, "ppo.value_coef must be >= 0"),
    ("navigation", {"ppo": {"entropy_coef": -0.01}}, "ppo.entropy_coef must be >= 0"),
    ("navigation", {"ppo": {"entropy_coef": math.inf}}, "ppo.entropy_coef must be a finite number >= 0, got inf"),
    ("navigation", {"ppo": {"max_grad_norm": 0.0}}, "ppo.max_grad_norm must be > 0"),
    ("navigation", {"ppo": {"epochs": 0}}, "ppo.epochs must be an integer >= 1"),
    ("navigation", {"ppo": {"minibatches": 0}}, "ppo.minibatches must be an integer >= 1"),
    (
        "navigation",
        {"num_envs": 2, "num_steps": 2, "total_steps": 4, "ppo": {"minibatches": 8}},
        "ppo.minibatches must be in [1, num_envs x num_steps = 4], got 8",
    ),
    ("navigation", {"ppo": {"advantage_scope": "all"}}, "unknown ppo.advantage_scope 'all'"),
    ("navigation", {"ppo": {"anneal_lr": 1}}, "ppo.anneal_lr must be True or False"),
]


def _case_id(task: str, overrides: dict) -> str:
    """``task-field`` for the first override, ``task-section.field`` for a section's."""
    name, value = next(iter(overrides.items()))
    return f"{task}-{name}.{next(iter(value))}" if isinstance(value, dict) else f"{task}-{name}"


@pytest.mark.parametrize(
    "task, overrides, message",
    BAD_CONFIGS,
    ids=[_case_id(task, overrides) for task, overrides, _ in BAD_CONFIGS],
)
def test_a_bad_setting_is_refused_with_a_one_line_message(task, overrides, message):
    config = TrainConfig.for_task(task, **overrides)
    with pytest.raises(ValueError) as error:
        config.validate()
    text = str(error.value)
    assert message in text and "\n" not in text


def test_an_unknown_task_is_refused():
    with pytest.raises(ValueError, match="unknown task 'nope'"):
        TrainConfig(task="nope").validate()


def test_a_config_holding_another_task_s_settings_is_refused():
    with pytest.raises(ValueError) as error:
        TrainConfig(task="maze2d").validate()  # NAVIGATION's settings, for MAZE2D
    assert "build it with TrainConfig.for_task('maze2d'" in str(error.value) and "\n" not in str(error.value)


@pytest.mark.parametrize(
    "overrides, message",
    [({"proximity": {"nope": 1}}, "unknown setting proximity.nope"), ({"nope": 1}, "unknown setting 'nope'")],
)
def test_an_unknown_setting_is_refused(overrides, message):
    with pytest.raises(ValueError) as error:
        TrainConfig.for_task("navigation", **overrides)
    assert message in str(error.value) and "\n" not in str(error.value)


def test_every_task_s_defaults_validate():
    for task in TASKS:
        TrainConfig.for_task(task).validate()
    TrainConfig.for_task("navigation", preset="authors").validate()
    TrainConfig.for_task("navigation", fast=True).validate()
    TrainConfig.for_task("navigation", bco={"alpha": 0.0}).validate()  # BCO(0): no rounds after the first
    TrainConfig.for_task("navigation", seed=2**31 // 10_000 - 1).validate()


def _committed_configs() -> list[Path]:
    listed = subprocess.run(
        ["git", "-C", str(ROOT), "ls-files", "data/results", "data/diagnostics"], capture_output=True, text=True
    )
    if listed.returncode == 0 and listed.stdout.strip():
        return [ROOT / name for name in listed.stdout.split() if name.endswith("/config.json")]
    return sorted((ROOT / "data").glob("results/*/*/*/seed*/config.json")) + sorted(
        (ROOT / "data" / "diagnostics").glob("**/config.json")
    )


def test_every_committed_configuration_validates():
    paths = _committed_configs()
    assert any("data/results" in str(path) for path in paths)
    for path in paths:
        config_from_json(json.loads(path.read_text())).validate()


def test_a_config_file_from_before_the_statistics_order_setting_reads_as_the_order_it_ran():
    saved = TrainConfig.for_task("maze2d").to_dict()
    assert saved["policy"]["normalize_obs"]  # MAZE2D's, FETCH's states are normalised: the order mattered
    assert config_from_json(saved).policy.obs_stats_update == "before_update"
    del saved["policy"]["obs_stats_update"]  # commits 74f049e..3dfc5af updated them after PPO's update
    assert config_from_json(saved).policy.obs_stats_update == "after_update"


def test_a_discriminator_file_from_before_the_inputs_setting_reads_as_the_inputs_it_ran():
    saved = TrainConfig.for_task("fetch_push", method="gaifo-s").to_dict()
    assert config_from_json(saved).discriminator.inputs == "policy"  # a file with the field reads as it says
    del saved["discriminator"]["inputs"]  # before the setting D read raw states ...
    assert config_from_json(saved).discriminator.inputs == "raw"
    saved["discriminator"]["standardize_inputs"] = True  # ... or, with the field it replaced, the expert's standardised
    assert config_from_json(saved).discriminator.inputs == "expert"
    results = ROOT / "data" / "results" / "fetch_push" / "noise1.75"
    for run, inputs in (("gaifo-s", "raw"), ("gail", "raw"), ("gaifo+standardized-inputs", "expert")):
        committed = json.loads((results / run / "seed0" / "config.json").read_text())
        assert "inputs" not in committed["discriminator"] and config_from_json(committed).discriminator.inputs == inputs


def test_a_file_of_a_method_without_d_reads_the_discriminator_inputs_as_today_s_default():
    """D does not enter goal proximity, BC, ...: the migration invents no difference (notebook 04 compares
    the committed MAZE2D and FETCH goal proximity runs with today's configuration)."""
    for task in ("maze2d", "fetch_push", "navigation"):
        saved = TrainConfig.for_task(task).to_dict()
        del saved["discriminator"]["inputs"]
        assert config_from_json(saved) == TrainConfig.for_task(task)


def test_without_normalisation_a_file_without_the_statistics_order_reads_as_today_s_default():
    """NAVIGATION's states are not normalised: there are no statistics, the order cannot matter, and
    the migration invents no difference (notebooks 03 and 03b compare the committed runs with today's)."""
    saved = TrainConfig.for_task("navigation").to_dict()
    del saved["policy"]["obs_stats_update"]
    assert config_from_json(saved) == TrainConfig.for_task("navigation")
    saved["policy"]["normalize_obs"] = True  # with normalisation it reads as the order those runs had
    assert config_from_json(saved).policy.obs_stats_update == "after_update"


def test_a_budget_of_whole_rollouts_runs_as_asked_and_any_other_is_floored_and_said():
    """The rule: a run takes floor(total_steps / rollout) whole rollouts, never more steps than asked
    (the committed 2M-step runs: 488 x 4,096 = 1,998,848); train says so where that is fewer."""
    from goalprox_tutorial.training import budget_note, budget_steps

    whole = TrainConfig.for_task("navigation", total_steps=3 * 4096)
    assert budget_steps(whole) == 3 * 4096 and budget_note(whole) is None
    default = TrainConfig.for_task("navigation")
    assert budget_steps(default) == 1_998_848
    assert "the run takes 488 of them, 1,998,848 steps" in budget_note(default)
    sqil = TrainConfig.for_task("navigation", method="sqil", num_envs=8, num_steps=16, total_steps=1001)
    assert budget_steps(sqil) == 1000 and "batched steps of 8" in budget_note(sqil)  # SQIL steps 8 at a time
    assert budget_steps(TrainConfig.for_task("navigation", method="bc")) == 0  # BC takes no environment steps


def test_cli_train_of_a_budget_that_is_not_whole_rollouts_says_what_it_runs(tmp_path, capsys):
    out = tmp_path / "run"
    budget = ["--num-envs", "4", "--num-steps", "8", "--total-steps", "50"]  # rollouts of 32 steps
    small = ["--eval-episodes", "2", *STRIDED_FLAGS, "--torch-threads", "1", "--quiet", "--out", str(out)]
    cli.main(["train", "--method", "bfs-oracle", *budget, *small])
    printed = capsys.readouterr().out
    assert "total_steps=50 is not a whole number of rollouts of 32 steps (4 envs x 8 steps): the run takes 1" in printed
    assert json.loads((out / "final.json").read_text())["env_steps"] == 32


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"length": -1}, "length must be an integer >= 0"),
        ({"length": 2.5}, "length must be an integer >= 0"),
        ({"length": 3, "delta": math.nan}, "delta must be a finite number in (0, 1]"),
        ({"length": 3, "delta": 0.0}, "delta must be a finite number in (0, 1]"),
        ({"length": 3, "delta": math.inf, "kind": "linear", "horizon": 4}, "delta must be a finite number in (0, 1]"),
        ({"length": 3, "kind": "linear", "horizon": 0}, "horizon must be an integer >= 1"),
        ({"length": 3, "kind": "linear", "horizon": 2.5}, "horizon must be an integer >= 1"),
        ({"length": 3, "kind": "linear"}, "linear labels need the episode horizon"),
        ({"length": 3, "kind": "cosine"}, "unknown label kind 'cosine'"),
    ],
)
def test_bad_label_arguments_are_refused(kwargs, message):
    with pytest.raises(ValueError) as error:
        proximity_labels(**kwargs)
    assert message in str(error.value)


def _train_cli(*flags: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "goalprox_tutorial", "train", *TINY_FLAGS, "--quiet", *flags],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--ppo-gamma", "2"], "ppo.gamma must be in (0, 1], got 2.0"),
        (["--lr-schedule-steps", "-5"], "lr_schedule_steps must be an integer >= 0, got -5"),
        (["--noise", "1.75"], "navigation has no noise knob (its knob is coverage); got noise=1.75"),
        (["--task", "fetch_push", "--coverage", "0.5"], "fetch_push has no coverage knob"),
        (["--seed", "999999999"], "seed must be an integer in [0, 214748), got 999999999"),
        (["--eval-interval", "0"], "eval_interval must be an integer >= 1, got 0"),
        (["--ppo-minibatches", "0"], "ppo.minibatches must be an integer >= 1, got 0"),
        (["--ppo-learning-rate", "nan"], "ppo.learning_rate must be a finite number > 0, got nan"),
    ],
)
def test_cli_refuses_a_bad_setting_in_one_line(tmp_path, flags, message):
    done = _train_cli(*flags, "--out", str(tmp_path / "run"))
    assert done.returncode != 0 and message in done.stderr and "Traceback" not in done.stderr
    assert not (tmp_path / "run").exists()  # refused before anything was written


def test_cli_refuses_an_out_that_is_a_file(tmp_path):
    existing = tmp_path / "a_file"
    existing.write_text("not a directory\n")
    done = _train_cli("--out", str(existing))
    assert done.returncode != 0 and "Traceback" not in done.stderr
    assert done.stderr.strip() == f"error: exists and is not a directory ({existing})"
    done = _train_cli("--out", str(existing / "run"))
    assert done.returncode != 0 and done.stderr.strip() == f"error: Not a directory ({existing / 'run'})"


@pytest.mark.parametrize(
    "error, message",
    [
        (PermissionError(errno.EACCES, "Permission denied", "/srv/runs/x"), "error: Permission denied (/srv/runs/x)"),
        (
            IsADirectoryError(errno.EISDIR, "Is a directory", "/srv/runs/.x.png.a1b2c3d4", "/srv/runs/x.png"),
            "error: Is a directory (/srv/runs/x.png)",
        ),  # atomic_write's temporary file named as the file it writes
        (OSError(errno.ENOSPC, "No space left on device"), "error: No space left on device (OUT)"),  # no file: --out
        (FileNotFoundError("no demonstration set at somewhere"), "error: no demonstration set at somewhere"),
    ],
)
def test_cli_turns_os_errors_into_one_line(monkeypatch, tmp_path, error, message):
    def fail(args, argv):
        raise error

    monkeypatch.setattr(cli, "_train", fail)
    with pytest.raises(SystemExit) as exit_:
        cli.main(["train", "--out", str(tmp_path / "run")])
    assert exit_.value.code == message.replace("OUT", str(tmp_path / "run"))


def test_cli_plot_into_a_missing_directory_names_it(tmp_path):
    missing = tmp_path / "nonexistent_dir"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "goalprox_tutorial",
            "plot",
            "--results",
            str(ROOT / "data" / "results" / "navigation"),
            "--out",
            str(missing / "x.png"),
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )
    assert done.returncode != 0 and "Traceback" not in done.stderr
    assert done.stderr.strip() == f"error: No such file or directory ({missing})"


def test_every_setting_has_help_text_and_a_flag():
    from goalprox_tutorial.__main__ import build_parser
    from goalprox_tutorial.config import SECTIONS, field_help

    train_help = build_parser()._subparsers._group_actions[0].choices["train"].format_help()
    for prefix, cls in [("", TrainConfig), *((f"{name}-", section) for name, section in SECTIONS.items())]:
        helps = field_help(cls)
        for f in dataclasses.fields(cls):
            if f.name in SECTIONS or f.name == "settings_of":
                continue
            assert helps.get(f.name), f"{cls.__name__}.{f.name} has no comment to show as help"
            assert f"--{prefix}{f.name}".replace("_", "-") in train_help


def test_help_of_every_config_class_explains_each_field():
    import dataclasses

    from goalprox_tutorial.config import SECTIONS, TrainConfig, field_help

    for cls in (TrainConfig, *SECTIONS.values()):
        fields_part = cls.__doc__.split("Fields:", 1)[1]
        for f in dataclasses.fields(cls):
            line = next(line for line in fields_part.splitlines() if line.strip().startswith(f"{f.name}"))
            if f.name not in SECTIONS:
                assert field_help(cls)[f.name] in line and repr(f.default) in line, (cls.__name__, f.name)
    assert "one of ['spatial', 'strided']" in SECTIONS["proximity"].__doc__
