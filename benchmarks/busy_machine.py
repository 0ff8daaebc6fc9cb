"""Why the notebooks pin torch to one thread: one Algorithm-1 update on NAVIGATION (fp32, the
paper's settings, as ``update_cost.py``) with 1 and with every core's threads, on an idle machine
and beside ``--busy`` other processes that each keep one core busy (as training runs do).

    python benchmarks/busy_machine.py [--busy 2] [--updates 2]

Each measurement is a fresh process (OpenMP reads ``OMP_WAIT_POLICY`` when it starts); the
settings are torch's default spin-waiting threads, the same with ``OMP_WAIT_POLICY=PASSIVE``,
and one thread. Prints seconds per 4,096-step update for each, idle and busy, and the slowdown.
With several threads, each parallel region waits for its slowest thread; a thread whose core is
taken by another process holds up the others, which spin (burning the time the other process
needed) instead of sleeping.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

from goalprox_tutorial.artifacts import machine

BUSY_LOOP = "import torch\ntorch.set_num_threads(1)\nx = torch.randn(256, 256)\nwhile True:\n    x = torch.tanh(x @ x)"
MEASURE = (
    "import json, sys, torch\n"
    "sys.path.insert(0, 'benchmarks')\n"
    "from update_cost import measure\n"
    "torch.set_num_threads({threads})\n"
    "print(json.dumps(measure('fp32', {updates})['whole']))"
)


def seconds_per_update(threads: int, passive: bool, updates: int) -> float:
    env = dict(os.environ)
    env.pop("OMP_WAIT_POLICY", None)
    if passive:
        env["OMP_WAIT_POLICY"] = "PASSIVE"
    code = MEASURE.format(threads=threads, updates=updates)
    out = subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True, text=True).stdout
    return float(json.loads(out.strip().splitlines()[-1]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--busy", type=int, default=os.cpu_count() or 1, help="busy one-core processes beside it")
    parser.add_argument("--updates", type=int, default=2)
    args = parser.parse_args()
    cores = os.cpu_count() or 1
    settings = [(f"{cores} threads, spinning (torch's default)", cores, False)]
    settings += [(f"{cores} threads, OMP_WAIT_POLICY=PASSIVE", cores, True), ("1 thread", 1, False)]
    print(f"machine: {machine()}; busy processes: {args.busy}; {args.updates} updates after a warm-up")
    for name, threads, passive in settings:
        idle = seconds_per_update(threads, passive, args.updates)
        busy = [subprocess.Popen([sys.executable, "-c", BUSY_LOOP]) for _ in range(args.busy)]
        try:
            time.sleep(2)
            loaded = seconds_per_update(threads, passive, args.updates)
        finally:
            for process in busy:
                process.kill()
                process.wait()
        print(f"{name:>40}: idle {idle:5.2f} s, busy {loaded:6.2f} s per update ({loaded / idle:.1f}x)")


if __name__ == "__main__":
    main()
