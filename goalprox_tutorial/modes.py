"""The notebooks' three modes, chosen by environment variables before Jupyter starts.

- ``load`` (the default): draw the committed full runs and load their trained policies and
  proximity functions (``training.load_trained``); nothing trains except short live demos.
- ``fast`` (``GOALPROX_FAST=1``, as in CI and the tests): train small versions of everything.
- ``full`` (``GOALPROX_MODE=full``): retrain what the committed runs hold, at their budgets.

Each notebook's first cell prints its mode and what each mode costs there.
"""

from __future__ import annotations

import os

MODES = ("fast", "load", "full")


def notebook_mode() -> str:
    """``GOALPROX_MODE`` (fast, load or full); without it ``fast`` if ``GOALPROX_FAST=1``, else ``load``."""
    fast = os.environ.get("GOALPROX_FAST", "0") == "1"
    mode = os.environ.get("GOALPROX_MODE", "").strip().lower() or ("fast" if fast else "load")
    if mode not in MODES:
        raise ValueError(f"GOALPROX_MODE must be one of {list(MODES)}, got {mode!r}")
    if fast and mode != "fast":
        raise ValueError(f"GOALPROX_FAST=1 asks for the fast mode but GOALPROX_MODE is {mode!r}; unset one")
    return mode
