"""Command line for full experiments.

    python -m goalprox_tutorial demos --task navigation --coverage 0.25 --num-demos 250 --seed 0 --out DIR
    python -m goalprox_tutorial train --task navigation --method goalprox --coverage 0.25 --seed 0 \\
        --total-steps 2000000 --out DIR
    python -m goalprox_tutorial sweep --task navigation --methods goalprox,gaifo-s,gaifo,gail,bc,bco,sqil \\
        --coverages 1.0,0.75,0.5,0.25 --seeds 0,1,2 --total-steps 2000000 --out data/results
    python -m goalprox_tutorial plot --results data/results/navigation --out FIG.png
    python -m goalprox_tutorial summarize --task navigation [--figure7]
    python -m goalprox_tutorial results   # RESULTS.md, data/results/index.csv, docs/figures/

``train`` takes every field of ``config.TrainConfig`` as a flag (``--ppo-learning-rate`` for
``ppo.learning_rate``); ``python -m goalprox_tutorial train --help`` lists them by section with
their meaning, NAVIGATION defaults and choices.
``--method`` is one of goalprox, gaifo-s, gaifo, gail, bc, bco, sqil, goalgail (and the controls and expert
trainers: bfs-oracle, task-reward, ddpg-her).
``sweep`` runs one ``train`` process per (method, coverage, seed), one per CPU core by default,
skips runs that have a ``final.json``, and passes any other flag (``--precision bf16``) to every run.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import re
import shlex
import shutil
import sys
import time
from pathlib import Path
from typing import Any

from goalprox_tutorial.checks import check_int
from goalprox_tutorial.config import CHOICES, SECTIONS, SEED_LIMIT, field_help
from goalprox_tutorial.demos import TRAINED_EXPERTS, collect_demos, save_demos
from goalprox_tutorial.devices import resolve_device
from goalprox_tutorial.experiments import RESULTS_ROOT, run_is_finished
from goalprox_tutorial.reports import FIGURES, RESULTS_PAGE
from goalprox_tutorial.tasks import TASKS, fetch
from goalprox_tutorial.training import METHODS, PRESETS, TrainConfig, train, trained_expert

_NOT_FLAGS = ("settings_of",)  # set by TrainConfig.for_task
# train flags that a sweep sets for each run itself
SWEEP_SETS = (
    "--task",
    "--method",
    "--coverage",
    "--noise",
    "--seed",
    "--total-steps",
    "--torch-threads",
    "--out",
    "--quiet",
    "--demos",
    "--variant",
    "--overwrite",
)


def _command_line(argv: list[str]) -> str:
    return "python -m goalprox_tutorial " + " ".join(shlex.quote(a) for a in argv)


def _demos(args: argparse.Namespace, argv: list[str]) -> None:
    start = time.perf_counter()
    if args.format == "minari":  # a Minari dataset in --out/data (minari_format); refused before collecting
        from goalprox_tutorial import minari_format

        minari_format.check_target(args.out)
    num_demos = TASKS[args.task].num_demos if args.num_demos is None else args.num_demos
    expert = None  # the task's own
    if args.task in TRAINED_EXPERTS:  # a trained policy, the same for every batch
        trained = trained_expert(TRAINED_EXPERTS[args.task])
        expert = lambda env, seed: trained  # noqa: E731
    demos = collect_demos(
        args.task,
        num_demos=num_demos,
        seed=args.seed,
        coverage=args.coverage,
        max_steps=args.max_steps,
        noise=args.noise,
        expert=expert,
        state_layout=args.state_layout,
        report=lambda played, kept: print(
            f"played {played} episodes, kept {kept} of {num_demos} ({time.perf_counter() - start:.0f} s)", flush=True
        ),
    )
    directory = minari_format.save_minari(demos, args.out) if args.format == "minari" else save_demos(demos, args.out)
    print(
        f"wrote {len(demos)} demonstrations ({demos.num_transitions} transitions, mean length "
        f"{demos.lengths.mean():.1f}) to {directory} in {time.perf_counter() - start:.1f} s"
    )


def _add_config_flags(parser: argparse.ArgumentParser) -> None:
    """One ``--flag`` per field of ``TrainConfig`` and of its sections (``--proximity-lr`` for
    ``proximity.lr``; booleans also get ``--no-flag``), with the field's comments as help.

    Flags default to None (not given), so the task's own defaults (``TrainConfig.for_task``)
    apply; the help shows NAVIGATION's and, for a field with a fixed set of values, the choices.
    """
    groups = [("", TrainConfig, TrainConfig(), parser)]
    for name, section in SECTIONS.items():
        group = parser.add_argument_group(name, (section.__doc__ or "").split("\n\n    Fields:")[0])
        groups.append((f"{name}.", section, getattr(TrainConfig(), name), group))
    for prefix, cls, defaults, group in groups:
        helps = field_help(cls)
        for f in dataclasses.fields(cls):
            if f.name in SECTIONS or f.name in _NOT_FLAGS:
                continue
            dest, default = prefix + f.name, getattr(defaults, f.name)
            flag = "--" + dest.replace(".", "-").replace("_", "-")
            text = f"{helps.get(f.name, '')} (NAVIGATION default: {default})".lstrip().replace("%", "%%")
            if isinstance(default, bool):
                group.add_argument(flag, dest=dest, action=argparse.BooleanOptionalAction, default=None, help=text)
            else:
                # choices are shown, not enforced here: TrainConfig.validate refuses a wrong one in one line
                choices = CHOICES.get(dest)
                metavar = "{" + ",".join(choices) + "}" if choices else f.name.upper()
                group.add_argument(flag, dest=dest, type=type(default), default=None, metavar=metavar, help=text)


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """The ``train`` flags given, over the task's defaults."""
    values: dict[str, Any] = {name: value for name, value in vars(args).items() if value is not None}
    overrides: dict[str, Any] = {name: {} for name in SECTIONS}
    for f in dataclasses.fields(TrainConfig):
        if f.name in SECTIONS:
            for g in dataclasses.fields(SECTIONS[f.name]):
                if f"{f.name}.{g.name}" in values:
                    overrides[f.name][g.name] = values[f"{f.name}.{g.name}"]
        elif f.name in values and f.name not in ("task", *_NOT_FLAGS):
            overrides[f.name] = values[f.name]
    return TrainConfig.for_task(values.get("task", TrainConfig.task), preset=values.get("preset", ""), **overrides)


