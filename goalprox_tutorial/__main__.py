"""Command line: ``python -m goalprox_tutorial demos ...`` (more commands come with later stages)."""

from __future__ import annotations

import argparse
import sys
import time

from goalprox_tutorial.demos import collect_demos, save_demos
from goalprox_tutorial.tasks import TASKS


def _demos(args: argparse.Namespace) -> None:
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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m goalprox_tutorial", description=__doc__)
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
    return parser


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    try:
        args.run(args)
    except (ValueError, FileNotFoundError, RuntimeError) as error:
        sys.exit(f"error: {error}")


if __name__ == "__main__":
    main()
