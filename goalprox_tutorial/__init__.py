"""goalprox_tutorial: goal-proximity imitation learning from observation, step by step.

Lee, Szot, Sun, Lim, "Generalizable Imitation Learning from Observation via Inferring Goal
Proximity", NeurIPS 2021. The notebooks in ``notebooks/`` teach it; this package holds the
reference implementation they check against:

- ``tasks``       environments (``make_env``), state layouts, coverage holdouts   (notebook 01)
- ``experts``     the BFS shortest-path expert                                    (notebook 01)
- ``demos``       observation-only demonstrations: collect, save, load            (notebook 01)
- ``plotting``, ``widgets``  figures and an interactive demonstration browser
"""

from goalprox_tutorial.demos import Demonstrations, collect_demos, load_demos
from goalprox_tutorial.tasks import TASKS, make_env, make_single_env

__version__ = "0.1.0"
__all__ = ["TASKS", "Demonstrations", "collect_demos", "load_demos", "make_env", "make_single_env"]
