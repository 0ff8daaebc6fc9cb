"""The notebooks' three modes, chosen by environment variables before Jupyter starts.

- ``load`` (the default): draw the committed full runs and load their trained policies and
  proximity functions (``training.load_trained``); nothing trains except short live demos.
- ``fast`` (``GOALPROX_FAST=1``, as in CI and the tests): train small versions of everything.
- ``full`` (``GOALPROX_MODE=full``): retrain what the committed runs hold, at their budgets.

Each notebook's first cell prints its mode and what each mode costs there, and pins torch to
``NOTEBOOK_THREADS`` thread outside the full mode (``pin_threads``).
"""

from __future__ import annotations

import os

import torch

MODES = ("fast", "load", "full")
# One thread in the fast and load modes: the notebooks' numbers are the same on every machine (a
# thread count changes the order of floating-point sums), and a busy machine slows them down
# instead of stalling them (OpenMP threads that spin-wait for a core another process holds;
# evidence: benchmarks/busy_machine.py).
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


def pin_threads(mode: str) -> int:
    """Pin torch's threads for a notebook in ``mode``; returns the count in use. ``fast`` and
    ``load``: ``NOTEBOOK_THREADS``. ``full``: left as they are (torch's default, one per core, as the
    README's ``train`` command), so a full-mode run retraces the committed one."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {list(MODES)}, got {mode!r}")
    if mode != "full":
        torch.set_num_threads(NOTEBOOK_THREADS)
    return torch.get_num_threads()