def _train(args: argparse.Namespace, argv: list[str]) -> None:
    config = config_from_args(args)
    target = Path(args.out)
    if run_is_finished(target) and not args.overwrite:
        raise ValueError(f"{target} holds a finished run; pass --overwrite to replace it")
    # --overwrite: the new run is written beside the old one and swapped in at the end, so the
    # directory holds either the old run or the new one, never a mix of their files
    out = target.with_name(target.name + ".new") if args.overwrite and target.exists() else target
    if out != target:
        shutil.rmtree(out, ignore_errors=True)  # a .new left by an interrupted --overwrite
    result = train(config, out_dir=out, progress=not args.quiet, command=_command_line(argv))
    if out != target:
        old = target.with_name(target.name + ".old")
        shutil.rmtree(old, ignore_errors=True)
        os.rename(target, old)
        os.rename(out, target)
        shutil.rmtree(old)
    last = result.metrics[-1]
    print(
        f"goal completion {last['goal_completion']:.3f} (deterministic "
        f"{last['goal_completion_deterministic']:.3f}) after {int(last['env_steps']):,} steps, "
        f"{last['wall_time_s'] / 60:.1f} min; results in {args.out}"
    )


def _comma_list(kind: type) -> Any:
    def parse(text: str) -> list:
        return [kind(item) for item in text.split(",") if item.strip()]

    parse.__name__ = f"comma-separated {kind.__name__}"  # what argparse names in its error message
    return parse


