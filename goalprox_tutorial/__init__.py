"""goalprox_tutorial: goal-proximity imitation learning from observation, step by step.

Lee, Szot, Sun, Lim, "Generalizable Imitation Learning from Observation via Inferring Goal
Proximity", NeurIPS 2021. The notebooks in ``notebooks/`` teach it; this package holds the
reference implementation they check against:

- ``tasks``       environments (``make_env``): NAVIGATION, MAZE2D, FETCH PUSH/PICK, ANT, HAND (nb 01)
- ``experts``     BFS, the maze planner, the scripted Fetch experts                 (notebook 01)
- ``demos``       observation-only demonstrations: collect, save, load               (notebook 01)
- ``rendering``   frames of MuJoCo episodes, headless                                (notebook 01)
- ``proximity``   labels, the ensemble, Eqs. 1/2/5/6 and the goal-proximity reward    (notebooks 02, 03)
- ``ppo``, ``rollouts``, ``training``  PPO, rollouts, Algorithm 1 (``training.train``) (notebook 03)
- ``config``      every setting (``TrainConfig``, Tables 2-3, presets)
- ``baselines``   GAIfO-s, GAIfO, GAIL, BC, BCO, SQIL, GoalGAIL                       (notebook 03b)
- ``runs``, ``resume``, ``experiments``, ``sweeps``  run files and resuming them, the results layout, sweeps
- ``plotting``, ``widgets``  figures and an interactive demonstration browser
- ``exercises``, ``modes``  the notebooks' exercise checks and solutions, their fast/load/full modes

Every module is importable from the top: ``import goalprox_tutorial as gp; gp.proximity``.

Importing the package registers the six tasks with Gymnasium (``gymnasium.make("goalprox_tutorial/
Navigation-v0", coverage=0.25)``, ``gymnasium.make_vec``: ``registration``); ``sb3`` puts the
goal-proximity reward into Stable-Baselines3, ``minari_format`` writes and reads demonstrations as
Minari datasets (both import their library only when used).

Importing the package picks MuJoCo's headless renderer (``MUJOCO_GL=osmesa``, Debian's
``libosmesa6``) when no display and no ``MUJOCO_GL`` are set; set ``MUJOCO_GL=egl`` on a GPU.
"""

import os

if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):  # before anything imports mujoco
    os.environ["MUJOCO_GL"] = "osmesa"

from goalprox_tutorial import minari_format  # noqa: E402, F401  (load_demos reads Minari datasets)
from goalprox_tutorial.demos import Demonstrations, collect_demos, load_demos  # noqa: E402
from goalprox_tutorial.registration import register_tasks  # noqa: E402
from goalprox_tutorial.tasks import TASKS, make_env, make_single_env  # noqa: E402

register_tasks()  # gymnasium.make("goalprox_tutorial/Navigation-v0", coverage=0.25), ... (registration.py)

__version__ = "0.1.0"

# The modules, importable from the top (gp.proximity, gp.training, ...); loaded on first use, so
# ``import goalprox_tutorial`` stays light.
SUBMODULES = (
    "artifacts",
    "baselines",
    "config",
    "demos",
    "evaluation",
    "experiments",
    "experts",
    "exercises",
    "minari_format",
    "modes",
    "networks",
    "plotting",
    "ppo",
    "proximity",
    "registration",
    "rendering",
    "resume",
    "rollouts",
    "runs",
    "sb3",
    "sweeps",
    "tasks",
    "training",
    "widgets",
)
__all__ = ["TASKS", "Demonstrations", "collect_demos", "load_demos", "make_env", "make_single_env", *SUBMODULES]


def __getattr__(name: str):
    if name in SUBMODULES:
        import importlib

        return importlib.import_module(f"goalprox_tutorial.{name}")
    raise AttributeError(f"module 'goalprox_tutorial' has no attribute {name!r}")
