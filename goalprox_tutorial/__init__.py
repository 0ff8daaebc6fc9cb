"""goalprox_tutorial: goal-proximity imitation learning from observation, step by step.

Lee, Szot, Sun, Lim, "Generalizable Imitation Learning from Observation via Inferring Goal
Proximity", NeurIPS 2021. The notebooks in ``notebooks/`` teach it; this package holds the
reference implementation they check against:

- ``tasks``       environments (``make_env``): NAVIGATION, MAZE2D, FETCH PUSH/PICK   (notebook 01)
- ``experts``     BFS, the maze planner, the scripted Fetch experts                 (notebook 01)
- ``demos``       observation-only demonstrations: collect, save, load               (notebook 01)
- ``rendering``   frames of MuJoCo episodes, headless                                (notebook 01)
- ``plotting``, ``widgets``  figures and an interactive demonstration browser

Importing the package picks MuJoCo's headless renderer (``MUJOCO_GL=osmesa``, Debian's
``libosmesa6``) when no display and no ``MUJOCO_GL`` are set; set ``MUJOCO_GL=egl`` on a GPU.
"""

import os

if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):  # before anything imports mujoco
    os.environ["MUJOCO_GL"] = "osmesa"

from goalprox_tutorial.demos import Demonstrations, collect_demos, load_demos  # noqa: E402
from goalprox_tutorial.tasks import TASKS, make_env, make_single_env  # noqa: E402

__version__ = "0.1.0"
__all__ = ["TASKS", "Demonstrations", "collect_demos", "load_demos", "make_env", "make_single_env"]
