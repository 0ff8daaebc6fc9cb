"""The sweep and plot commands: resumable parallel runs, and the figure read back from files."""

import json
import shutil
import subprocess
import sys

import pytest
from helpers import STRIDED_FLAGS

from goalprox_tutorial import experiments

PASSED_ON = [
    "--num-envs",
    "8",
    "--num-steps",
    "16",
    "--eval-interval",
    "1",
    "--eval-episodes",
    "8",
    *STRIDED_FLAGS,
    "--bc-max-epochs",
    "2",
]


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "goalprox_tutorial", *args], capture_output=True, text=True)


def test_sweep_runs_every_method_then_skips_what_it_finished(tmp_path, capsys):
    from goalprox_tutorial.__main__ import main

    sweep = [
        "sweep",
        "--task",
        "navigation",
        "--methods",
        "gaifo-s,bc",
        "--coverages",
        "0.25",
        "--seeds",
        "0",
        "--total-steps",
        "256",
        "--out",
        str(tmp_path),
        "--processes",
        "2",
        *PASSED_ON,
    ]
    main(sweep)  # in this process; the runs in their own
    assert "0 of 2 runs already finished; running 2, 2 at a time" in capsys.readouterr().out
    runs = [experiments.run_dir("navigation", "cov0.25", method, 0, tmp_path) for method in ("gaifo-s", "bc")]
    for run in runs:
        config = json.loads((run / "config.json").read_text())
        assert config["eval_episodes"] == 8 and config["torch_threads"] == 1 and config["total_steps"] == 256
        assert (run / "final.json").is_file()
    stamps = [(run / "final.json").stat().st_mtime_ns for run in runs]
    main(sweep)
    assert "2 of 2 runs already finished; running 0" in capsys.readouterr().out
    assert [(run / "final.json").stat().st_mtime_ns for run in runs] == stamps


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--methods", "goalprox,magic"], "unknown method"),
        (["--methods", "bc", "--seed", "3"], "sets ['--seed']"),
        (["--methods", "bc", "--coverages", "0.3"], "no demonstration set"),
        (["--methods", "bc", "--processes", "0"], "--processes must be an integer >= 1, got 0"),
        (["--methods", "bc", "--torch-threads", "-1"], "--torch-threads must be an integer >= 1, got -1"),
        (["--methods", "bc", "--address", "10.0.0.1:6379"], "--address is the Ray cluster's; it needs --backend ray"),
    ],
)
def test_sweep_rejects_bad_input_before_running_anything(tmp_path, flags, message):
    done = cli("sweep", *flags, "--out", str(tmp_path))
    assert done.returncode != 0 and message in done.stderr and "Traceback" not in done.stderr
    assert not (tmp_path / "navigation").exists()


def write_run(root, setting, method, seed, completions):
    run = experiments.run_dir("navigation", setting, method, seed, root)
    run.mkdir(parents=True)
    rows = "\n".join(f"{i * 1000},{i},{c},{c}" for i, c in enumerate(completions))
    (run / "metrics.csv").write_text("env_steps,wall_time_s,goal_completion,goal_completion_deterministic\n" + rows)
    write_config_and_final(run, seed, {"goal_completion": completions[-1]})


def write_config_and_final(run, seed, final):
    """A config.json and a final.json that belongs to it (``experiments.run_is_finished``)."""
    (run / "config.json").write_text(json.dumps({"task": "navigation", "method": "goalprox", "seed": seed}))
    final = {**final, "config_sha256": experiments.config_sha256(run)}
    (run / "final.json").write_text(json.dumps(final))


def test_curves_are_read_by_setting_and_method_and_plotted(tmp_path):
    for seed in (0, 1):
        write_run(tmp_path, "cov0.25", "gaifo-s", seed, [0.0, 0.1, 0.2])
        write_run(tmp_path, "cov0.25", "bc", seed, [0.5 + 0.1 * seed])  # no interaction: one row
        write_run(tmp_path, "cov1.0", "goalprox", seed, [0.0, 0.5, 0.9])
        write_run(tmp_path, "cov1.0", "goalprox+no-online", seed, [0.0, 0.6, 0.95])  # a variant: a colour of its own
    unfinished = experiments.run_dir("navigation", "cov1.0", "goalprox", 2, tmp_path)
    unfinished.mkdir()
    curves = experiments.load_curves(tmp_path / "navigation")
    assert list(curves) == ["cov1.0", "cov0.25"]  # easy to hard
    assert list(curves["cov0.25"]) == ["gaifo-s", "bc"]  # in training.METHODS order
    assert len(curves["cov1.0"]["goalprox"]) == 2 and curves["cov0.25"]["bc"][1][0]["goal_completion"] == 0.6
    assert list(curves["cov1.0"]) == ["goalprox", "goalprox+no-online"]
    named = experiments.load_curves(tmp_path / "navigation", methods=["goalprox", "bc"])
    assert {s: list(m) for s, m in named.items()} == {"cov1.0": ["goalprox"], "cov0.25": ["bc"]}
    import matplotlib

    matplotlib.use("Agg")
    from goalprox_tutorial.plotting import plot_sweep

    drawn = plot_sweep(curves, colors={"goalprox": "C0", "gaifo-s": "C1", "bc": "C4"})  # the variant: no colour given
    legend = {h.get_label(): h.get_color() for h in drawn.legends[0].legend_handles}
    assert legend["goalprox"] == "C0" and legend["goalprox+no-online"] not in ("C0", "C1", "C4")
    figure = tmp_path / "figure.png"
    done = cli("plot", "--results", str(tmp_path / "navigation"), "--out", str(figure), "--paper")
    assert done.returncode == 0, done.stderr
    assert figure.read_bytes().startswith(b"\x89PNG")


