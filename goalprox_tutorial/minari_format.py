"""Demonstrations as Minari datasets (the Farama Foundation's format for offline-RL data).

``save_minari(demos, DIR)`` (the CLI: ``python -m goalprox_tutorial demos ... --format minari --out DIR``)
writes a demonstration set as a Minari dataset in ``DIR``, laid out as Minari lays out its own:
``DIR/data/metadata.json`` and ``DIR/data/main_data.hdf5`` (Minari's default HDF5 storage, states
stored raw: no JPEG encoding). ``load_demos(DIR)`` (``demo_files.load_demos``, which hands a Minari dataset
to ``load_minari``) reads it back as ``Demonstrations``; ``minari.MinariDataset("DIR/data")`` opens it
directly, and with ``DIR = $MINARI_DATASETS_PATH/<dataset_id>`` so does ``minari.load_dataset(dataset_id)``.
Nothing is downloaded: the dataset is local.

Each demonstration is one Minari episode: ``observations`` (T_i + 1, *state) -- s_0 ... s_T, the goal
state last --, ``actions`` (T_i, ...) the expert's, ``terminations`` True at the last step (every
demonstration ends at its goal), ``truncations`` False, ``rewards`` 0 (demonstrations for learning
from observation record no reward). A set without actions stores zeros in their place (Minari needs
an action per step) and ``has_actions: false``, so they are read back as ``None``. The dataset's
``env_spec`` is the task's registered env with the set's parameters
(``gymnasium.make("goalprox_tutorial/Navigation-v0", coverage=0.25, max_steps=50)``: ``dataset.
recover_environment()``), its ``eval_env_spec`` the env the package evaluates in (100% coverage;
FETCH, ANT, HAND at the set's noise). The package's own metadata (task, params, expert, command,
the arrays' ``sha256``, ``metadata_sha256``, versions: what ``save_demos`` writes) is kept whole
under the ``goalprox_tutorial`` key of Minari's metadata, so ``load_minari`` checks the content as
``load_demos`` checks an ``.npz`` set: both hashes, shapes, lengths, actions, the task's encoding.
A Minari dataset recorded elsewhere from one of the registered envs (e.g. with ``minari.DataCollector``)
is read as well: its task from the env spec, its parameters from the env it rebuilds, its actions kept.
"""

from __future__ import annotations

import inspect
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from goalprox_tutorial import demo_files
from goalprox_tutorial.artifacts import versions
from goalprox_tutorial.demo_files import DemoFileError, Demonstrations
from goalprox_tutorial.registration import env_id, task_of
from goalprox_tutorial.tasks import get_task, make_single_env

DATA_DIR = "data"  # Minari's layout: <dataset directory>/data/{metadata.json, main_data.hdf5}
PACKAGE_KEY = "goalprox_tutorial"  # the package's metadata (JSON text) inside Minari's metadata.json
DATA_FORMAT = "hdf5"  # Minari's default storage (h5py)


def data_dir(path: str | os.PathLike) -> Path | None:
    """The Minari data directory of ``path`` (``path/data``, or ``path`` itself if it is one), or None
    if ``path`` holds no Minari dataset (e.g. an ``.npz`` demonstration set)."""
    path = Path(path)
    for candidate in (path / DATA_DIR, path):
        try:
            metadata = json.loads((candidate / "metadata.json").read_text())
        except (OSError, ValueError):
            continue
        if isinstance(metadata, dict) and "minari_version" in metadata and "data_format" in metadata:
            return candidate
    return None


def is_minari_dataset(path: str | os.PathLike) -> bool:
    """Whether ``path`` holds a Minari dataset (``data_dir``)."""
    return data_dir(path) is not None


def default_dataset_id(metadata: dict[str, Any]) -> str:
    """``goalprox_tutorial/<task>/<knob><value>-v0`` of a set's metadata, e.g.
    ``goalprox_tutorial/navigation/coverage0_25-v0`` (Minari's ids allow no dots)."""
    spec = get_task(metadata["task"])
    value = metadata.get("params", {}).get(spec.knob)
    setting = "" if value is None else f"/{spec.knob}{value:g}".replace(".", "_")
    return f"goalprox_tutorial/{spec.name}{setting}-v0"


def env_kwargs(task: str, params: dict[str, Any]) -> dict[str, Any]:
    """The keyword arguments of ``gymnasium.make(env_id(task), ...)`` among a set's environment
    ``params`` (those the task's single env takes; the rest, e.g. NAVIGATION's ``coverage_seed``, are
    the module's constants, which the rebuilt env's ``params`` are checked against)."""
    accepted = set(inspect.signature(get_task(task).make_single).parameters) - {"render_mode"}
    return {key: value for key, value in params.items() if key in accepted}


