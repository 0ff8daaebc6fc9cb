"""An abandoned expert route for HAND ROTATE: an open-loop periodic finger gait found by search.

    python data/diagnostics/hand_rotate/gait_search.py --out data/diagnostics/hand_rotate/gait_search

Success ends a HAND ROTATE episode, so one steady turn of the block through every target angle
could solve every episode without looking at the block. This searches such a gait with a
cross-entropy method at noise 0 (fitness = success + turn / pi), then checks the converged gait on
fresh episodes at every noise level of the task, and writes ``gait.json`` (the gait, the search
history, the checks, provenance). The gait it found stayed below what an expert needs; the expert
is DDPG + HER (``train --method ddpg-her``, ``data/experts/hand_rotate/``). README.md here and
REPRODUCTION.md tell the result.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
from gymnasium.vector import AutoresetMode

from goalprox_tutorial.artifacts import atomic_write, provenance
from goalprox_tutorial.checks import check_int
from goalprox_tutorial.tasks import hand

GAIT_PARAMS = 3 * hand.NUM_ACTUATORS + 1  # offset, amplitude, phase per actuator; the period
GAIT_PERIODS = (4.0, 24.0)  # environment steps per cycle
CHECK_SEED = 10**12  # the fresh episodes a found gait is checked on (the search plays seeds < 10**11)
GAIT_FILE = "gait.json"


def gait_actions(params: np.ndarray, t: int) -> np.ndarray:
    """Actions (N, 20) of gaits ``params`` (N, 61) at step ``t`` of an episode:
    ``clip(offset + amplitude sin(2 pi t / period + phase), -1, 1)``, the period squashed into
    ``GAIT_PERIODS``."""
    params = np.atleast_2d(params)
    k = hand.NUM_ACTUATORS
    offset, amplitude, phase = params[:, :k], params[:, k : 2 * k], params[:, 2 * k : 3 * k]
    low, high = GAIT_PERIODS
    period = low + (high - low) * (np.tanh(params[:, 3 * k]) + 1.0) / 2.0
    return np.clip(offset + amplitude * np.sin(2.0 * np.pi * t / period[:, None] + phase), -1.0, 1.0)


def block_turn(quat: np.ndarray, start: np.ndarray) -> np.ndarray:
    """The block's turn (N,) about the vertical axis from orientation ``start`` to ``quat`` (N, 4), radians."""
    relative = hand.quat_mul(quat, start * np.array([1.0, -1.0, -1.0, -1.0]))
    return 2.0 * np.arctan2(relative[:, 3], relative[:, 0])


