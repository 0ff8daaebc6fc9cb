"""Observation-only demonstrations: the ``Demonstrations`` type, collection, save and load.

Introduced in ``notebooks/01_demonstrations.ipynb``.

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
sets (``data/demos``) have no ``metadata_sha256`` entry: their metadata is checked against
``LEGACY_METADATA_SHA256``; for any other set without the entry it cannot be checked.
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
from gymnasium.vector import AutoresetMode

from goalprox_tutorial.artifacts import atomic_write, versions
from goalprox_tutorial.checks import check_int
from goalprox_tutorial.config import PACKAGE_ROOT, SEED_LIMIT
from goalprox_tutorial.experts import (
    bfs_expert_actions,
    fetch_pick_expert_actions,
    fetch_push_expert_actions,
    maze_expert_actions,
    shortest_distances,
)
from goalprox_tutorial.tasks import TaskSpec, check_knob, fetch, get_task, make_env

FORMAT = "goalprox_tutorial.demos/1"
ANT_EXPERT = PACKAGE_ROOT / "data" / "experts" / "ant_reach"  # a finished task-reward run (data/README.md)
HAND_EXPERT = PACKAGE_ROOT / "data" / "experts" / "hand_rotate"  # a finished ddpg-her run (data/README.md)
TRAINED_EXPERTS = {"ant_reach": ANT_EXPERT, "hand_rotate": HAND_EXPERT}  # the tasks whose expert is a trained policy
ARRAYS_FILE = "demos.npz"
METADATA_FILE = "metadata.json"
_REQUIRED_METADATA = ("task", "params", "state_shape", "num_demos", "sha256")
# metadata_sha256 of the sets committed under data/demos, whose metadata.json has no metadata_sha256 entry,
# by the first 16 hex digits of their arrays' sha256: their params (and every other entry) are checked all the same
LEGACY_METADATA_SHA256 = {
    "75de2be4424894ec": "40992f8a8a20920f6d76d7ca6ea30e146c05d1abf092a26165fef1686d51415c",  # fetch_pick_noise1.0
    "7b4dea1467a2c2b0": "dbeef02ac99bde621ad11abd4db430aa5691fc8fd2d367ea88b16a0a69329686",  # fetch_push_noise1.0
    "d7c69bdceb8b2a82": "4924baffb55f64a237004ac2f3f5b812f894e823ea902566f891af96a0daf2dc",  # maze2d_cov0.25
    "8418b6d120042544": "83a9b0359d624d9970076433608f31e980df91657495d3aebc7413cd469603f3",  # maze2d_cov0.5
    "38a530c97ff829f0": "7eceb2628631b7997932d31ee8c4b7f4b7d8928c05c1519a6ab32dda3d996c8b",  # maze2d_cov0.75
    "8d9fed411f3c7684": "f31d771f14158567fef868064c911e8c7a538eba8e321d27523547463bcea3c0",  # maze2d_cov1.0
    "f0a6c1e9678b8afa": "5b01ef974ac35e89440da6ef3907fa435d5904676a6c9be33fc0b22e5735e2d1",  # navigation_cov0.25
    "51a0105a66125e57": "27eb063ca0656d4b62e99d93050fa855c2296a5ddbd6865b832b65f045f1671c",  # navigation_cov0.5
    "22929636905d48d8": "7ec0c78fd0fcc057e6890ff966802fa0e73f276275355856f94ff1a4b902ca1e",  # navigation_cov0.75
    "1d63b5ea911b45c1": "b4402e323275dab4d0002872c5c3ea2c27a294fd45cbb48566f369353821087a",  # navigation_cov1.0
}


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
    # a metadata.json without a metadata_sha256 entry is checked only where LEGACY_METADATA_SHA256 holds its
    # set (the committed ones)
    recorded = metadata.get("metadata_sha256", LEGACY_METADATA_SHA256.get(str(metadata["sha256"])[:16]))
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
