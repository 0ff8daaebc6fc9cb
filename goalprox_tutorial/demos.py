"""Observation-only demonstrations: the experts' episodes collected into ``Demonstrations``
(``collect_demos``), and, from ``demo_files.py``, the type itself and its files (``save_demos``,
``load_demos`` with its checks), importable from here.

Introduced in ``notebooks/01_demonstrations.ipynb``.
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np
from gymnasium.vector import AutoresetMode

from goalprox_tutorial.checks import check_int
from goalprox_tutorial.config import PACKAGE_ROOT, SEED_LIMIT
from goalprox_tutorial.demo_files import (  # noqa: F401 (re-exported: the package, its CLI, notebooks and tests import them from here)
    ARRAYS_FILE,
    FORMAT,
    METADATA_FILE,
    DemoFileError,
    Demonstrations,
    arrays_sha256,
    load_demos,
    metadata_sha256,
    save_demos,
)
from goalprox_tutorial.experts import (
    bfs_expert_actions,
    fetch_pick_expert_actions,
    fetch_push_expert_actions,
    maze_expert_actions,
    shortest_distances,
)
from goalprox_tutorial.tasks import check_knob, fetch, get_task, make_env

ANT_EXPERT = PACKAGE_ROOT / "data" / "experts" / "ant_reach"  # a finished task-reward run (data/README.md)
HAND_EXPERT = PACKAGE_ROOT / "data" / "experts" / "hand_rotate"  # a finished ddpg-her run (data/README.md)
TRAINED_EXPERTS = {"ant_reach": ANT_EXPERT, "hand_rotate": HAND_EXPERT}  # the tasks whose expert is a trained policy

MAZE_EXPERT_NOISE = 0.5  # std of the Gaussian action noise of the MAZE2D expert (authors' code)


Expert = tuple[Callable[[np.ndarray], np.ndarray], dict[str, Any]]
"""A function obs (N, *state) -> actions (N, ...) for every copy of a batch, and its description."""


def expert_policy(task: str, env: Any, seed: int) -> Expert:
    """The expert of ``task`` for the freshly reset batch ``env`` (only NAVIGATION's reads it: the
    layouts; the others take None): a function obs -> actions for every copy, and its description
    for the metadata."""
    rng = np.random.default_rng(seed)
    if task == "navigation":
        distances = shortest_distances(env.walls, env.goal)  # the first episodes' layouts
        return (lambda obs: bfs_expert_actions(distances, env.agent, rng)), {"expert": "bfs_shortest_path"}
    if task == "maze2d":
        return (lambda obs: maze_expert_actions(obs, MAZE_EXPERT_NOISE, rng)), {
            "expert": "cell_shortest_path_pd_waypoints",
            "expert_noise": MAZE_EXPERT_NOISE,
        }
    if task in ("fetch_push", "fetch_pick"):
        scripted = fetch_push_expert_actions if task == "fetch_push" else fetch_pick_expert_actions
        name = "scripted_push_from_behind" if task == "fetch_push" else "scripted_grasp_and_carry"
        if env.state_layout == "authors":  # the scripts read the paper's relative vectors
            return (lambda obs: scripted(fetch.paper_view(obs))), {"expert": name}
        return scripted, {"expert": name}
    if task in TRAINED_EXPERTS:
        raise ValueError(
            f"{task}'s expert is a trained policy: collect_demos(..., expert=lambda env, seed: trained) with "
            f"trained = training.trained_expert(demos.TRAINED_EXPERTS[{task!r}]), as python -m goalprox_tutorial "
            f"demos --task {task} does"
        )
    raise ValueError(f"no expert for task {task!r}")


def _first_episodes(
    env: Any, act: Callable[[np.ndarray], np.ndarray], obs: np.ndarray
) -> tuple[list[np.ndarray], list[np.ndarray], np.ndarray]:
    """Play the current episode of every copy of ``env`` (without autoreset) to its end with
    ``act``: the states (T_i + 1, *state) and actions (T_i, ...) of each, and whether it reached
    the goal (N,). A copy whose episode is over goes on being stepped, unrecorded, until the last
    one ends: no copy ever starts a second episode (on HAND ROTATE each start settles the block
    for 10 steps)."""
    n = len(obs)
    observations, actions = [obs], []
    finished = np.zeros(n, dtype=bool)
    succeeded = np.zeros(n, dtype=bool)
    lengths = np.zeros(n, dtype=np.int64)
    while not finished.all():
        action = act(obs)
        obs, _, terminated, truncated, _ = env.step(action)
        done = terminated | truncated
        observations.append(obs)
        actions.append(action)
        ending = done & ~finished
        lengths[ending] = len(actions)
        succeeded |= terminated & ending
        finished |= done
    stacked_obs = np.stack(observations, axis=1)  # (N, max T + 1, *state_shape)
    stacked_actions = np.stack(actions, axis=1)
    return (
        [stacked_obs[i, : lengths[i] + 1] for i in range(n)],
        [stacked_actions[i, : lengths[i]] for i in range(n)],
        succeeded,
    )


def collect_demos(
    task: str,
    num_demos: int,
    seed: int,
    coverage: float | None = None,
    max_steps: int | None = None,
    noise: float | None = None,
    expert: Callable[[Any, int], Expert] | None = None,
    state_layout: str | None = None,
    report: Callable[[int, int], None] | None = None,
) -> Demonstrations:
    """Collect ``num_demos`` successful expert demonstrations of ``task`` at ``coverage``
    (NAVIGATION, MAZE2D; default 1) or ``noise`` (FETCH, ANT REACH, HAND ROTATE; default the task's
    ``demo_setting``, the paper's: FETCH 1, ANT REACH 0). The other family's knob, a knob value the
    task refuses and a ``seed`` outside ``[0, config.SEED_LIMIT)`` (``train``'s range) are refused,
    each with a one-line ``ValueError``.

    Episodes are the first episode of environment seeds ``seed, seed + 1, ...``, played
    ``num_demos`` at a time in one batched environment; only episodes that reach the goal are
    kept, in seed order, until there are ``num_demos`` (NAVIGATION's BFS expert is optimal, so
    there a failure is an error). Every trajectory ends at its goal. ``expert(env, seed)``, called
    on each freshly reset batch as the task's own ``expert_policy(task, env, seed)`` is, replaces
    it; ANT REACH's and HAND ROTATE's are trained policies, ``lambda env, seed: trained`` for
    ``trained = training.trained_expert(TRAINED_EXPERTS[task])``. ``state_layout`` (FETCH: "paper" or
    "authors", ``fetch.STATE_LAYOUTS``; None = the task's default) is the environments'.
    ``report(played, kept)``, if given, is called after each batch with the episodes played and
    kept so far.
    """
    spec = get_task(task)
    check_int("num_demos", num_demos, 1)
    check_int("seed", seed, 0, SEED_LIMIT)
    max_steps = spec.default_max_steps if max_steps is None else max_steps
    check_int("max_steps", max_steps, 1)
    given = {name: value for name, value in (("coverage", coverage), ("noise", noise)) if value is not None}
    check_knob(spec, given)  # the other family's knob, or a value the task refuses
    default = 1.0 if spec.knob == "coverage" else spec.demo_setting
    knob = {spec.knob: given.get(spec.knob, default)}
    layout = {} if state_layout is None else {"state_layout": state_layout}
    spec.layout_for(layout)  # a clear error for a layout the task does not have
    env = make_env(
        task,
        num_envs=num_demos,
        max_steps=max_steps,
        autoreset_mode=AutoresetMode.DISABLED,
        **knob,
        **spec.demo_params,
        **layout,
    )
    kept_obs: list[np.ndarray] = []
    kept_actions: list[np.ndarray] = []
    played = 0
    while len(kept_obs) < num_demos:
        obs, _ = env.reset(seed=seed + played)
        act, description = expert_policy(task, env, seed + played) if expert is None else expert(env, seed + played)
        observations, actions, succeeded = _first_episodes(env, act, obs)
        if task == "navigation" and not succeeded.all():
            raise RuntimeError("the expert failed to reach a goal within the time limit")
        kept_obs += [o for o, ok in zip(observations, succeeded) if ok]
        kept_actions += [a for a, ok in zip(actions, succeeded) if ok]
        played += num_demos
        if report is not None:
            report(played, min(len(kept_obs), num_demos))
        if played >= 10 * num_demos and len(kept_obs) < num_demos:
            raise RuntimeError(f"the expert reached the goal in only {len(kept_obs)} of {played} episodes")
    metadata = {
        "task": task,
        "params": env.params,
        "seed": int(seed),
        **description,
        "episodes_played": played,
        "state_layout": list(spec.layout_for(env.params)),
        "command": (
            f"python -m goalprox_tutorial demos --task {task} --{spec.knob} {next(iter(knob.values())):g} "
            f"--num-demos {num_demos} --seed {seed}"
            + ("" if max_steps == spec.default_max_steps else f" --max-steps {max_steps}")
            + ("" if state_layout is None else f" --state-layout {state_layout}")
        ),
    }
    return Demonstrations(kept_obs[:num_demos], kept_actions[:num_demos], metadata)