def evaluate_gaits(params: np.ndarray, episodes: int, seed: int, noise: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Play each gait of ``params`` (C, 61) in ``episodes`` episodes (environment seeds ``seed, ...``,
    the same for every gait), all in one batch. Returns per gait the mean success (C,) and the mean
    largest turn about z towards the target side (C,), capped at the widest target angle."""
    count = len(params)
    env = hand.HandRotateVecEnv(count * episodes, noise=noise, autoreset_mode=AutoresetMode.DISABLED)
    env.reset(seed=np.tile(seed + np.arange(episodes), count).tolist())
    gaits = np.repeat(params, episodes, axis=0)
    start = env.block_quat.copy()
    turn, success = np.zeros(len(gaits)), np.zeros(len(gaits), dtype=bool)
    for t in range(env.max_steps):
        running = ~success
        _, _, terminated, _, _ = env.step(gait_actions(gaits, t))
        success |= terminated & running
        cap = hand.TARGET_ANGLES[1] + noise + hand.ROTATION_THRESHOLD
        turn = np.where(running, np.maximum(turn, np.minimum(block_turn(env.block_quat, start), cap)), turn)
    return success.reshape(count, episodes).mean(axis=1), turn.reshape(count, episodes).mean(axis=1)


@dataclass
class GaitSearch:
    """The result of ``search_gait``: the converged gait (61,), and per generation the best
    fitness, the best and mean success, and the seconds taken."""

    params: np.ndarray
    history: list[dict[str, float]]


def search_gait(
    generations: int = 40,
    population: int = 64,
    elites: int = 8,
    episodes: int = 8,
    seed: int = 0,
    on_generation: Callable[[dict[str, float]], None] | None = None,
) -> GaitSearch:
    """Cross-entropy search over gaits at noise 0: each generation draws ``population`` gaits from a
    diagonal Gaussian, plays each in ``episodes`` fresh episodes (seeds change every generation),
    scores fitness = success + turn / pi, and refits the Gaussian to the ``elites`` best. Returns the
    mean of the last Gaussian (the gait a search converges to) and the history."""
    rng = np.random.default_rng(seed)
    mean, std = np.zeros(GAIT_PARAMS), np.full(GAIT_PARAMS, 0.5)
    history = []
    for generation in range(generations):
        start = time.perf_counter()
        candidates = mean + std * rng.standard_normal((population, GAIT_PARAMS))
        success, turn = evaluate_gaits(candidates, episodes, seed=1_000_000 * (seed + 1) + episodes * generation)
        fitness = success + turn / np.pi
        best = np.argsort(fitness)[-elites:]
        mean, std = candidates[best].mean(axis=0), candidates[best].std(axis=0) + 0.02
        row = {
            "generation": generation,
            "best_fitness": float(fitness.max()),
            "best_success": float(success.max()),
            "mean_success": float(success.mean()),
            "seconds": time.perf_counter() - start,
        }
        history.append(row)
        if on_generation is not None:
            on_generation(row)
    return GaitSearch(mean, history)


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--generations", type=int, default=40)
    parser.add_argument("--population", type=int, default=64, help="gaits per generation")
    parser.add_argument("--elites", type=int, default=8, help="best gaits the next generation is drawn around")
    parser.add_argument("--episodes", type=int, default=8, help="episodes per gait and generation (noise 0)")
    parser.add_argument("--check-episodes", type=int, default=1000, help="fresh episodes per noise level")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", required=True, help="directory to write gait.json")
    args = parser.parse_args(argv)
    for name in ("generations", "population", "elites", "episodes", "check_episodes"):
        check_int(f"--{name.replace('_', '-')}", getattr(args, name), 1)
    if args.elites > args.population:
        parser.error(f"--elites ({args.elites}) must be at most --population ({args.population})")
    command = "python data/diagnostics/hand_rotate/gait_search.py " + " ".join(shlex.quote(a) for a in argv)
    started, clock = provenance(command), time.perf_counter()

    def report(row: dict[str, float]) -> None:
        print(
            f"generation {row['generation']}: best fitness {row['best_fitness']:.3f}, success best "
            f"{row['best_success']:.2f} mean {row['mean_success']:.2f} ({row['seconds']:.1f} s)",
            flush=True,
        )

    search = search_gait(args.generations, args.population, args.elites, args.episodes, args.seed, report)
    checks = {}
    for noise in hand.NOISE_LEVELS:  # fresh episodes: seeds no generation played
        success, _ = evaluate_gaits(search.params[None], args.check_episodes, seed=CHECK_SEED, noise=noise)
        checks[str(noise)] = float(success[0])
        print(f"success on {args.check_episodes} fresh episodes at noise {noise}: {success[0]:.3f}", flush=True)
    record = {
        "task": "hand_rotate",
        "expert": "open_loop_finger_gait",
        "params": search.params.tolist(),
        "search": {name: getattr(args, name) for name in ("generations", "population", "elites", "episodes", "seed")},
        "history": search.history,
        "success_fresh_episodes": checks,
        "check_episodes": args.check_episodes,
        "wall_time_s": round(time.perf_counter() - clock, 1),
        **started,
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write(out / GAIT_FILE, json.dumps(record, indent=2) + "\n")
    print(f"wrote {out / GAIT_FILE} in {record['wall_time_s']:.0f} s")


if __name__ == "__main__":
    main()
