"""Observation-only demonstrations: the ``Demonstrations`` type, collection, save and load.

Introduced in ``notebooks/01_demonstrations.ipynb``.

A demonstration set is a directory with two files:

- ``demos.npz``: ``observations`` (sum_i (T_i + 1), *state_shape) — all trajectories end to
  end —, ``lengths`` (num_demos,) the T_i, and ``actions`` (sum_i T_i,) the expert's actions,
  which only the learning-from-demonstration baselines (GAIL, BC, SQIL) may use;
- ``metadata.json``: task, coverage and environment parameters, seed, expert, the command that
  made it, package and dependency versions, counts and the sha256 of the arrays.

The zip is written with fixed timestamps, so the same command writes the same bytes.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

from goalprox_tutorial.artifacts import atomic_write, versions
from goalprox_tutorial.experts import (
    bfs_expert_actions,
    fetch_pick_expert_actions,
    fetch_push_expert_actions,
    maze_expert_actions,
    shortest_distances,
)
from goalprox_tutorial.tasks import get_task, make_env

FORMAT = "goalprox_tutorial.demos/1"
ARRAYS_FILE = "demos.npz"
METADATA_FILE = "metadata.json"
_REQUIRED_METADATA = ("task", "params", "state_shape", "num_demos", "sha256")


class DemoFileError(ValueError):
    """A demonstration file that is missing a part, truncated, corrupt or for another task."""


@dataclass(frozen=True)
class Demonstrations:
    """Expert trajectories of states, ``observations[i]`` of shape (T_i + 1, *state_shape).

    ``actions[i]`` (T_i,) are kept for the learning-from-demonstration baselines only;
    learning-from-observation methods get ``without_actions()``.
    """

    observations: list[np.ndarray]
    actions: list[np.ndarray] | None
    metadata: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.observations)

    @property
    def task(self) -> str:
        return self.metadata["task"]

    @property
    def lengths(self) -> np.ndarray:
        """Number of transitions T_i of each trajectory, shape (num_demos,)."""
        return np.array([len(o) - 1 for o in self.observations], dtype=np.int64)

    @property
    def state_shape(self) -> tuple[int, ...]:
        return tuple(self.observations[0].shape[1:])

    @property
    def num_transitions(self) -> int:
        return int(self.lengths.sum())

    def without_actions(self) -> Demonstrations:
        """The same trajectories with the actions removed (what LfO methods may see)."""
        return replace(self, actions=None)


# --- collection -------------------------------------------------------------------------------


MAZE_EXPERT_NOISE = 0.5  # std of the Gaussian action noise of the MAZE2D expert (authors' code)


def _expert(task: str, env: Any, seed: int) -> tuple[Callable[[np.ndarray], np.ndarray], dict[str, Any]]:
    """The expert of ``task`` for the freshly reset batch ``env``: a function obs -> actions for
    every copy, and its description for the metadata."""
    rng = np.random.default_rng(seed)
    if task == "navigation":
        distances = shortest_distances(env.walls, env.goal)  # the first episodes' layouts
        return (lambda obs: bfs_expert_actions(distances, env.agent, rng)), {"expert": "bfs_shortest_path"}
    if task == "maze2d":
        return (lambda obs: maze_expert_actions(obs, MAZE_EXPERT_NOISE, rng)), {
            "expert": "cell_shortest_path_pd_waypoints",
            "expert_noise": MAZE_EXPERT_NOISE,
        }
    if task == "fetch_push":
        return fetch_push_expert_actions, {"expert": "scripted_push_from_behind"}
    if task == "fetch_pick":
        return fetch_pick_expert_actions, {"expert": "scripted_grasp_and_carry"}
    raise ValueError(f"no expert for task {task!r}")


def _first_episodes(
    env: Any, act: Callable[[np.ndarray], np.ndarray], obs: np.ndarray
) -> tuple[list[np.ndarray], list[np.ndarray], np.ndarray]:
    """Play the current episode of every copy of ``env`` to its end with ``act``: the states
    (T_i + 1, *state) and actions (T_i, ...) of each, and whether it reached the goal (N,)."""
    n = len(obs)
    observations, actions = [obs], []
    finished = np.zeros(n, dtype=bool)
    succeeded = np.zeros(n, dtype=bool)
    lengths = np.zeros(n, dtype=np.int64)
    while not finished.all():
        action = act(obs)
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated | truncated
        expand = done.reshape((-1,) + (1,) * (obs.ndim - 1))
        observations.append(np.where(expand, info["final_obs"], obs) if done.any() else obs)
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
    task: str, num_demos: int, seed: int, coverage: float = 1.0, max_steps: int | None = None, noise: float = 1.0
) -> Demonstrations:
    """Collect ``num_demos`` successful expert demonstrations of ``task`` at ``coverage``
    (NAVIGATION, MAZE2D) or noise factor ``noise`` (FETCH; the paper's demonstrations use 1).

    Episodes are the first episode of environment seeds ``seed, seed + 1, ...``, played
    ``num_demos`` at a time in one batched environment; only episodes that reach the goal are
    kept, in seed order, until there are ``num_demos`` (NAVIGATION's BFS expert is optimal, so
    there a failure is an error). Every trajectory ends at its goal.
    """
    spec = get_task(task)
    if num_demos < 1:
        raise ValueError(f"num_demos must be at least 1, got {num_demos}")
    max_steps = spec.default_max_steps if max_steps is None else max_steps
    knob = {"coverage": coverage} if spec.knob == "coverage" else {"noise": noise}
    env = make_env(task, num_envs=num_demos, max_steps=max_steps, **knob, **spec.demo_params)
    kept_obs: list[np.ndarray] = []
    kept_actions: list[np.ndarray] = []
    played = 0
    while len(kept_obs) < num_demos:
        obs, _ = env.reset(seed=seed + played)
        act, expert = _expert(task, env, seed + played)
        observations, actions, succeeded = _first_episodes(env, act, obs)
        if task == "navigation" and not succeeded.all():
            raise RuntimeError("the expert failed to reach a goal within the time limit")
        kept_obs += [o for o, ok in zip(observations, succeeded) if ok]
        kept_actions += [a for a, ok in zip(actions, succeeded) if ok]
        played += num_demos
        if played >= 10 * num_demos and len(kept_obs) < num_demos:
            raise RuntimeError(f"the expert reached the goal in only {len(kept_obs)} of {played} episodes")
    metadata = {
        "task": task,
        "params": env.params,
        "seed": int(seed),
        **expert,
        "episodes_played": played,
        "state_layout": list(spec.state_layout),
        "command": (
            f"python -m goalprox_tutorial demos --task {task} --{spec.knob} {next(iter(knob.values())):g} "
            f"--num-demos {num_demos} --seed {seed}"
            + ("" if max_steps == spec.default_max_steps else f" --max-steps {max_steps}")
        ),
    }
    return Demonstrations(kept_obs[:num_demos], kept_actions[:num_demos], metadata)


# --- save and load ----------------------------------------------------------------------------


def _to_arrays(demos: Demonstrations) -> dict[str, np.ndarray]:
    arrays = {
        "observations": np.concatenate(demos.observations),
        "lengths": demos.lengths,
    }
    if demos.actions is not None:
        actions = np.concatenate(demos.actions)
        # discrete actions as int64, continuous ones as float32
        arrays["actions"] = actions.astype(np.int64 if np.issubdtype(actions.dtype, np.integer) else np.float32)
    return arrays


def arrays_sha256(arrays: dict[str, np.ndarray]) -> str:
    """sha256 over the names, dtypes, shapes and bytes of ``arrays``, in sorted name order."""
    digest = hashlib.sha256()
    for name in sorted(arrays):
        array = np.ascontiguousarray(arrays[name])
        digest.update(f"{name}|{array.dtype.str}|{array.shape}|".encode())
        digest.update(array.tobytes())
    return digest.hexdigest()


def _npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """A compressed .npz archive, byte-for-byte reproducible (fixed timestamps, fixed order)."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for name, array in arrays.items():
            member = io.BytesIO()
            np.lib.format.write_array(member, np.ascontiguousarray(array), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            archive.writestr(info, member.getvalue())
    return buffer.getvalue()


def save_demos(demos: Demonstrations, directory: str | os.PathLike) -> Path:
    """Write ``demos`` to ``directory/demos.npz`` and ``directory/metadata.json``; returns the dir."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    arrays = _to_arrays(demos)
    metadata = {
        "format": FORMAT,
        **demos.metadata,
        "state_shape": list(demos.state_shape),
        "num_demos": len(demos),
        "num_transitions": demos.num_transitions,
        "has_actions": demos.actions is not None,
        "sha256": arrays_sha256(arrays),
        "versions": versions(),
    }
    # Arrays first: metadata carries their hash, so a crash in between is detected on load.
    atomic_write(directory / ARRAYS_FILE, _npz_bytes(arrays))
    atomic_write(directory / METADATA_FILE, (json.dumps(metadata, indent=2) + "\n").encode())
    return directory


def load_demos(path: str | os.PathLike, task: str | None = None) -> Demonstrations:
    """Load the demonstration set in directory ``path`` (as written by ``save_demos``).

    With ``task`` the set must be for that task (and have its state shape). Raises
    ``FileNotFoundError`` for a missing set and ``DemoFileError`` for a truncated, corrupt or
    mismatched one; never unpickles anything.
    """
    directory = Path(path)
    hint = "make one with: python -m goalprox_tutorial demos --task ... --out DIR"
    for name in (METADATA_FILE, ARRAYS_FILE):
        if not (directory / name).is_file():
            raise FileNotFoundError(f"no demonstration set at {directory}: expected {directory / name} ({hint})")
    try:
        metadata = json.loads((directory / METADATA_FILE).read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise DemoFileError(f"{directory / METADATA_FILE} is not valid JSON: {error}") from None
    if not isinstance(metadata, dict) or metadata.get("format") != FORMAT:
        raise DemoFileError(f"{directory / METADATA_FILE} is not a {FORMAT} metadata file")
    missing = [key for key in _REQUIRED_METADATA if key not in metadata]
    if missing:
        raise DemoFileError(f"{directory / METADATA_FILE} lacks {missing}")
    if task is not None and metadata["task"] != task:
        raise DemoFileError(f"{directory} holds demonstrations for task {metadata['task']!r}, expected {task!r}")
    try:
        spec = get_task(metadata["task"])
    except ValueError as error:
        raise DemoFileError(f"{directory}: {error}") from None
    try:
        archive = np.load(directory / ARRAYS_FILE, allow_pickle=False)
        if not isinstance(archive, np.lib.npyio.NpzFile):
            raise DemoFileError(f"{directory / ARRAYS_FILE} is a bare array, expected an .npz archive")
        with archive:
            arrays = {name: archive[name] for name in archive.files}
    except DemoFileError:
        raise
    except Exception as error:  # zip, zlib, header parsing, pickle refusal: all mean "unreadable"
        raise DemoFileError(f"{directory / ARRAYS_FILE} is truncated or corrupt: {error!r}") from None
    if not {"observations", "lengths"} <= set(arrays):
        raise DemoFileError(f"{directory / ARRAYS_FILE} lacks 'observations' or 'lengths'")
    if arrays_sha256(arrays) != metadata["sha256"]:
        raise DemoFileError(
            f"{directory / ARRAYS_FILE} does not match the sha256 in {METADATA_FILE}: "
            "the arrays were changed, truncated or belong to another set"
        )
    expected_shape = tuple(spec.state_shape)
    observations, lengths = arrays["observations"], arrays["lengths"]
    if tuple(observations.shape[1:]) != expected_shape or tuple(metadata["state_shape"]) != expected_shape:
        raise DemoFileError(
            f"{directory}: states of shape {observations.shape[1:]}, expected {expected_shape} "
            f"for task {metadata['task']!r}"
        )
    if observations.shape[0] != (lengths + 1).sum() or len(lengths) != metadata["num_demos"]:
        raise DemoFileError(f"{directory}: lengths do not add up to the stored observations")
    splits = np.cumsum(lengths + 1)[:-1]
    actions = None
    if "actions" in arrays:
        actions = np.split(arrays["actions"], np.cumsum(lengths)[:-1])
    return Demonstrations(np.split(observations, splits), actions, metadata)
