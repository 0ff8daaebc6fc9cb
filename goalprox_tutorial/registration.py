"""The six tasks as registered Gymnasium environments: ``gymnasium.make`` and ``gymnasium.make_vec``.

Importing ``goalprox_tutorial`` registers them (``register_tasks``), in the ``goalprox_tutorial``
namespace, each with its knob and its other settings as keyword arguments:

- ``goalprox_tutorial/Navigation-v0`` (navigation): ``coverage`` (default 1.0), ``max_steps``, ``agent_over_goal``;
- ``goalprox_tutorial/Maze2D-v0`` (maze2d): ``coverage`` (1.0), ``max_steps``, ``terminate_on_success``;
- ``goalprox_tutorial/FetchPush-v0``, ``goalprox_tutorial/FetchPick-v0`` (fetch_push, fetch_pick): ``noise``
  (1.0), ``max_steps``, ``state_layout``;
- ``goalprox_tutorial/AntReach-v0`` (ant_reach): ``noise`` (0.0), ``max_steps``, ``terminate_on_success``,
  ``marker_noise``;
- ``goalprox_tutorial/HandRotate-v0`` (hand_rotate): ``noise`` (0.0), ``max_steps``.

```python
import gymnasium as gym
import goalprox_tutorial  # registers the tasks (or gym.make("goalprox_tutorial:goalprox_tutorial/Navigation-v0"))

env = gym.make("goalprox_tutorial/Navigation-v0", coverage=0.25)  # tasks.make_single_env("navigation", ...)
envs = gym.make_vec("goalprox_tutorial/Navigation-v0", num_envs=32)  # the batched env, tasks.make_env
```

``gymnasium.make`` builds the task's single env through ``tasks.make_single_env`` (the same checks
of its keyword arguments: the other family's knob, or a value the task refuses, is a one-line
``ValueError``); ``gymnasium.make_vec`` uses the batched env as the vector entry point
(``tasks.make_env``, same-step autoreset, the true last observation in ``info["final_obs"]``), so
the copies are stepped as one array operation rather than one env at a time (``vectorization_mode=
"sync"`` still gives a ``SyncVectorEnv`` of single envs, with the same episodes). The episode length
is the env's own (``max_steps``), so no ``TimeLimit`` is added (``max_episode_steps`` is None).
The entry points are strings, so an ``EnvSpec`` serialises (``spec.to_json()``; Minari stores it).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from goalprox_tutorial.tasks import TASKS, make_env, make_single_env

NAMESPACE = "goalprox_tutorial"
# task name -> the environment name in the namespace (the id: NAMESPACE/<name>-v0)
ENV_NAMES = {
    "navigation": "Navigation",
    "maze2d": "Maze2D",
    "fetch_push": "FetchPush",
    "fetch_pick": "FetchPick",
    "ant_reach": "AntReach",
    "hand_rotate": "HandRotate",
}
VERSION = 0
# the knob's default in each registered spec's kwargs (the single envs' own defaults)
KNOB_DEFAULTS = {
    "navigation": 1.0,
    "maze2d": 1.0,
    "fetch_push": 1.0,
    "fetch_pick": 1.0,
    "ant_reach": 0.0,
    "hand_rotate": 0.0,
}


def env_id(task: str) -> str:
    """The registered id of ``task``, e.g. ``"goalprox_tutorial/Navigation-v0"``."""
    if task not in ENV_NAMES:
        raise ValueError(f"unknown task {task!r}; expected one of {sorted(ENV_NAMES)}")
    return f"{NAMESPACE}/{ENV_NAMES[task]}-v{VERSION}"


def task_of(id_or_spec: str | gym.envs.registration.EnvSpec) -> str:
    """The task name of a registered id (or its ``EnvSpec``): ``"goalprox_tutorial/Maze2D-v0"`` -> ``"maze2d"``."""
    name = id_or_spec if isinstance(id_or_spec, str) else id_or_spec.id
    for task in ENV_NAMES:
        if env_id(task) == name:
            return task
    raise ValueError(f"{name!r} is not one of the package's ids: {[env_id(task) for task in ENV_NAMES]}")


# The entry points, one per task, named in the registry as "goalprox_tutorial.registration:<function>"
# (strings, so that an EnvSpec can be written as JSON).


def navigation(**params: Any) -> gym.Env:
    return make_single_env("navigation", **params)


def navigation_vec(num_envs: int = 1, **params: Any) -> gym.vector.VectorEnv:
    return make_env("navigation", num_envs=num_envs, **params)


def maze2d(**params: Any) -> gym.Env:
    return make_single_env("maze2d", **params)


def maze2d_vec(num_envs: int = 1, **params: Any) -> gym.vector.VectorEnv:
    return make_env("maze2d", num_envs=num_envs, **params)


def fetch_push(**params: Any) -> gym.Env:
    return make_single_env("fetch_push", **params)


def fetch_push_vec(num_envs: int = 1, **params: Any) -> gym.vector.VectorEnv:
    return make_env("fetch_push", num_envs=num_envs, **params)


def fetch_pick(**params: Any) -> gym.Env:
    return make_single_env("fetch_pick", **params)


def fetch_pick_vec(num_envs: int = 1, **params: Any) -> gym.vector.VectorEnv:
    return make_env("fetch_pick", num_envs=num_envs, **params)


def ant_reach(**params: Any) -> gym.Env:
    return make_single_env("ant_reach", **params)


def ant_reach_vec(num_envs: int = 1, **params: Any) -> gym.vector.VectorEnv:
    return make_env("ant_reach", num_envs=num_envs, **params)


def hand_rotate(**params: Any) -> gym.Env:
    return make_single_env("hand_rotate", **params)


def hand_rotate_vec(num_envs: int = 1, **params: Any) -> gym.vector.VectorEnv:
    return make_env("hand_rotate", num_envs=num_envs, **params)


def register_tasks() -> list[str]:
    """Register every task (``TASKS``) with Gymnasium, once; returns their ids. Importing the
    package calls it; an id already registered (a second call, a reload) is left as it is."""
    if set(ENV_NAMES) != set(TASKS):  # a task added to TASKS needs its name and entry points here
        raise RuntimeError(f"registration.ENV_NAMES {sorted(ENV_NAMES)} != tasks.TASKS {sorted(TASKS)}")
    ids = []
    for task, spec in TASKS.items():
        name = env_id(task)
        ids.append(name)
        if name in gym.registry:
            continue
        gym.register(
            id=name,
            entry_point=f"{__name__}:{task}",
            vector_entry_point=f"{__name__}:{task}_vec",
            kwargs={spec.knob: KNOB_DEFAULTS[task]},
        )
    return ids
