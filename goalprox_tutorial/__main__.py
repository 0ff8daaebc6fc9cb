"""Command line for full experiments.

    python -m goalprox_tutorial demos --task navigation --coverage 0.25 --num-demos 250 --seed 0 --out DIR
    python -m goalprox_tutorial train --task navigation --method goalprox --coverage 0.25 --seed 0 \\
        --total-steps 2000000 --out DIR
    python -m goalprox_tutorial summarize --task navigation

``train`` takes every field of ``training.TrainConfig`` as a flag (``--ppo-learning-rate`` for
the PPO fields); ``python -m goalprox_tutorial train --help`` lists them with their defaults.
"""

from __future__ import annotations

import argparse
import dataclasses
import shlex
import sys
import time
from pathlib import Path
from typing import Any

from goalprox_tutorial.demos import collect_demos, save_demos
from goalprox_tutorial.experiments import RESULTS_ROOT
from goalprox_tutorial.ppo import PPOConfig
from goalprox_tutorial.tasks import TASKS
from goalprox_tutorial.training import TrainConfig, train


def _command_line(argv: list[str]) -> str:
    return "python -m goalprox_tutorial " + " ".join(shlex.quote(a) for a in argv)


def _demos(args: argparse.Namespace, argv: list[str]) -> None:
    start = time.perf_counter()
    demos = collect_demos(
        args.task, num_demos=args.num_demos, seed=args.seed, coverage=args.coverage,
        max_steps=args.max_steps,
    )
    directory = save_demos(demos, args.out)
    print(
        f"wrote {len(demos)} demonstrations ({demos.num_transitions} transitions, mean length "
        f"{demos.lengths.mean():.1f}) to {directory} in {time.perf_counter() - start:.1f} s"
    )


def _add_dataclass_flags(parser: argparse.ArgumentParser, cls: type, prefix: str = "") -> None:
    """One ``--flag`` per field of the frozen dataclass ``cls`` (booleans get ``--no-flag``)."""
    defaults = cls()
    for f in dataclasses.fields(cls):
        if f.name == "ppo":  # nested: its fields get their own prefixed flags
            continue
        default = getattr(defaults, f.name)
        flag = "--" + (prefix + f.name).replace("_", "-")
        if isinstance(default, bool):
            parser.add_argument(flag, dest=prefix + f.name, action=argparse.BooleanOptionalAction, default=default)
        else:
            parser.add_argument(flag, dest=prefix + f.name, type=type(default), default=default,
                                help=f"(default: {default})")


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    values: dict[str, Any] = vars(args)
    ppo = PPOConfig(**{f.name: values[f"ppo_{f.name}"] for f in dataclasses.fields(PPOConfig)})
    return TrainConfig(
        **{f.name: values[f.name] for f in dataclasses.fields(TrainConfig) if f.name != "ppo"}, ppo=ppo
    )


def _train(args: argparse.Namespace, argv: list[str]) -> None:
    config = config_from_args(args)
    result = train(config, out_dir=args.out, progress=not args.quiet, command=_command_line(argv))
    last = result.metrics[-1]
    print(
        f"goal completion {last['goal_completion']:.3f} (deterministic "
        f"{last['goal_completion_deterministic']:.3f}) after {int(last['env_steps']):,} steps, "
        f"{last['wall_time_s'] / 60:.1f} min; results in {args.out}"
    )


def _summarize(args: argparse.Namespace, argv: list[str]) -> None:
    from goalprox_tutorial.experiments import summary_markdown

    print(summary_markdown(args.task, Path(args.results)))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m goalprox_tutorial", description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    commands = parser.add_subparsers(dest="command", required=True)

    demos = commands.add_parser("demos", help="collect expert demonstrations")
    demos.add_argument("--task", required=True, choices=sorted(TASKS))
    demos.add_argument("--coverage", type=float, default=1.0,
                       help="fraction of start/goal cells the demonstrations may use, in (0, 1]")
    demos.add_argument("--num-demos", type=int, default=250)
    demos.add_argument("--seed", type=int, default=0)
    demos.add_argument("--max-steps", type=int, default=None, help="episode length (task default)")
    demos.add_argument("--out", required=True, help="directory to write demos.npz and metadata.json")
    demos.set_defaults(run=_demos)

    training = commands.add_parser("train", help="train a policy (Algorithm 1 for goalprox)")
    _add_dataclass_flags(training, TrainConfig)
    _add_dataclass_flags(training, PPOConfig, prefix="ppo_")
    training.add_argument("--out", required=True, help="directory for metrics.csv, config.json, final.json")
    training.add_argument("--quiet", action="store_true", help="no progress bar")
    training.set_defaults(run=_train)

    summarize = commands.add_parser("summarize", help="table of final results under data/results")
    summarize.add_argument("--task", default="navigation", choices=sorted(TASKS))
    summarize.add_argument("--results", default=str(RESULTS_ROOT), help="results root (default: data/results)")
    summarize.set_defaults(run=_summarize)
    return parser


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser().parse_args(argv)
    try:
        args.run(args, argv)
    except (ValueError, FileNotFoundError, RuntimeError) as error:
        sys.exit(f"error: {error}")


if __name__ == "__main__":
    main()