def _env_spec(task: str, kwargs: dict[str, Any]) -> gym.envs.registration.EnvSpec:
    spec = gym.spec(env_id(task))
    return gym.envs.registration.EnvSpec(
        id=spec.id,
        entry_point=spec.entry_point,
        vector_entry_point=spec.vector_entry_point,
        max_episode_steps=spec.max_episode_steps,
        kwargs={**spec.kwargs, **kwargs},
    )


def _package_metadata(demos: Demonstrations, arrays: dict[str, np.ndarray]) -> dict[str, Any]:
    """The metadata ``save_demos`` writes beside the arrays (hashes included)."""
    metadata = {
        "format": demo_files.FORMAT,
        **{key: value for key, value in demos.metadata.items() if key != "metadata_sha256"},
        "state_shape": list(demos.state_shape),
        "num_demos": len(demos),
        "num_transitions": demos.num_transitions,
        "has_actions": demos.actions is not None,
        "sha256": demo_files.arrays_sha256(arrays),
        "versions": versions(),
    }
    metadata = json.loads(json.dumps(metadata))
    metadata["metadata_sha256"] = demo_files.metadata_sha256(metadata)
    return metadata


def save_minari(demos: Demonstrations, directory: str | os.PathLike, dataset_id: str | None = None) -> Path:
    """Write ``demos`` (of one of the package's tasks) as a Minari dataset in ``directory`` (its data
    in ``directory/data``, written to a temporary directory first and moved into place); returns
    ``directory``. ``dataset_id`` defaults to ``default_dataset_id``. Refuses a ``directory`` that
    already holds a dataset (Minari never overwrites one)."""
    import minari
    from minari.data_collector import EpisodeBuffer
    from minari.dataset.minari_storage import MinariStorage

    check_target(directory)
    directory = Path(directory)
    target = directory / DATA_DIR
    spec = get_task(demos.task)
    kwargs = env_kwargs(spec.name, demos.metadata.get("params", {}))
    env = make_single_env(spec.name, **kwargs)  # the spaces, and a check that the kwargs rebuild the set's env
    as_json = lambda value: json.loads(json.dumps(value))  # noqa: E731  (tuples as lists, as stored)
    if "params" in demos.metadata and as_json(env.params) != as_json(demos.metadata["params"]):
        raise ValueError(
            f"the set's params {demos.metadata['params']} are not those of gymnasium.make({env_id(spec.name)!r}, "
            f"**{kwargs}) ({env.params}): its env could not be recovered from the dataset"
        )
    # where the package evaluates: without the demonstrations' own settings (stopping at the goal), at 100% coverage
    evaluation = {key: value for key, value in kwargs.items() if key not in spec.demo_params}
    evaluation.update({"coverage": 1.0} if spec.knob == "coverage" else {})
    arrays = demo_files._to_arrays(demos)
    metadata = _package_metadata(demos, arrays)
    dataset_id = default_dataset_id(metadata) if dataset_id is None else dataset_id
    minari.dataset.minari_dataset.parse_dataset_id(dataset_id)  # a clear error for a malformed id
    directory.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=".minari-", dir=directory))
    try:
        storage = MinariStorage.new(
            staging,
            observation_space=env.observation_space,
            action_space=env.action_space,
            env_spec=_env_spec(spec.name, kwargs),
            data_format=DATA_FORMAT,
            jpeg_encoding=False,  # states exactly as collected
        )
        storage.update_metadata(
            {
                "dataset_id": dataset_id,
                "minari_version": minari.__version__,
                "algorithm_name": str(metadata.get("expert", "expert")),
                "author": {"goalprox_tutorial"},
                "description": (
                    f"Expert demonstrations of the goalprox_tutorial task {spec.name} ({spec.knob} "
                    f"{demos.metadata.get('params', {}).get(spec.knob)}): states s_0..s_T ending at the goal, "
                    f"the expert's actions{'' if demos.actions is not None else ' (none: zeros)'}, no rewards (zeros). "
                    f"Made with: {metadata.get('command', 'goalprox_tutorial.minari_format.save_minari')}"
                ),
                "eval_env_spec": _env_spec(spec.name, evaluation).to_json(),
                PACKAGE_KEY: json.dumps(metadata, sort_keys=True),
            }
        )
        shape, dtype = spec.action_space.shape, arrays_dtype(spec)
        actions = demos.actions or [np.zeros((len(o) - 1, *shape), dtype) for o in demos.observations]
        storage.update_episodes(
            EpisodeBuffer(
                id=i,
                observations=np.asarray(observations),
                actions=np.asarray(acts).astype(arrays_dtype(spec), copy=False),
                rewards=np.zeros(len(observations) - 1),
                terminations=np.arange(1, len(observations)) == len(observations) - 1,
                truncations=np.zeros(len(observations) - 1, dtype=bool),
            )
            for i, (observations, acts) in enumerate(zip(demos.observations, actions))
        )
        os.replace(staging, target)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return directory


