"""Frames of episodes, for filmstrips and animations in the notebooks (no display needed).

Introduced in ``notebooks/01b_mujoco_tasks.ipynb``. ``episode_frames`` plays one episode of a
task with any policy (an expert, a trained ``ActorCritic``) and draws it: NAVIGATION as the grid,
the MuJoCo tasks (MAZE2D, FETCH, ANT REACH, HAND ROTATE) with MuJoCo's renderer
(``MUJOCO_GL=osmesa`` on a CPU, which the package sets when there is no display; Debian needs
``libosmesa6``). Because every task is seeded per episode, playing the expert from a
demonstration's seed redraws that demonstration exactly.
"""

from __future__ import annotations

import functools
import os
from typing import Any, Callable

import mujoco
import numpy as np
from gymnasium.vector import AutoresetMode

from goalprox_tutorial.tasks import ant, fetch, get_task, hand, maze2d, navigation


@functools.cache
def rendering_problem() -> str | None:
    """None if MuJoCo can render here, else what is missing (checked once, on a tiny model)."""
    try:
        model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='1'/></worldbody></mujoco>")
        with mujoco.Renderer(model, height=8, width=8) as renderer:
            renderer.update_scene(mujoco.MjData(model))
            renderer.render()
    except Exception as error:  # no GL library, no display, ...
        return (
            f"MuJoCo cannot render with MUJOCO_GL={os.environ.get('MUJOCO_GL')!r} "
            f"({type(error).__name__}: {error}); on Debian/Ubuntu: apt-get install -y libosmesa6"
        )
    return None


def episode_frames(
    task: str, act: Callable[[np.ndarray], np.ndarray], seed: int, every: int = 1, **params: Any
) -> tuple[np.ndarray, np.ndarray, bool]:
    """Play the first episode of environment seed ``seed`` with ``act`` (states (1, *state) ->
    actions (1, ...)) and draw every ``every``-th state and the last.

    ``params`` are the environment's (``coverage``, ``noise``, ``max_steps``). Returns the frames
    (F, H, W, 3) uint8, the states (T + 1, *state) and whether the episode reached its goal.
    """
    spec = get_task(task)
    if task != "navigation" and rendering_problem() is not None:
        raise RuntimeError(rendering_problem())
    env = spec.make_vec(num_envs=1, autoreset_mode=AutoresetMode.DISABLED, **params)
    obs, _ = env.reset(seed=seed)
    states, snapshots, success = [obs[0]], [_snapshot(task, env)], False
    while True:
        obs, _, terminated, truncated, info = env.step(act(obs))
        states.append(obs[0])
        snapshots.append(_snapshot(task, env))
        success = success or bool(info["success"][0])
        if terminated[0] or truncated[0]:
            break
    keep = sorted(set(range(0, len(snapshots), every)) | {len(snapshots) - 1})
    return _draw(task, [snapshots[i] for i in keep]), np.stack(states), success


def _snapshot(task: str, env: Any) -> Any:
    """What drawing one moment needs: the state for the grid and the maze, physics for the others."""
    if task in fetch.VARIANTS or task == "hand_rotate":
        return env.states[0].copy(), env.goal[0].copy()
    if task == "ant_reach":
        return env.qpos[0].copy(), env.qvel[0].copy()
    return env.observe()[0].copy()


def _draw(task: str, snapshots: list[Any]) -> np.ndarray:
    if task == "navigation":
        return np.stack([navigation.states_to_rgb(s) for s in snapshots])
    if task == "maze2d":
        return maze2d.render_states(np.stack(snapshots))
    first, second = (np.stack(part) for part in zip(*snapshots))
    if task == "ant_reach":
        return ant.render_frames(first, second)  # qpos, qvel
    if task == "hand_rotate":
        return hand.render_frames(first, second)  # physics states, goal quaternions
    return fetch.render_frames(task, first, second)  # physics states, goals
