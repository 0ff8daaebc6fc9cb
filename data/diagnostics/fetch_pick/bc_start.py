"""A BC run's policy with its action noise widened, as a start for PPO (``train --init-policy``).

BC's Gaussian policy ends with log std ~ -5 (std 0.005): PPO started from it takes huge steps
(every ratio leaves the clip range) and loses the policy within 80k steps whatever the reward. This
writes a copy of the BC run whose log std is ``--log-std`` on every action (checkpoint and
``final.json``'s hash updated), and prints its goal completion, stochastic and deterministic, on the
200 evaluation episodes, so two rewards can be compared from the same, imperfect, start:

    python data/diagnostics/fetch_pick/bc_start.py BC_RUN OUT --log-std -1.0
    python -m goalprox_tutorial train --task fetch_pick --method goalprox --noise 1.75 --init-policy OUT ...
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
from pathlib import Path

import torch

from goalprox_tutorial import evaluation, training


def widened_copy(bc_run: Path, out: Path, log_std: float) -> Path:
    """Copy ``bc_run`` to ``out`` with the policy's log std set to ``log_std``; returns ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    for name in ("config.json", "metrics.csv"):
        shutil.copy(bc_run / name, out / name)
    checkpoint = torch.load(bc_run / "checkpoint.pt", weights_only=True)
    checkpoint["policy"]["log_std"] = torch.full_like(checkpoint["policy"]["log_std"], log_std)
    torch.save(checkpoint, out / "checkpoint.pt")
    final = json.loads((bc_run / "final.json").read_text())
    final["checkpoint_sha256"] = hashlib.sha256((out / "checkpoint.pt").read_bytes()).hexdigest()
    final["widened_from"] = {"run": str(bc_run), "log_std": log_std}
    (out / "final.json").write_text(json.dumps(final, indent=2) + "\n")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("bc_run", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--log-std", type=float, required=True)
    args = parser.parse_args()
    torch.set_num_threads(1)
    result = training.load_trained(widened_copy(args.bc_run, args.out, args.log_std))
    params = result.config.env_params(evaluation=True)
    for deterministic in (False, True):
        rate = evaluation.goal_completion(result.model, result.config.task, params, deterministic=deterministic)
        print(
            f"log std {args.log_std}: goal completion {rate:.3f} ({'deterministic' if deterministic else 'stochastic'})"
        )


if __name__ == "__main__":
    main()