def arrays_dtype(spec: Any) -> type:
    """The dtype actions are stored with: int64 for a discrete task, float32 for a continuous one (as ``.npz``)."""
    return np.int64 if spec.discrete else np.float32


def load_minari(path: str | os.PathLike, task: str | None = None) -> Demonstrations:
    """The demonstrations of the Minari dataset in ``path`` (``path/data`` or the data directory),
    checked as ``demos.load_demos`` checks an ``.npz`` set (raises ``DemoFileError``, one line naming
    the dataset). With ``task`` the set must be for that task."""
    import minari

    data = data_dir(path)
    if data is None:
        raise FileNotFoundError(f"no Minari dataset at {path}: expected {Path(path) / DATA_DIR / 'metadata.json'}")
    try:
        dataset = minari.MinariDataset(data)
        raw = dataset.storage.metadata
        episodes = list(dataset.iterate_episodes())
    except Exception as error:  # a truncated HDF5 file, a metadata.json Minari cannot read
        raise DemoFileError(f"{data}: not a readable Minari dataset: {error!r}") from None
    if PACKAGE_KEY in raw:
        try:
            metadata = json.loads(raw[PACKAGE_KEY])
        except (TypeError, ValueError) as error:
            raise DemoFileError(f"{data}: the {PACKAGE_KEY} metadata is not valid JSON: {error}") from None
        if not isinstance(metadata, dict) or metadata.get("format") != demo_files.FORMAT:
            raise DemoFileError(f"{data}: the {PACKAGE_KEY} metadata is not {demo_files.FORMAT} metadata")
    else:  # recorded elsewhere from a registered env: what the env spec says
        metadata = _foreign_metadata(data, dataset)
    missing = [key for key in ("task", "params", "state_shape", "num_demos") if key not in metadata]
    if missing:
        raise DemoFileError(f"{data}: the {PACKAGE_KEY} metadata lacks {missing}")
    spec = demo_files.demonstrated_task(data, metadata, task)
    observations = [np.asarray(episode.observations) for episode in episodes]
    has_actions = bool(metadata.get("has_actions", True))
    actions = [np.asarray(episode.actions) for episode in episodes] if has_actions else None
    if not observations:
        raise DemoFileError(f"{data}: the dataset holds no episodes")
    shapes = {o.shape[1:] for o in observations}
    if shapes != {tuple(spec.state_shape)} or tuple(metadata["state_shape"]) != tuple(spec.state_shape):
        raise DemoFileError(f"{data}: states of shape {sorted(shapes)}, expected {spec.state_shape} for {spec.name!r}")
    lengths = np.array([len(o) - 1 for o in observations], dtype=np.int64)
    demos = Demonstrations(observations, actions, metadata)
    arrays = demo_files._to_arrays(demos)
    if "sha256" in metadata and demo_files.arrays_sha256(arrays) != metadata["sha256"]:
        raise DemoFileError(f"{data}: the states or actions do not match the sha256 in its {PACKAGE_KEY} metadata")
    if "metadata_sha256" in metadata and demo_files.metadata_sha256(metadata) != metadata["metadata_sha256"]:
        raise DemoFileError(f"{data}: the {PACKAGE_KEY} metadata does not match its metadata_sha256 (edited)")
    if len(lengths) != metadata["num_demos"]:
        raise DemoFileError(f"{data}: {len(lengths)} episodes, metadata says num_demos={metadata['num_demos']}")
    demo_files._check_lengths(data, lengths, metadata)
    demo_files._check_actions(data, arrays.get("actions"), lengths, metadata, spec)
    demo_files._check_states(data, arrays["observations"], lengths, spec)
    return demos


def _foreign_metadata(data: Path, dataset: Any) -> dict[str, Any]:
    """The metadata of a Minari dataset without the package's own: task and params from its env spec."""
    if dataset.env_spec is None:
        raise DemoFileError(f"{data}: neither {PACKAGE_KEY} metadata nor an env spec to tell its task")
    try:
        task = task_of(dataset.env_spec)
        params = gym.make(dataset.env_spec).unwrapped.params
    except (ValueError, gym.error.Error) as error:
        raise DemoFileError(f"{data}: {error}") from None
    spec = get_task(task)
    return {
        "task": task,
        "params": params,
        "state_shape": list(spec.state_shape),
        "num_demos": int(dataset.total_episodes),
        "has_actions": True,
        "state_layout": list(spec.layout_for(params)),
        "dataset_id": dataset.id,
        "source": "minari",
    }


def check_target(directory: str | os.PathLike) -> None:
    """Raise ``FileExistsError`` if ``directory`` already holds a Minari dataset (``save_minari`` would refuse it)."""
    target = Path(directory) / DATA_DIR
    if target.exists():
        raise FileExistsError(f"{target} exists: a Minari dataset is never overwritten; choose another --out")


demo_files.OTHER_FORMATS.append((is_minari_dataset, load_minari))  # load_demos reads Minari datasets
