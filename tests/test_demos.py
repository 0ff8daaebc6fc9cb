"""Demonstrations: the committed sets, collection, save/load round trip, the CLI, and rejection
of missing, truncated, corrupt or mismatched files."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import zipfile

import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from helpers import (
    AGENT,
    COMMITTED_COVERAGES,
    DELTAS,
    GOAL,
    REPO_ROOT,
    WALL,
    check_states,
    committed_dir,
    python_bfs,
    regenerate_demos,
    single_cell,
)

from goalprox_tutorial import collect_demos, load_demos, make_env
from goalprox_tutorial.demos import (
    ARRAYS_FILE,
    FORMAT,
    METADATA_FILE,
    DemoFileError,
    Demonstrations,
    arrays_sha256,
    expert_policy,
    metadata_sha256,
    save_demos,
)
from goalprox_tutorial.experts import bfs_expert_actions, shortest_distances
from goalprox_tutorial.tasks import navigation as nav


@pytest.fixture(scope="module")
def committed():
    return {c: load_demos(committed_dir(c), task="navigation") for c in COMMITTED_COVERAGES}


@pytest.fixture(scope="module")
def small_set(tmp_path_factory):
    """A small demonstration set saved to a fresh directory (a module-wide pristine copy)."""
    directory = tmp_path_factory.mktemp("small") / "set"
    save_demos(collect_demos("navigation", num_demos=6, seed=7, coverage=0.5), directory)
    return directory


@pytest.fixture
def set_copy(small_set, tmp_path):
    """A private copy of ``small_set`` that a test may damage."""
    return shutil.copytree(small_set, tmp_path / "copy")


def _read_npz(path):
    with np.load(path, allow_pickle=False) as archive:
        return {name: archive[name] for name in archive.files}


# --- the committed sets -----------------------------------------------------------------------


@pytest.mark.parametrize("coverage", COMMITTED_COVERAGES)
def test_committed_metadata(committed, coverage):
    demos = committed[coverage]
    meta = demos.metadata
    assert meta["format"] == FORMAT
    assert demos.task == meta["task"] == "navigation"
    assert meta["params"] == {"coverage": coverage, "max_steps": 50, "coverage_seed": 0}
    assert meta["seed"] == 0 and meta["expert"] == "bfs_shortest_path"
    assert meta["command"] == (
        f"python -m goalprox_tutorial demos --task navigation --coverage {coverage:g} --num-demos 250 --seed 0"
    )
    assert len(demos) == meta["num_demos"] == 250
    assert demos.num_transitions == meta["num_transitions"] == demos.lengths.sum()
    assert demos.state_shape == (19, 19, 4)
    assert meta["has_actions"] and demos.actions is not None
    assert [len(a) for a in demos.actions] == demos.lengths.tolist()


@pytest.mark.parametrize("coverage", COMMITTED_COVERAGES)
def test_committed_states_are_valid_and_end_on_the_goal(committed, coverage):
    demos = committed[coverage]
    states = np.concatenate(demos.observations)
    last = np.zeros(len(states), dtype=bool)
    last[np.cumsum(demos.lengths + 1) - 1] = True
    # exactly the last state of every trajectory has the agent on its goal
    check_states(states, agent_on_goal=last)


@pytest.mark.parametrize("coverage", COMMITTED_COVERAGES)
def test_committed_trajectories_are_consistent_with_their_actions(committed, coverage):
    demos = committed[coverage]
    for obs, actions in zip(demos.observations, demos.actions):
        assert len(obs) >= 2
        walls = obs[:, :, :, WALL]
        assert (walls == walls[0]).all(), "walls change within a trajectory"
        goals = {single_cell(s[..., GOAL]) for s in obs}
        assert len(goals) == 1, "the goal moves within a trajectory"
        agents = np.array([single_cell(s[..., AGENT]) for s in obs])
        moves = np.diff(agents, axis=0)
        np.testing.assert_array_equal(moves, [DELTAS[int(a)] for a in actions])
        assert tuple(agents[-1]) == goals.pop()


@pytest.mark.parametrize("coverage", COMMITTED_COVERAGES)
def test_committed_lengths_are_bfs_shortest_distances(committed, coverage):
    demos = committed[coverage]
    for i, obs in enumerate(demos.observations):
        walls = obs[0, ..., WALL].astype(bool)
        start, goal = single_cell(obs[0, ..., AGENT]), single_cell(obs[0, ..., GOAL])
        assert start != goal
        assert demos.lengths[i] == python_bfs(walls, goal)[start], f"demo {i} is not a shortest path"
        assert single_cell(obs[-1, ..., AGENT]) == goal


@pytest.mark.parametrize("coverage", COMMITTED_COVERAGES)
def test_committed_demo_i_is_episode_zero_of_seed_i(committed, coverage):
    first_states = np.stack([o[0] for o in committed[coverage].observations])
    env = make_env("navigation", num_envs=250, coverage=coverage)
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(first_states, obs)


@pytest.mark.parametrize("coverage", COMMITTED_COVERAGES)
def test_committed_starts_and_goals_lie_in_the_coverage_set(committed, coverage):
    allowed = set((nav.ROOM_CELLS[nav.coverage_cells(coverage)] @ [19, 1]).tolist())
    starts = {single_cell(o[0, ..., AGENT]) for o in committed[coverage].observations}
    goals = {single_cell(o[0, ..., GOAL]) for o in committed[coverage].observations}
    assert {19 * r + c for r, c in starts} <= allowed
    assert {19 * r + c for r, c in goals} <= allowed


def test_the_quarter_set_is_really_restricted(committed):
    """The full-coverage demos use cells the 25% demos never see (the holdout is real)."""
    quarter = set((nav.ROOM_CELLS[nav.coverage_cells(0.25)] @ [19, 1]).tolist())
    full_cells = set()
    for o in committed[1.0].observations:
        full_cells |= {19 * r + c for r, c in (single_cell(o[0, ..., AGENT]), single_cell(o[0, ..., GOAL]))}
    assert len(full_cells - quarter) > 100


# --- collection -------------------------------------------------------------------------------


def test_collect_demos_is_deterministic_and_validates():
    a = collect_demos("navigation", num_demos=4, seed=3)
    b = collect_demos("navigation", num_demos=4, seed=3)
    for x, y in zip(a.observations + a.actions, b.observations + b.actions):
        np.testing.assert_array_equal(x, y)
    with pytest.raises(ValueError):
        collect_demos("navigation", num_demos=0, seed=0)
    with pytest.raises(ValueError, match="unknown task"):
        collect_demos("other", num_demos=1, seed=0)
    with pytest.raises(ValueError, match=r"\(0, 1\]"):
        collect_demos("navigation", num_demos=1, seed=0, coverage=0)


def test_a_given_expert_is_built_from_each_freshly_reset_batch():
    calls = []

    def lowest_index_ties(env, seed):  # NAVIGATION's expert needs the batch's layouts
        calls.append(seed)
        distances = shortest_distances(env.walls, env.goal)
        return (lambda obs: bfs_expert_actions(distances, env.agent)), {"expert": "lowest_index_ties"}

    fixed = collect_demos("navigation", num_demos=5, seed=3, expert=lowest_index_ties)
    own = collect_demos("navigation", num_demos=5, seed=3)
    assert calls == [3] and fixed.metadata["expert"] == "lowest_index_ties"
    np.testing.assert_array_equal(fixed.lengths, own.lengths)  # the same episodes, shortest paths both
    assert any(not np.array_equal(x, y) for x, y in zip(fixed.actions, own.actions))  # ties broken otherwise


def test_collection_never_starts_a_second_episode_and_reports_each_batch():
    modes, reports = [], []

    def own_expert(env, seed):
        modes.append(env.metadata["autoreset_mode"])
        return expert_policy("maze2d", env, seed)

    collect_demos("maze2d", num_demos=3, seed=0, max_steps=120, expert=own_expert, report=lambda *r: reports.append(r))
    assert modes and set(modes) == {AutoresetMode.DISABLED}
    assert [played for played, _ in reports] == [3 * (i + 1) for i in range(len(reports))]
    assert reports[-1][1] == 3 and all(kept < 3 for _, kept in reports[:-1])


def test_collect_demos_with_a_too_short_time_limit_fails():
    with pytest.raises(RuntimeError, match="time limit"):
        collect_demos("navigation", num_demos=50, seed=0, max_steps=2)


# --- save and load ----------------------------------------------------------------------------


def test_save_load_round_trip(tmp_path):
    demos = collect_demos("navigation", num_demos=7, seed=21, coverage=0.75)
    assert demos.metadata["command"].endswith("--coverage 0.75 --num-demos 7 --seed 21")
    directory = save_demos(demos, tmp_path / "nested" / "set")
    assert sorted(p.name for p in directory.iterdir()) == [ARRAYS_FILE, METADATA_FILE]
    loaded = load_demos(directory, task="navigation")
    assert isinstance(loaded, Demonstrations) and len(loaded) == 7
    for x, y in zip(demos.observations, loaded.observations):
        assert x.dtype == y.dtype == np.uint8
        np.testing.assert_array_equal(x, y)
    for x, y in zip(demos.actions, loaded.actions):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(demos.lengths, loaded.lengths)
    for key, value in demos.metadata.items():
        assert loaded.metadata[key] == value
    assert loaded.metadata["num_demos"] == 7
    assert loaded.metadata["num_transitions"] == demos.num_transitions
    assert loaded.metadata["state_shape"] == [19, 19, 4]
    assert loaded.metadata["has_actions"] is True
    assert set(loaded.metadata["versions"]) >= {"python", "numpy", "gymnasium", "goalprox_tutorial"}
    # the stored hash is the hash of the stored arrays
    assert loaded.metadata["sha256"] == arrays_sha256(_read_npz(directory / ARRAYS_FILE))

    lfo = loaded.without_actions()
    assert lfo.actions is None and loaded.actions is not None  # a copy, the original is kept
    assert lfo.metadata == loaded.metadata and len(lfo) == 7
    for x, y in zip(lfo.observations, loaded.observations):
        np.testing.assert_array_equal(x, y)

    # a set saved without actions loads without actions
    save_demos(lfo, tmp_path / "lfo")
    assert set(_read_npz(tmp_path / "lfo" / ARRAYS_FILE)) == {"observations", "lengths"}
    reloaded = load_demos(tmp_path / "lfo")
    assert reloaded.actions is None and reloaded.metadata["has_actions"] is False
    np.testing.assert_array_equal(np.concatenate(reloaded.observations), np.concatenate(demos.observations))


def test_saving_twice_writes_the_same_bytes(tmp_path):
    demos = collect_demos("navigation", num_demos=3, seed=1)
    save_demos(demos, tmp_path / "a")
    save_demos(demos, tmp_path / "b")
    assert (tmp_path / "a" / ARRAYS_FILE).read_bytes() == (tmp_path / "b" / ARRAYS_FILE).read_bytes()


def test_cli_regenerates_the_committed_quarter_set_byte_for_byte(tmp_path):
    reference = committed_dir(0.25)
    out = tmp_path / "regen"
    meta = json.loads((reference / METADATA_FILE).read_text())
    args = meta["command"].split()[1:]  # drop "python"
    assert args[:2] == ["-m", "goalprox_tutorial"]
    assert "wrote 250 demonstrations" in regenerate_demos(reference, out, timeout=120)
    assert (out / ARRAYS_FILE).read_bytes() == (reference / ARRAYS_FILE).read_bytes()
    new_meta = json.loads((out / METADATA_FILE).read_text())
    assert "versions" in new_meta
    # the committed metadata.json has no metadata_sha256 entry
    assert new_meta.pop("metadata_sha256") == metadata_sha256(new_meta)
    new_meta.pop("versions"), meta.pop("versions")
    assert new_meta == meta


def test_cli_reports_bad_arguments_cleanly(tmp_path):
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "goalprox_tutorial",
            "demos",
            "--task",
            "navigation",
            "--coverage",
            "1.5",
            "--num-demos",
            "2",
            "--out",
            str(tmp_path / "x"),
        ],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode != 0
    assert "(0, 1]" in result.stderr and "Traceback" not in result.stderr
    assert not (tmp_path / "x").exists()


# --- rejection --------------------------------------------------------------------------------


def test_missing_directory(tmp_path):
    with pytest.raises(FileNotFoundError, match="python -m goalprox_tutorial demos"):
        load_demos(tmp_path / "does-not-exist")


@pytest.mark.parametrize("name", [ARRAYS_FILE, METADATA_FILE])
def test_missing_file(set_copy, name):
    (set_copy / name).unlink()
    with pytest.raises(FileNotFoundError, match=name):
        load_demos(set_copy)


@pytest.mark.parametrize("keep", [0, 10, 0.5, -22, -1])
def test_truncated_arrays(set_copy, keep):
    path = set_copy / ARRAYS_FILE
    data = path.read_bytes()
    cut = int(keep * len(data)) if isinstance(keep, float) else keep
    path.write_bytes(data[:cut])
    with pytest.raises(DemoFileError, match="truncated or corrupt"):
        load_demos(set_copy)


def _rewrite_npz(path, arrays):
    """Write ``arrays`` as a well-formed npz at ``path`` (so only the contents are wrong)."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        for name, array in arrays.items():
            with archive.open(f"{name}.npy", "w") as member:
                np.lib.format.write_array(member, array, allow_pickle=False)