def test_plot_of_nothing_says_so(tmp_path):
    done = cli("plot", "--results", str(tmp_path), "--out", str(tmp_path / "figure.png"))
    assert done.returncode != 0 and "no finished runs" in done.stderr


def test_fetch_sweeps_run_over_noise_factors(tmp_path):
    from goalprox_tutorial.sweeps import sweep_runs

    (run,) = sweep_runs("fetch_push", ["goalprox"], [1.75], [2], tmp_path)
    assert run.directory == tmp_path / "fetch_push" / "noise1.75" / "goalprox" / "seed2"
    command = run.command(4096, 1, [])
    assert command[command.index("--noise") + 1] == "1.75" and "--coverage" not in command
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "goalprox_tutorial",
            "sweep",
            "--task",
            "fetch_push",
            "--methods",
            "bc",
            "--coverages",
            "0.5",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
    )
    assert done.returncode != 0 and "use --noises" in done.stderr


def test_plot_draws_the_training_episode_measure_and_names_unknown_keys(tmp_path):
    for seed in (0, 1):
        run = experiments.run_dir("navigation", "cov0.25", "goalprox", seed, tmp_path)
        run.mkdir(parents=True)
        (run / "metrics.csv").write_text(
            "env_steps,wall_time_s,goal_completion,goal_completion_deterministic,"
            "train_goal_completion\n0,0,0.0,0.0,nan\n1000,1,0.5,0.4,0.6\n"
        )
        write_config_and_final(run, seed, {"goal_completion": 0.5})
        write_run(tmp_path, "cov0.25", "bc", seed, [0.3])  # BC logs no training episodes: left out
    done = cli(
        "plot",
        "--results",
        str(tmp_path / "navigation"),
        "--out",
        str(tmp_path / "f.png"),
        "--key",
        "train_goal_completion",
    )
    assert done.returncode == 0, done.stderr
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from goalprox_tutorial.plotting import plot_sweep

    curves = experiments.load_curves(tmp_path / "navigation")
    for key, drawn in [
        ("goal_completion", ["goalprox (2 seeds)", "bc (2 seeds)"]),
        ("train_goal_completion", ["goalprox (2 seeds)"]),
    ]:
        figure = plot_sweep(curves, key)
        assert [line.get_label() for line in figure.axes[0].get_lines()] == drawn
        plt.close(figure)
    done = cli("plot", "--results", str(tmp_path / "navigation"), "--out", str(tmp_path / "g.png"), "--key", "nope")
    assert done.returncode != 0 and "no run logs 'nope'" in done.stderr and "train_goal_completion" in done.stderr


def test_a_preset_sweep_writes_the_variant(tmp_path):
    from goalprox_tutorial.sweeps import sweep_runs

    (run,) = sweep_runs("navigation", ["goalprox"], [0.25], [0], tmp_path, variant="authors")
    assert run.directory == tmp_path / "navigation" / "cov0.25" / "goalprox+authors" / "seed0"


def test_summarize_of_nothing_says_so(tmp_path):
    done = cli("summarize", "--task", "navigation", "--results", str(tmp_path))
    assert done.returncode != 0 and "no finished navigation runs" in done.stderr


def test_summary_rows_run_from_easy_to_hard_settings_as_in_figure_7(tmp_path):
    for setting in ("cov0.25", "cov1.0", "cov0.5"):  # committed BC runs, copied in no particular order
        shutil.copytree(
            experiments.run_dir("navigation", setting, "bc", 0),
            experiments.run_dir("navigation", setting, "bc", 0, tmp_path),
        )
    rows = experiments.summary_rows("navigation", root=tmp_path)
    assert [row["setting"] for row in rows] == ["cov1.0", "cov0.5", "cov0.25"]


def test_summarize_figure7_prints_the_committed_runs_table_and_refuses_a_task_without_the_panel():
    done = cli("summarize", "--task", "fetch_push", "--figure7")
    assert done.returncode == 0 and done.stdout.strip() == experiments.generalisation_markdown("fetch_push")
    refused = cli("summarize", "--task", "maze2d", "--figure7")
    assert refused.returncode != 0 and "Figure 7 has panels for ['fetch_push', 'navigation']" in refused.stderr


def test_the_papers_figure_7_readings_share_figure_5s_panels_and_name_their_steps():
    for task, setting in (("navigation", "cov0.25"), ("fetch_push", "noise1.75")):
        at_5m = experiments.paper_generalisation(task, 5_000_000)[setting]
        figure5 = experiments.paper_numbers(task, setting)
        assert at_5m == {method: figure5[method] for method in at_5m}  # the same curves, read once
        at_2m = experiments.paper_generalisation(task, 2_000_000)[setting]
        assert at_2m.keys() == at_5m.keys() and at_2m["bc"] == at_5m["bc"]  # BC trains offline: a flat line
    assert experiments.paper_generalisation("maze2d") == {}
    with pytest.raises(ValueError, match="2000000, 5000000"):
        experiments.paper_generalisation("navigation", 1_000_000)
