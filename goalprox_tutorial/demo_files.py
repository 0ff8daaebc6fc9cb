"""The demonstration files: the ``Demonstrations`` type, the package's format, ``save_demos`` and
``load_demos`` with its checks (collection: ``demos.py``, which every name here is imported from;
Minari datasets: ``minari_format.py``).

A demonstration set is a directory with two files:

- ``demos.npz``: ``observations`` (sum_i (T_i + 1), *state_shape) — all trajectories end to
  end —, ``lengths`` (num_demos,) the T_i, and ``actions`` (sum_i T_i,) the expert's actions,
  which only the learning-from-demonstration baselines (GAIL, BC, SQIL) may use;
- ``metadata.json``: task, coverage and environment parameters, seed, expert, the command that
  made it, package and dependency versions, counts, the sha256 of the arrays (``sha256``) and
  the sha256 of the metadata itself (``metadata_sha256``, over every other entry: so the
  environment ``params`` a set is used with cannot be edited unnoticed).

The zip is written with fixed timestamps, so the same command writes the same bytes.

``load_demos`` checks a set before it returns it: files, format, task, both hashes, shapes, and
the content -- every trajectory has at least one transition, one action per transition (or no
actions at all, as ``has_actions`` says), states finite, and the task's own encoding where it has
one (NAVIGATION: one-hot cells, see ``tasks.navigation.first_invalid_state``). The committed
sets made before ``metadata_sha256`` existed have no such entry: their metadata is checked against
``compat.LEGACY_METADATA_SHA256``; for any other set without the entry it cannot be checked.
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
from goalprox_tutorial.compat import recorded_metadata_sha256
from goalprox_tutorial.tasks import TaskSpec, get_task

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


def metadata_sha256(metadata: dict[str, Any]) -> str:
    """sha256 of ``metadata`` (as JSON: sorted keys, no spaces) without its own ``metadata_sha256``
    entry: it covers ``task``, ``params``, the counts, the arrays' ``sha256`` and the rest."""
    content = {key: value for key, value in metadata.items() if key != "metadata_sha256"}
    text = json.dumps(content, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return hashlib.sha256(text.encode()).hexdigest()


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
        **{key: value for key, value in demos.metadata.items() if key != "metadata_sha256"},
        "state_shape": list(demos.state_shape),
        "num_demos": len(demos),
        "num_transitions": demos.num_transitions,
        "has_actions": demos.actions is not None,
        "sha256": arrays_sha256(arrays),
        "versions": versions(),
    }
    metadata = json.loads(json.dumps(metadata))  # as it will be read back (tuples as lists)
    metadata["metadata_sha256"] = metadata_sha256(metadata)
    # Arrays first: metadata carries their hash, so a crash in between is detected on load.
    atomic_write(directory / ARRAYS_FILE, _npz_bytes(arrays))
    atomic_write(directory / METADATA_FILE, (json.dumps(metadata, indent=2) + "\n").encode())
    return directory


def _regenerate_hint(directory: Path) -> str:
    """How to write the arrays of the set whose ``metadata.json`` alone is in ``directory``."""
    try:
        command = json.loads((directory / METADATA_FILE).read_text())["command"]
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError):
        return "its metadata.json does not say how it was made"
    return f"its arrays are not committed; regenerate them with: {command} --out {directory}"


# (holds(directory), read(directory, task)) of the other formats load_demos reads; minari_format adds Minari's
OTHER_FORMATS: list[tuple[Callable[[Path], bool], Callable[[Path, str | None], Demonstrations]]] = []


def demonstrated_task(where: Any, metadata: dict[str, Any], task: str | None) -> TaskSpec:
    """The ``TaskSpec`` of a demonstration set's ``metadata["task"]``, checked to be ``task`` (None:
    any); a ``DemoFileError`` naming ``where`` otherwise."""
    if task is not None and metadata["task"] != task:
        raise DemoFileError(f"{where} holds demonstrations for task {metadata['task']!r}, expected {task!r}")
    try:
        return get_task(metadata["task"])
    except ValueError as error:
        raise DemoFileError(f"{where}: {error}") from None