def _sweep(args: argparse.Namespace, argv: list[str]) -> None:
    from goalprox_tutorial.sweeps import LocalProcesses, RayTasks, run_sweep, sweep_runs

    extra = args.extra
    reserved = [flag for flag in extra if flag.split("=")[0] in SWEEP_SETS]
    if reserved:
        raise ValueError(f"the sweep sets {reserved} for each run itself")
    given = build_parser().parse_args(["train", *extra, "--out", "-"])  # a bad flag fails here, not in every run
    device = given.device or TrainConfig.device
    if args.backend == "ray" and device != "cpu":
        raise ValueError(f"--device {device}: the Ray tasks of a sweep ask Ray for CPUs only, so they see no GPU")
    if args.backend != "ray":
        resolve_device(device)  # "cuda" on a machine without CUDA fails here, not in every run
    if args.processes is not None:
        check_int("--processes", args.processes, 1)
    check_int("--torch-threads", args.torch_threads, 1)
    knob = TASKS[args.task].knob
    values = args.coverages if knob == "coverage" else args.noises
    other = "--noises" if knob == "coverage" else "--coverages"
    if (args.noises if knob == "coverage" else args.coverages) is not None:
        raise ValueError(f"{args.task} sweeps over {knob}: use --{knob}s, not {other}")
    values = values or list(TASKS[args.task].settings)
    if args.preset:
        extra = ["--preset", args.preset, *extra]
    runs = sweep_runs(args.task, args.methods, values, args.seeds, Path(args.out), variant=args.preset or "")
    for value in values:
        demos = TrainConfig.for_task(args.task, **{knob: value}).demos_path()
        if not (demos / "metadata.json").is_file():
            raise FileNotFoundError(f"no demonstration set at {demos} for {knob} {value}")
    if args.address and args.backend != "ray":
        raise ValueError("--address is the Ray cluster's; it needs --backend ray")
    if args.backend == "ray":
        launcher = RayTasks(args.address, args.processes, args.torch_threads)
    else:
        launcher = LocalProcesses(args.processes)
    try:
        failures = run_sweep(
            runs, args.total_steps, extra, launcher, args.torch_threads, progress_every=args.progress_every
        )
    finally:
        if isinstance(launcher, RayTasks):
            launcher.close()
    if failures:
        raise RuntimeError(f"{len(failures)} of {len(runs)} runs failed")


def _plot(args: argparse.Namespace, argv: list[str]) -> None:
    from goalprox_tutorial.reports import save_figure, sweep_figure

    figure = sweep_figure(Path(args.results), args.key, methods=args.methods, paper=args.paper, settings=args.settings)
    save_figure(figure, Path(args.out), dpi=args.dpi)
    print(f"wrote {args.out}")


def _results(args: argparse.Namespace, argv: list[str]) -> None:
    from goalprox_tutorial import reports

    figures = Path(args.figures_dir) if args.figures else None
    for path in reports.write_results(Path(args.results), Path(args.page), figures):
        print(f"wrote {path}")