@pytest.mark.parametrize("name", ["observations", "lengths", "actions"])
def test_one_flipped_byte_in_the_arrays(set_copy, name):
    path = set_copy / ARRAYS_FILE
    arrays = _read_npz(path)
    raw = arrays[name].view(np.uint8).reshape(-1)
    raw[len(raw) // 2] ^= 1  # one bit of one byte
    _rewrite_npz(path, arrays)
    with pytest.raises(DemoFileError, match="sha256"):
        load_demos(set_copy)


def test_a_changed_zip_crc_is_caught(set_copy):
    """The zip's own CRC-32 of a member no longer matches its (intact) data."""
    path = set_copy / ARRAYS_FILE
    with zipfile.ZipFile(path) as archive:
        info = archive.getinfo("observations.npy")
    data = bytearray(path.read_bytes())
    crc = info.CRC.to_bytes(4, "little")
    # its central-directory entry: signature, 42 bytes of fields, then the file name
    central = data.rindex(b"PK\x01\x02")
    while data[central + 46 : central + 46 + len(info.filename)] != info.filename.encode():
        central = data.rindex(b"PK\x01\x02", 0, central)
    assert data[central + 16 : central + 20] == crc
    data[central + 16] ^= 0x01
    path.write_bytes(bytes(data))
    with pytest.raises(DemoFileError, match="truncated or corrupt"):
        load_demos(set_copy)


def test_changed_sha256_in_metadata(set_copy):
    path = set_copy / METADATA_FILE
    meta = json.loads(path.read_text())
    meta["sha256"] = ("0" if meta["sha256"][0] != "0" else "1") + meta["sha256"][1:]
    meta["metadata_sha256"] = metadata_sha256(meta)  # a consistent metadata file: only the arrays' hash disagrees
    path.write_text(json.dumps(meta))
    message = f"{path.parent / ARRAYS_FILE} does not match the sha256 in {METADATA_FILE}: the arrays were changed"
    with pytest.raises(DemoFileError, match=re.escape(message)):
        load_demos(set_copy)


def test_arrays_of_another_set(set_copy, tmp_path):
    other = save_demos(collect_demos("navigation", num_demos=6, seed=8, coverage=0.5), tmp_path / "other")
    shutil.copy(other / ARRAYS_FILE, set_copy / ARRAYS_FILE)
    with pytest.raises(DemoFileError, match="sha256"):
        load_demos(set_copy)


@pytest.mark.parametrize("text", ["", "{", "not json", '{"format": "goalprox_tutorial.demos/1",}'])
def test_metadata_not_json(set_copy, text):
    (set_copy / METADATA_FILE).write_text(text)
    with pytest.raises(DemoFileError, match="not valid JSON"):
        load_demos(set_copy)


def test_metadata_not_utf8(set_copy):
    (set_copy / METADATA_FILE).write_bytes(b"\xff\xfe{}")
    with pytest.raises(DemoFileError, match="not valid JSON"):
        load_demos(set_copy)


@pytest.mark.parametrize("content", ["[1, 2]", '"text"', "{}", '{"format": "something/2"}'])
def test_metadata_of_another_format(set_copy, content):
    (set_copy / METADATA_FILE).write_text(content)
    with pytest.raises(DemoFileError, match=FORMAT):
        load_demos(set_copy)


def test_task_mismatch_names_both_tasks(set_copy):
    with pytest.raises(DemoFileError) as error:
        load_demos(set_copy, task="other")
    assert "'navigation'" in str(error.value) and "'other'" in str(error.value)
    with pytest.raises(DemoFileError, match="'other'"):
        load_demos(committed_dir(0.25), task="other")
    assert len(load_demos(set_copy, task="navigation")) == 6


def test_wrong_state_shape(set_copy):
    arrays = _read_npz(set_copy / ARRAYS_FILE)
    arrays["observations"] = arrays["observations"][:, :18]  # (sum, 18, 19, 4)
    _rewrite_npz(set_copy / ARRAYS_FILE, arrays)
    meta = json.loads((set_copy / METADATA_FILE).read_text())
    meta["sha256"] = arrays_sha256(arrays)  # consistent hashes: only the shape is wrong
    meta["metadata_sha256"] = metadata_sha256(meta)
    (set_copy / METADATA_FILE).write_text(json.dumps(meta))
    with pytest.raises(DemoFileError, match="expected"):
        load_demos(set_copy)


def test_lengths_that_do_not_add_up(set_copy):
    arrays = _read_npz(set_copy / ARRAYS_FILE)
    arrays["lengths"] = arrays["lengths"].copy()
    arrays["lengths"][0] += 1
    _rewrite_npz(set_copy / ARRAYS_FILE, arrays)
    meta = json.loads((set_copy / METADATA_FILE).read_text())
    meta["sha256"] = arrays_sha256(arrays)
    meta["metadata_sha256"] = metadata_sha256(meta)
    (set_copy / METADATA_FILE).write_text(json.dumps(meta))
    with pytest.raises(DemoFileError, match="lengths"):
        load_demos(set_copy)


def test_object_arrays_are_never_unpickled(set_copy):
    """np.load must run with allow_pickle=False: an npz holding an object array is refused."""
    path = set_copy / ARRAYS_FILE
    arrays = _read_npz(path)
    arrays["observations"] = np.array([{"payload": 1}, None], dtype=object)
    np.savez(path, **arrays)  # savez pickles object arrays
    with zipfile.ZipFile(path) as archive:
        assert "observations.npy" in archive.namelist()
    with pytest.raises(DemoFileError, match="allow_pickle=False"):
        load_demos(set_copy)


def test_a_pickle_in_place_of_the_npz_is_refused(set_copy):
    import pickle

    (set_copy / ARRAYS_FILE).write_bytes(pickle.dumps({"observations": np.zeros(3)}))
    with pytest.raises(DemoFileError):
        load_demos(set_copy)


# --- corrupt files of every kind become DemoFileError ----------------------------------------


def test_any_single_flipped_byte_is_caught_or_harmless(small_set, set_copy):
    path = set_copy / ARRAYS_FILE
    pristine = (small_set / ARRAYS_FILE).read_bytes()
    reference = load_demos(small_set)
    for position in range(0, len(pristine), 7):
        data = bytearray(pristine)
        data[position] ^= 0xFF
        path.write_bytes(bytes(data))
        try:
            loaded = load_demos(set_copy)
        except DemoFileError:
            continue
        # a flip in a field the zip reader ignores may load, but then the data is intact
        for x, y in zip(reference.observations, loaded.observations):
            np.testing.assert_array_equal(x, y)


def test_a_bare_npy_in_place_of_the_npz_is_refused(set_copy):
    np.save(set_copy / "x.npy", np.zeros(3))
    (set_copy / "x.npy").replace(set_copy / ARRAYS_FILE)
    with pytest.raises(DemoFileError):
        load_demos(set_copy)


def test_metadata_missing_a_key_is_refused(set_copy):
    meta = json.loads((set_copy / METADATA_FILE).read_text())
    del meta["state_shape"]
    meta["metadata_sha256"] = metadata_sha256(meta)  # consistent hashes: only the missing key is wrong
    (set_copy / METADATA_FILE).write_text(json.dumps(meta))
    with pytest.raises(DemoFileError, match=re.escape(f"{set_copy / METADATA_FILE} lacks ['state_shape']")):
        load_demos(set_copy)
