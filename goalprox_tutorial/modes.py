"""The notebooks' three modes, chosen by environment variables before Jupyter starts.

- ``load`` (the default): draw the committed full runs and load their trained policies and
  proximity functions (``training.load_trained``); nothing trains except short live demos.
- ``fast`` (``GOALPROX_FAST=1``, as in CI and the tests): train small versions of everything.
- ``full`` (``GOALPROX_MODE=full``): retrain what the committed runs hold, at their budgets.

Each notebook's first cell prints its mode and what each mode costs there, and pins torch to
``NOTEBOOK_THREADS`` threads (``pin_threads``).
"""

from __future__ import annotations

import os

import torch

MODES = ("fast", "load", "full")
# One thread: the notebooks' numbers are the same on every machine (a thread count changes the
# order of floating-point sums), and a busy machine slows them down instead of stalling them
# (OpenMP threads that spin-wait for a core another process holds).
NOTEBOOK_THREADS = 1


def notebook_mode() -> str:
    """``GOALPROX_MODE`` (fast, load or full); without it ``fast`` if ``GOALPROX_FAST=1``, else ``load``."""
    fast = os.environ.get("GOALPROX_FAST", "0") == "1"
    mode = os.environ.get("GOALPROX_MODE", "").strip().lower() or ("fast" if fast else "load")
    if mode not in MODES:
        raise ValueError(f"GOALPROX_MODE must be one of {list(MODES)}, got {mode!r}")
    if fast and mode != "fast":
        raise ValueError(f"GOALPROX_FAST=1 asks for the fast mode but GOALPROX_MODE is {mode!r}; unset one")
    return mode


def pin_threads(threads: int = NOTEBOOK_THREADS) -> int:
    """Pin torch to ``threads`` threads for this process (training configs with ``torch_threads=0``
    keep it); returns the number set."""
    if threads < 1:
        raise ValueError(f"threads must be >= 1, got {threads}")
    torch.set_num_threads(threads)
    return threads