def _summarize(args: argparse.Namespace, argv: list[str]) -> None:
    from goalprox_tutorial.experiments import generalisation_markdown, summary_markdown, summary_rows

    if not summary_rows(args.task, Path(args.results)):
        raise FileNotFoundError(f"no finished {args.task} runs under {Path(args.results) / args.task}")
    if args.figure7:
        print(generalisation_markdown(args.task, Path(args.results)))
    else:
        print(summary_markdown(args.task, Path(args.results)))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m goalprox_tutorial",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    commands = parser.add_subparsers(dest="command", required=True)

    demos = commands.add_parser("demos", help="collect expert demonstrations")
    demos.add_argument("--task", required=True, choices=sorted(TASKS))
    demos.add_argument(
        "--coverage",
        type=float,
        default=None,
        help="NAVIGATION, MAZE2D: fraction of start/goal cells the demonstrations may use, in (0, 1] (default: 1)",
    )
    demos.add_argument(
        "--noise",
        type=float,
        default=None,
        help="FETCH: factor of the block and goal boxes; ANT REACH: initial joint noise "
        "(default: the committed demonstrations', FETCH 1, ANT REACH 0)",
    )
    demos.add_argument("--num-demos", type=int, default=None, help="(default: the task's, Table 1)")
    demos.add_argument(
        "--state-layout",
        choices=sorted(fetch.STATE_LAYOUTS),
        default=None,
        help="FETCH: the paper's state (default) or the authors' code's (train --state-layout authors reads these)",
    )
    demos.add_argument(
        "--seed", type=int, default=0, help=f"of the first episode, in [0, {SEED_LIMIT}) as train's (default: 0)"
    )
    demos.add_argument("--max-steps", type=int, default=None, help="episode length (task default)")
    demos.add_argument("--out", required=True, help="directory to write demos.npz and metadata.json")
    demos.add_argument(
        "--format",
        choices=("npz", "minari"),
        default="npz",
        help="npz: demos.npz + metadata.json (default); minari: a Minari dataset in OUT/data, read back by load_demos",
    )
    demos.set_defaults(run=_demos)

    training = commands.add_parser("train", help="train one method (Algorithm 1 for goalprox and the discriminators)")
    _add_config_flags(training)
    training.add_argument(
        "--preset",
        choices=sorted(PRESETS),
        default=None,
        help="a named protocol (authors: the authors' code's settings, each also a flag) "
        "applied before the other flags; names the variant (results: <method>+<preset>)",
    )
    training.add_argument("--out", required=True, help="directory for metrics.csv, config.json, final.json")
    training.add_argument("--quiet", action="store_true", help="no progress bar")
    training.add_argument(
        "--overwrite",
        action="store_true",
        help="replace a finished run in --out (written beside it, swapped in at the end)",
    )
    training.set_defaults(run=_train)

    sweep = commands.add_parser(
        "sweep",
        allow_abbrev=False,  # so a passed-on --seed is never read as --seeds
        help="train every method x coverage x seed in parallel processes; other flags go to every run",
    )
    sweep.add_argument("--task", default="navigation", choices=sorted(TASKS))
    sweep.add_argument("--methods", type=_comma_list(str), required=True, help=f"comma-separated, of {list(METHODS)}")
    sweep.add_argument(
        "--coverages", type=_comma_list(float), default=None, help="NAVIGATION, MAZE2D (default: 1.0,0.75,0.5,0.25)"
    )
    sweep.add_argument(
        "--noises",
        type=_comma_list(float),
        default=None,
        help="FETCH (default: 1.0,1.25,1.75,2.0), ANT REACH (0,...,0.05)",
    )
    sweep.add_argument("--seeds", type=_comma_list(int), default=[0, 1, 2])
    sweep.add_argument(
        "--preset",
        choices=sorted(PRESETS),
        default=None,
        help="run every method with this preset, as the variant <method>+<preset>",
    )
    sweep.add_argument("--total-steps", type=int, default=TrainConfig().total_steps)
    sweep.add_argument("--out", default=str(RESULTS_ROOT), help="results root (default: data/results)")
    sweep.add_argument(
        "--processes",
        type=int,
        default=None,
        help="runs at a time (default: one per CPU core, or the Ray cluster's CPUs)",
    )
    sweep.add_argument(
        "--backend",
        choices=("processes", "ray"),
        default="processes",
        help="processes on this machine, or Ray tasks (a local Ray instance, or the cluster at --address)",
    )
    sweep.add_argument("--address", default=None, help="with --backend ray: the cluster's head, HOST:PORT")
    sweep.add_argument("--torch-threads", type=int, default=1, help="threads per run (default: 1)")
    sweep.add_argument(
        "--progress-every",
        type=float,
        default=60.0,
        help="seconds between lines on the running runs' latest step and goal completion",
    )
    sweep.set_defaults(run=_sweep)

    plot = commands.add_parser("plot", help="curves of a sweep: one panel per setting, mean ± std over seeds")
    plot.add_argument("--results", required=True, help="a task's results, e.g. data/results/navigation")
    plot.add_argument("--out", required=True, help="image file (.png, .pdf, .svg)")
    plot.add_argument("--key", default="goal_completion", help="metric to draw (default: goal_completion)")
    plot.add_argument("--dpi", type=int, default=120)
    plot.add_argument(
        "--methods",
        type=_comma_list(str),
        default=None,
        help="comma-separated results folders to draw, e.g. goalprox,goalprox+no-online (default: all)",
    )
    plot.add_argument(
        "--settings", type=_comma_list(str), default=None, help="comma-separated settings, e.g. cov0.25 (default: all)"
    )
    plot.add_argument(
        "--paper",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="mark the paper's goal completion at 5M steps (Figure 5; Figure 7 at its other settings) on each panel",
    )
    plot.set_defaults(run=_plot)

    results = commands.add_parser(
        "results", help="write RESULTS.md, data/results/index.csv and docs/figures/ from the committed runs"
    )
    results.add_argument("--results", default=str(RESULTS_ROOT), help="results root (default: data/results)")
    results.add_argument(
        "--figures",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="also draw the figures (as plot draws them)",
    )
    results.add_argument("--page", default=str(RESULTS_PAGE), help="the results page to write (default: RESULTS.md)")
    results.add_argument("--figures-dir", default=str(FIGURES), help="where the figures go (default: docs/figures)")
    results.set_defaults(run=_results)

    summarize = commands.add_parser("summarize", help="table of final results under data/results")
    summarize.add_argument("--task", default="navigation", choices=sorted(TASKS))
    summarize.add_argument("--results", default=str(RESULTS_ROOT), help="results root (default: data/results)")
    summarize.add_argument(
        "--figure7",
        action="store_true",
        help="Figure 7's table instead: one row per setting, one column per method, the paper's reading beside ours",
    )
    summarize.set_defaults(run=_summarize)
    return parser


