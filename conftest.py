"""The README's test command, ``pytest --nbval-lax``, runs the notebooks in both modes whatever the
shell holds: nbval runs them in the fast mode (``GOALPROX_FAST=1``, set here unless a mode is asked
for: ``GOALPROX_MODE=load pytest --nbval-lax notebooks`` runs nbval in that mode), and
``tests/test_notebooks_load_mode.py`` in the default load mode, the one ``jupyter lab notebooks/`` gives."""

import os

if "GOALPROX_FAST" not in os.environ and "GOALPROX_MODE" not in os.environ:
    os.environ["GOALPROX_FAST"] = "1"  # before nbval starts a kernel: the kernels inherit it