def load_demos(path: str | os.PathLike, task: str | None = None) -> Demonstrations:
    """Load the demonstration set in directory ``path`` (as written by ``save_demos``).

    With ``task`` the set must be for that task (and have its state shape). Raises
    ``FileNotFoundError`` for a missing set and ``DemoFileError`` (one line naming the file and,
    for bad content, the trajectory and step) for a truncated, corrupt, edited or mismatched one
    (the checks: module docstring); never unpickles anything. A set in another format is read by
    that format's reader in ``OTHER_FORMATS``: a Minari dataset (``demos --format minari``) by
    ``minari_format.load_minari``, with the same checks.
    """
    directory = Path(path)
    for holds, read in OTHER_FORMATS:  # a Minari dataset (minari_format registers its reader)
        if holds(directory):
            return read(directory, task)
    hint = "make one with: python -m goalprox_tutorial demos --task ... --out DIR"
    if (directory / METADATA_FILE).is_file() and not (directory / ARRAYS_FILE).is_file():
        hint = _regenerate_hint(directory)  # a set whose arrays are not committed (too big): its command makes them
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
    _check_metadata_types(directory / METADATA_FILE, metadata)
    spec = demonstrated_task(directory, metadata, task)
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
    # a metadata.json without a metadata_sha256 entry is checked only where compat records its set (the committed ones)
    recorded = recorded_metadata_sha256(metadata)
    checked = "metadata_sha256" in metadata or recorded is not None
    if checked and metadata_sha256(metadata) != recorded:
        raise DemoFileError(
            f"{directory / METADATA_FILE} does not match its metadata_sha256: an entry (params, task, counts, ...) "
            "was changed after the set was written"
        )
    expected_shape = tuple(spec.state_shape)
    observations, lengths = arrays["observations"], arrays["lengths"]
    if tuple(observations.shape[1:]) != expected_shape or tuple(metadata["state_shape"]) != expected_shape:
        raise DemoFileError(
            f"{directory}: states of shape {observations.shape[1:]}, expected {expected_shape} "
            f"for task {metadata['task']!r}"
        )
    try:  # FETCH: the paper's or the authors' (its params say which)
        layout = spec.layout_for(metadata["params"])
    except ValueError as error:
        raise DemoFileError(f"{directory}: params: {error}") from None
    if "state_layout" in metadata and list(metadata["state_layout"]) != list(layout):
        raise DemoFileError(f"{directory}: states laid out as {metadata['state_layout']}, expected {list(layout)}")
    _check_lengths(directory, lengths, metadata)
    if observations.shape[0] != (lengths + 1).sum() or len(lengths) != metadata["num_demos"]:
        raise DemoFileError(f"{directory}: lengths do not add up to the stored observations")
    _check_actions(directory, arrays.get("actions"), lengths, metadata, spec)
    _check_states(directory, observations, lengths, spec)
    splits = np.cumsum(lengths + 1)[:-1]
    actions = None
    if "actions" in arrays:
        actions = np.split(arrays["actions"], np.cumsum(lengths)[:-1])
    return Demonstrations(np.split(observations, splits), actions, metadata)


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


# the metadata entries load_demos reads: (check, what save_demos writes there); metadata_sha256 of any other
# value is a mismatch (the hash check)
_METADATA_TYPES: dict[str, tuple[Callable[[Any], bool], str]] = {
    "task": (lambda v: isinstance(v, str), "a task name (a string)"),
    "params": (lambda v: isinstance(v, dict), "an object of environment parameters"),
    "state_shape": (lambda v: isinstance(v, list) and all(_is_int(n) for n in v), "a list of integers"),
    "num_demos": (_is_int, "an integer"),
    "num_transitions": (_is_int, "an integer"),
    "sha256": (lambda v: isinstance(v, str), "a hex string"),
    "has_actions": (lambda v: isinstance(v, bool), "true or false"),
    "state_layout": (lambda v: isinstance(v, list) and all(isinstance(n, str) for n in v), "a list of names"),
}


def _check_metadata_types(path: Path, metadata: dict[str, Any]) -> None:
    """Each entry of ``_METADATA_TYPES`` that ``metadata`` holds is of its type: a ``DemoFileError``
    naming the entry otherwise (not a TypeError from deep inside the checks)."""
    for name, (valid, expected) in _METADATA_TYPES.items():
        if name in metadata and not valid(metadata[name]):
            raise DemoFileError(f"{path}: {name} must be {expected}, got {json.dumps(metadata[name])}")