# artifacts.atomic_write's temporary file ".<name>.<8 random characters>" beside the file it writes
_TEMPORARY_NAME = re.compile(r"\.(.+)\.[a-z0-9_]{8}")


def _os_error_message(error: OSError, out: str | None) -> str:
    """One line, ``<what> (<path>)``, for an ``OSError``; the package's own (no errno) as they are."""
    if error.strerror is None:  # raised by the package with a message of its own
        return str(error)
    what, path = error.strerror, error.filename if error.filename is not None else out
    if path is None:
        return what
    path = Path(os.fsdecode(path) if isinstance(path, (str, bytes, os.PathLike)) else str(path))
    if temporary := _TEMPORARY_NAME.fullmatch(path.name):
        path = path.with_name(temporary[1])  # the file being written, not its temporary copy
    if isinstance(error, FileExistsError) and path.exists() and not path.is_dir():
        what = "exists and is not a directory"
    elif isinstance(error, FileNotFoundError):  # the first missing directory on the way
        while path.parent != path and not path.parent.exists():
            path = path.parent
    if error.filename2 is not None and Path(os.fsdecode(error.filename2)) != path:  # a rename
        return f"{what} ({path} -> {os.fsdecode(error.filename2)})"
    return f"{what} ({path})"


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra and args.command != "sweep":  # only a sweep passes flags on
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    args.extra = extra
    try:
        args.run(args, argv)
    except OSError as error:  # permissions, a file where a directory should be, a full disk, ...
        sys.exit(f"error: {_os_error_message(error, getattr(args, 'out', None))}")
    except (ValueError, RuntimeError) as error:
        sys.exit(f"error: {error}")


if __name__ == "__main__":
    main()
