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
from typing import Any

import numpy as np

from goalprox_tutorial.artifacts import atomic_write, versions
from goalprox_tutorial.experts import bfs_expert_actions, shortest_distances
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


def collect_demos(
    task: str, num_demos: int, seed: int, coverage: float = 1.0, max_steps: int | None = None
) -> Demonstrations:
    """Collect ``num_demos`` expert demonstrations of ``task`` at ``coverage``.

    Demonstration ``i`` is the first episode of environment seed ``seed + i``: all of them are
    played at once in one batched environment. Every trajectory ends at its goal (the expert is
    optimal, so a truncated episode is an error, not a demonstration).
    """
    spec = get_task(task)
    if num_demos < 1:
        raise ValueError(f"num_demos must be at least 1, got {num_demos}")
    max_steps = spec.default_max_steps if max_steps is None else max_steps
    env = make_env(task, num_envs=num_demos, coverage=coverage, max_steps=max_steps)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)  # breaks ties between equally short paths
    distances = shortest_distances(env.walls, env.goal)

    observations, actions = [obs], []
    finished = np.zeros(num_demos, dtype=bool)
    lengths = np.zeros(num_demos, dtype=np.int64)
    while not finished.all():
        action = bfs_expert_actions(distances, env.agent, rng)
        obs, _, terminated, truncated, info = env.step(action)
        done = (terminated | truncated).reshape((-1,) + (1,) * (obs.ndim - 1))
        observations.append(np.where(done, info["final_obs"], obs) if done.any() else obs)
        actions.append(action)
        if (truncated & ~finished).any():
            raise RuntimeError("the expert failed to reach a goal within the time limit")
        lengths[terminated & ~finished] = len(actions)
        finished |= terminated
    stacked_obs = np.stack(observations, axis=1)  # (num_demos, max T + 1, *state_shape)
    stacked_actions = np.stack(actions, axis=1)
    metadata = {
        "task": task,
        "params": env.params,
        "seed": int(seed),
        "expert": "bfs_shortest_path",
        "command": (
            f"python -m goalprox_tutorial demos --task {task} --coverage {coverage:g} "
            f"--num-demos {num_demos} --seed {seed}"
            + ("" if max_steps == spec.default_max_steps else f" --max-steps {max_steps}")
        ),
    }
    return Demonstrations(
        observations=[stacked_obs[i, : lengths[i] + 1] for i in range(num_demos)],
        actions=[stacked_actions[i, : lengths[i]] for i in range(num_demos)],
        metadata=metadata,
    )


# --- save and load ----------------------------------------------------------------------------


def _to_arrays(demos: Demonstrations) -> dict[str, np.ndarray]:
    arrays = {
        "observations": np.concatenate(demos.observations),
        "lengths": demos.lengths,
    }
    if demos.actions is not None:
        arrays["actions"] = np.concatenate(demos.actions).astype(np.int64)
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
            raise FileNotFoundError(
                f"no demonstration set at {directory}: expected {directory / name} ({hint})"
            )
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
        raise DemoFileError(
            f"{directory} holds demonstrations for task {metadata['task']!r}, expected {task!r}"
        )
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