def _position(lengths: np.ndarray, index: int, states: bool) -> str:
    """``index`` into the concatenated states (``states``) or actions as "trajectory i, state t"."""
    sizes = lengths + 1 if states else lengths
    trajectory = int(np.searchsorted(np.cumsum(sizes), index, side="right"))
    step = index - int(np.cumsum(sizes)[trajectory - 1]) if trajectory else index
    return f"trajectory {trajectory}, {'state' if states else 'action'} {step}"


def _check_lengths(directory: Path, lengths: np.ndarray, metadata: dict[str, Any]) -> None:
    """``lengths`` (num_demos,): integers >= 1, as many as ``num_demos``, summing to ``num_transitions``."""
    if lengths.ndim != 1 or lengths.dtype.kind not in "iu":
        raise DemoFileError(
            f"{directory}: lengths must be integers of shape (num_demos,), got {lengths.dtype} {lengths.shape}"
        )
    if len(lengths) == 0:
        raise DemoFileError(f"{directory}: the set holds no trajectories (lengths is empty)")
    if lengths.min() < 1:
        i = int(np.argmin(lengths))
        raise DemoFileError(
            f"{directory}: trajectory {i} has length {lengths[i]}; every trajectory needs >= 1 transition"
        )
    if "num_transitions" in metadata and int(lengths.sum()) != metadata["num_transitions"]:
        raise DemoFileError(
            f"{directory}: lengths add up to {int(lengths.sum())} transitions, "
            f"metadata says num_transitions={metadata['num_transitions']}"
        )


def _check_actions(
    directory: Path, actions: np.ndarray | None, lengths: np.ndarray, metadata: dict[str, Any], spec: Any
) -> None:
    """One action per transition, (sum T_i,) integers in the task's range or (sum T_i, action_dim)
    finite floats; none at all where ``has_actions`` is False."""
    has_actions = metadata.get("has_actions", actions is not None)
    if has_actions != (actions is not None):
        stored = "holds actions" if actions is not None else "holds no actions"
        raise DemoFileError(f"{directory}: {ARRAYS_FILE} {stored} but metadata says has_actions={has_actions}")
    if actions is None:
        return
    count = int(lengths.sum())
    shape = (count, *spec.action_space.shape)
    if actions.shape != shape:
        raise DemoFileError(
            f"{directory}: actions of shape {actions.shape}, expected {shape} (one per transition of lengths)"
        )
    if spec.discrete:
        if actions.dtype.kind not in "iu":
            raise DemoFileError(f"{directory}: actions must be integers for task {spec.name!r}, got {actions.dtype}")
        bad = (actions < 0) | (actions >= spec.num_actions)
        allowed = f"in 0..{spec.num_actions - 1}"
    else:
        if actions.dtype.kind != "f":
            raise DemoFileError(f"{directory}: actions must be floats for task {spec.name!r}, got {actions.dtype}")
        bad = ~np.isfinite(actions).reshape(count, -1).all(axis=1)
        allowed = "finite"
    if bad.any():
        i = int(np.argmax(bad))
        shown = " ".join(str(actions[i]).split())
        raise DemoFileError(f"{directory}: {_position(lengths, i, False)} is {shown}, expected {allowed}")


def _check_states(directory: Path, observations: np.ndarray, lengths: np.ndarray, spec: Any) -> None:
    """Numeric and finite states, and the task's encoding (``TaskSpec.first_invalid_state``)."""
    if observations.dtype.kind not in "iuf":
        raise DemoFileError(f"{directory}: states must be numbers, got dtype {observations.dtype}")
    if observations.dtype.kind == "f":
        finite = np.isfinite(observations).reshape(len(observations), -1).all(axis=1)
        if not finite.all():
            i = int(np.argmin(finite))
            raise DemoFileError(f"{directory}: {_position(lengths, i, True)} is not finite (NaN or inf)")
    if spec.first_invalid_state is not None:
        final = np.zeros(len(observations), dtype=bool)
        final[np.cumsum(lengths + 1) - 1] = True
        invalid = spec.first_invalid_state(observations, final)
        if invalid is not None:
            i, reason = invalid
            raise DemoFileError(f"{directory}: {_position(lengths, i, True)}: {reason}")
