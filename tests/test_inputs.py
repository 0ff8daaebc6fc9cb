"""Every input of the environments, demonstration files, checkpoints and run seeds is checked: a bad one
is a one-line ``TypeError`` (wrong type) or ``ValueError`` (wrong value) naming what was expected and
what was got; valid inputs reproduce the recorded fixed-seed rollout digests."""

from __future__ import annotations

import hashlib
import inspect
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from goalprox_tutorial import config as config_module
from goalprox_tutorial import training
from goalprox_tutorial.baselines import bco, sqil
from goalprox_tutorial.compat import LEGACY_METADATA_SHA256
from goalprox_tutorial.config import TrainConfig
from goalprox_tutorial.demos import (
    ARRAYS_FILE,
    METADATA_FILE,
    DemoFileError,
    arrays_sha256,
    collect_demos,
    load_demos,
    metadata_sha256,
    save_demos,
)
from goalprox_tutorial.evaluation import (
    EVAL_SEED_START,
    TRAINING_SEED_STRIDE,
    eval_seeds,
    seeds_overlap,
    training_env_seeds,
)
from goalprox_tutorial.runs import CheckpointError, load_checkpoint, start_run
from goalprox_tutorial.tasks import make_env, make_single_env
from goalprox_tutorial.tasks.batched import checked_seeds
from goalprox_tutorial.tasks.counter_random import episode_random_bits, splitmix64

ROOT = Path(__file__).resolve().parents[1]
DEMOS = ROOT / "data" / "demos"
# the sets with their arrays here (HAND ROTATE's, 40 MiB, are regenerated, not committed)
COMMITTED = sorted(p.name for p in DEMOS.iterdir() if (p / METADATA_FILE).is_file() and (p / ARRAYS_FILE).is_file())
NAN, INF = float("nan"), float("inf")


def raises_one_line(error: type[Exception], fragment: str, call, *args, **kwargs) -> str:
    """Call ``call`` and check it raises exactly ``error`` with ``fragment`` in a one-line message."""
    with pytest.raises(error) as caught:
        call(*args, **kwargs)
    message = str(caught.value)
    assert type(caught.value) is error, f"{type(caught.value).__name__}: {message}"
    assert fragment in message, message
    assert "\n" not in message, message
    return message


# --- environments: reset(seed=...) and step(actions) ---------------------------------------------

_ENVS: dict[tuple[str, str], object] = {}


def env_of(task: str, kind: str):
    """A batch of 3 copies (``kind="batch"``) or a single env of ``task``, freshly reset (seed 5)."""
    if (task, kind) not in _ENVS:
        _ENVS[task, kind] = make_env(task, num_envs=3) if kind == "batch" else make_single_env(task)
    env = _ENVS[task, kind]
    env.reset(seed=5)
    return env


R3 = "[0, 2**64 - 3]"
BATCH_SEED = f"seed must be None, an integer in {R3} or a list of 3 integers in [0, 2**64), got"
SINGLE_SEED = "seed must be None or an integer in [0, 2**64 - 1], got"
RANGE = f"seed must be an integer in {R3} (copy i of 3 is seeded seed + i), got"
RANGE1 = "seed must be an integer in [0, 2**64 - 1], got"
LIST3 = "seed must be a list of 3 integers (one per copy), got"
ITEM = "must be an integer in [0, 2**64), got"
SEED_CASES = [
    # (task, kind, seed, error, message fragment)
    ("navigation", "batch", 1.5, TypeError, f"{BATCH_SEED} float 1.5"),
    ("navigation", "batch", "a", TypeError, f"{BATCH_SEED} str 'a'"),
    ("navigation", "batch", True, TypeError, f"{BATCH_SEED} bool True"),
    ("navigation", "batch", {0: 1}, TypeError, f"{BATCH_SEED} dict {{0: 1}}"),
    ("navigation", "batch", -1, ValueError, f"{RANGE} -1"),
    ("navigation", "batch", 2**64 - 2, ValueError, f"{RANGE} 18446744073709551614"),  # copy 2 would pass 2**64
    ("navigation", "batch", 2**64, ValueError, f"{RANGE} 18446744073709551616"),
    ("navigation", "batch", [0, 1], ValueError, f"{LIST3} a list of 2"),
    ("navigation", "batch", [0, 1, 2, 3], ValueError, f"{LIST3} a list of 4"),
    ("navigation", "batch", [0, 1, 2.5], TypeError, f"seed[2] {ITEM} float 2.5"),
    ("navigation", "batch", [0, True, 2], TypeError, f"seed[1] {ITEM} bool True"),
    ("navigation", "batch", [0, "1", 2], TypeError, f"seed[1] {ITEM} str '1'"),
    ("navigation", "batch", [0, -1, 2], ValueError, f"seed[1] {ITEM} -1"),
    ("navigation", "batch", [0, 1, 2**64], ValueError, f"seed[2] {ITEM} 18446744073709551616"),
    ("navigation", "batch", np.array([0.0, 1, 2]), TypeError, f"{BATCH_SEED} an array of shape (3,) and dtype float64"),
    ("navigation", "batch", np.array([[0, 1, 2]]), ValueError, f"{LIST3} an array of shape (1, 3) and dtype int64"),
    ("navigation", "batch", np.array([0, -1, 2]), ValueError, f"seed[1] {ITEM} -1"),
    ("maze2d", "batch", 0.5, TypeError, f"{BATCH_SEED} float 0.5"),
    ("fetch_push", "batch", [1, 2], ValueError, f"{LIST3} a list of 2"),
    ("navigation", "single", 1.5, TypeError, f"{SINGLE_SEED} float 1.5"),
    ("navigation", "single", [0], TypeError, f"{SINGLE_SEED} list [0]"),
    ("navigation", "single", True, TypeError, f"{SINGLE_SEED} bool True"),
    ("navigation", "single", -1, ValueError, f"{RANGE1} -1"),
    ("navigation", "single", 2**64, ValueError, f"{RANGE1} 18446744073709551616"),
    ("maze2d", "single", "7", TypeError, f"{SINGLE_SEED} str '7'"),
    ("fetch_pick", "single", -3, ValueError, f"{RANGE1} -3"),
]


@pytest.mark.parametrize("task, kind, seed, error, fragment", SEED_CASES)
def test_a_bad_seed_is_refused_in_one_line(task, kind, seed, error, fragment):
    raises_one_line(error, fragment, env_of(task, kind).reset, seed=seed)


@pytest.mark.parametrize("task, kind", [("navigation", "batch"), ("navigation", "single"), ("maze2d", "batch")])
def test_reset_options_are_refused_unless_empty(task, kind):
    env = env_of(task, kind)
    fragment = "reset takes no options (None or {}; only seed), got options with keys ['reset_mask']"
    raises_one_line(ValueError, fragment, env.reset, seed=0, options={"reset_mask": np.array([True, False, True])})
    raises_one_line(ValueError, "got int 3", env.reset, options=3)
    env.reset(seed=0, options={})  # gymnasium's check_env passes an empty dict
    env.reset(options=None)


NAV3 = "actions must be integers in 0..3"
NAV1 = "action must be an integer in 0..3"
SHAPE3 = f"{NAV3} of shape (3,) (one per copy), got shape"
MAZE3 = "actions must have shape (3, 2) (3 copies x action_dim 2), got shape"
REAL = "actions must be real numbers (integers or floats), got dtype"
FINITE3, FINITE1 = "actions must be finite, got", "action must be finite, got"
ACTION_CASES = [
    # (task, kind, actions, error, message fragment)
    ("navigation", "batch", [0, 1], ValueError, f"{SHAPE3} (2,)"),
    ("navigation", "batch", [[0, 1, 2]], ValueError, f"{SHAPE3} (1, 3)"),
    ("navigation", "batch", 1, ValueError, f"{SHAPE3} ()"),
    ("navigation", "batch", [0, 1, 4], ValueError, f"{NAV3}, got 4 at index 2"),
    ("navigation", "batch", [0, -1, 2], ValueError, f"{NAV3}, got -1 at index 1"),
    ("navigation", "batch", np.array([0, 1, 9], dtype=np.uint8), ValueError, f"{NAV3}, got 9 at index 2"),
    ("navigation", "batch", [0.0, 1.0, 2.0], TypeError, f"{NAV3} (Discrete(4)), got dtype float64"),
    ("navigation", "batch", [0.5, 1, 2], TypeError, f"{NAV3} (Discrete(4)), got dtype float64"),
    ("navigation", "batch", [True, False, True], TypeError, f"{NAV3} (Discrete(4)), got dtype bool"),
    ("navigation", "batch", ["0", "1", "2"], TypeError, f"{NAV3} (Discrete(4)), got dtype <U1"),
    ("navigation", "batch", [[0], [1, 2], 3], TypeError, "actions must be an array of numbers, got list"),
    ("navigation", "batch", torch.zeros(3, dtype=torch.bfloat16), TypeError, "actions must be an array of numbers"),
    ("navigation", "single", 4, ValueError, f"{NAV1}, got 4"),
    ("navigation", "single", -1, ValueError, f"{NAV1}, got -1"),
    ("navigation", "single", 1.0, TypeError, f"{NAV1} (Discrete(4)), got dtype float64"),
    ("navigation", "single", True, TypeError, f"{NAV1} (Discrete(4)), got dtype bool"),
    ("navigation", "single", [1], ValueError, f"{NAV1} of shape (), got shape (1,)"),
    ("maze2d", "batch", np.zeros((3, 3)), ValueError, f"{MAZE3} (3, 3)"),
    ("maze2d", "batch", np.zeros(3), ValueError, f"{MAZE3} (3,)"),
    ("maze2d", "batch", [[0, 0], [NAN, 0], [0, 0]], ValueError, f"{FINITE3} nan at index (1, 0)"),
    ("maze2d", "batch", [[0, 0], [0, 0], [0, INF]], ValueError, f"{FINITE3} inf at index (2, 1)"),
    ("maze2d", "batch", [[-INF, 0], [0, 0], [0, 0]], ValueError, f"{FINITE3} -inf at index (0, 0)"),
    ("maze2d", "batch", [["a", "b"]] * 3, TypeError, f"{REAL} <U1"),
    ("maze2d", "batch", np.zeros((3, 2), dtype=bool), TypeError, f"{REAL} bool"),
    ("maze2d", "batch", np.zeros((3, 2), dtype=complex), TypeError, f"{REAL} complex128"),
    ("maze2d", "single", np.zeros(3), ValueError, "action must have shape (2,) (action_dim 2), got shape (3,)"),
    ("maze2d", "single", 0.5, ValueError, "action must have shape (2,) (action_dim 2), got shape ()"),
    ("maze2d", "single", [NAN, 0.0], ValueError, f"{FINITE1} nan at index (0,)"),
    ("fetch_push", "batch", np.zeros((3, 4)), ValueError, "shape (3, 3) (3 copies x action_dim 3), got shape (3, 4)"),
    ("fetch_pick", "batch", np.zeros((3, 3)), ValueError, "shape (3, 4) (3 copies x action_dim 4), got shape (3, 3)"),
    ("fetch_pick", "batch", np.full((3, 4), NAN), ValueError, f"{FINITE3} nan at index (0, 0)"),
    ("fetch_push", "single", [0.0, INF, 0.0], ValueError, f"{FINITE1} inf at index (1,)"),
]


@pytest.mark.parametrize("task, kind, actions, error, fragment", ACTION_CASES)
def test_a_bad_action_is_refused_in_one_line(task, kind, actions, error, fragment):
    raises_one_line(error, fragment, env_of(task, kind).step, actions)


@pytest.mark.parametrize(
    "make, fragment",
    [
        (lambda: make_env("navigation", num_envs=2.5), "num_envs must be an integer >= 1, got 2.5"),
        (lambda: make_env("navigation", num_envs="3"), "num_envs must be an integer >= 1, got '3'"),
        (lambda: make_env("maze2d", num_envs=0), "num_envs must be an integer >= 1, got 0"),
        (lambda: make_env("navigation", max_steps=10.5), "max_steps must be an integer >= 1, got 10.5"),
        (lambda: make_env("fetch_push", max_steps=2.5), "max_steps must be an integer >= 1, got 2.5"),
        (lambda: make_single_env("fetch_pick", max_steps=0), "max_steps must be an integer >= 1, got 0"),
        (lambda: make_env("navigation", num_envs=2, seed=-4), "2**64 - 2] (copy i of 2 is seeded seed + i), got -4"),
        (lambda: collect_demos("navigation", num_demos=2.5, seed=0), "num_demos must be an integer >= 1, got 2.5"),
        (lambda: collect_demos("navigation", num_demos=2, seed=-1), "seed must be an integer in [0, 214748), got -1"),
        (lambda: collect_demos("navigation", num_demos=2, seed=0, max_steps=1.5), "max_steps must be an integer >= 1"),
        # a knob's value, and the other task family's knob, at every entry point (as TrainConfig.validate)
        (lambda: make_env("fetch_push", noise=INF), "noise must be a finite positive factor"),
        (lambda: make_single_env("fetch_push", noise=INF), "noise must be a finite positive factor"),
        (lambda: make_env("ant_reach", noise=INF), "noise must be >= 0 and finite"),
        (lambda: make_single_env("hand_rotate", noise=INF), "noise must be >= 0 and finite"),
        (lambda: make_env("navigation", noise=-5), "navigation has no noise knob (its knob is coverage"),
        (lambda: make_single_env("maze2d", noise=1.0), "maze2d has no noise knob (its knob is coverage"),
        (lambda: make_env("fetch_pick", coverage=0.5), "fetch_pick has no coverage knob (its knob is noise"),
        (lambda: make_env("navigation", coverage=INF), "coverage must be in (0, 1], got inf"),
        (lambda: collect_demos("navigation", num_demos=2, seed=0, noise=-5), "navigation has no noise knob"),
        (lambda: collect_demos("fetch_push", num_demos=2, seed=0, coverage=0.5), "fetch_push has no coverage knob"),
        (lambda: collect_demos("fetch_push", num_demos=2, seed=0, noise=INF), "noise must be a finite positive"),
        (lambda: collect_demos("maze2d", num_demos=2, seed=0, coverage=NAN), "coverage must be in (0, 1], got nan"),
        # train's seed range: a run resets its environments with seed * 10_000
        (lambda: collect_demos("navigation", num_demos=2, seed=2**63), "seed must be an integer in [0, 214748)"),
        (lambda: collect_demos("navigation", num_demos=2, seed=2**31 // 10_000), "seed must be an integer in [0"),
    ],
)
def test_a_bad_environment_or_collection_setting_is_refused_in_one_line(make, fragment):
    raises_one_line(ValueError, fragment, make)


@pytest.mark.parametrize(
    "flags, fragment",
    [
        (["--task", "navigation", "--noise", "5"], "navigation has no noise knob (its knob is coverage"),
        (["--task", "fetch_push", "--coverage", "0.5"], "fetch_push has no coverage knob (its knob is noise"),
        (["--task", "fetch_push", "--noise", "inf"], "noise must be a finite positive factor"),
        (
            ["--task", "navigation", "--seed", str(2**63)],
            "seed must be an integer in [0, 214748), got 9223372036854775808",
        ),
    ],
)
def test_the_demos_command_refuses_a_bad_knob_or_seed_in_one_line(tmp_path, flags, fragment):
    from goalprox_tutorial import __main__ as cli

    out = tmp_path / "demos"
    with pytest.raises(SystemExit) as exit_:
        cli.main(["demos", *flags, "--num-demos", "2", "--out", str(out)])
    assert exit_.value.code.startswith("error: ") and fragment in exit_.value.code and "\n" not in exit_.value.code
    assert not out.exists()  # refused before anything was written


def test_a_refused_input_changes_nothing():
    """A refused reset or step leaves the batch as it was: same state, same clock."""
    env = env_of("navigation", "batch")
    obs, steps, seeds = env.observe(), env.elapsed_steps.copy(), env._seeds.copy()
    for bad in ([0, 1], [0, -1, 2], 1.5):
        with pytest.raises((TypeError, ValueError)):
            env.reset(seed=bad)
    with pytest.raises(ValueError):
        env.reset(seed=0, options={"reset_mask": None})
    with pytest.raises(ValueError):
        env.step(np.array([0, 4, 0]))
    np.testing.assert_array_equal(env.observe(), obs)
    np.testing.assert_array_equal(env.elapsed_steps, steps)
    np.testing.assert_array_equal(env._seeds, seeds)


@pytest.mark.parametrize(
    "seed, expected",
    [
        (7, [7, 8, 9]),
        (np.int64(7), [7, 8, 9]),
        (np.uint64(7), [7, 8, 9]),
        (2**64 - 3, [2**64 - 3, 2**64 - 2, 2**64 - 1]),  # the largest: copy 2 gets 2**64 - 1
        ([3, 1, 2], [3, 1, 2]),
        ((3, 1, 2), [3, 1, 2]),
        ([np.int32(3), np.uint8(1), 2], [3, 1, 2]),
        ([0, 2**63, 2**64 - 1], [0, 2**63, 2**64 - 1]),  # numpy alone would make these floats
        (np.array([5, 6, 7], dtype=np.uint64), [5, 6, 7]),
        (np.array([5, 6, 7], dtype=np.int32), [5, 6, 7]),
    ],
)
def test_every_valid_seed_form_gives_the_expected_per_copy_seeds(seed, expected):
    seeds = checked_seeds(seed, 3)
    assert seeds.dtype == np.uint64 and seeds.tolist() == expected
    env = env_of("navigation", "batch")
    obs, _ = env.reset(seed=seed)
    assert env._seeds.tolist() == expected
    for i, s in enumerate(expected):
        np.testing.assert_array_equal(obs[i], make_single_env("navigation").reset(seed=s)[0])


def test_integer_actions_of_any_dtype_step_alike():
    observations = []
    for dtype in (np.int64, np.int32, np.uint8, np.int8):
        env = env_of("navigation", "batch")
        for action in np.random.default_rng(0).integers(0, 4, (30, 3)):
            obs, *_ = env.step(action.astype(dtype))
        observations.append(obs)
    for obs in observations[1:]:
        np.testing.assert_array_equal(obs, observations[0])
    maze = env_of("maze2d", "batch")
    a, *_ = maze.step(np.array([[1, -1], [0, 1], [1, 1]]))
    maze.reset(seed=5)
    b, *_ = maze.step(np.array([[1.0, -1.0], [0.0, 1.0], [1.0, 1.0]]))
    np.testing.assert_array_equal(a, b)


def _digest_batch(task: str, num_envs: int, steps: int, seed: int) -> str:
    env = make_env(task, num_envs=num_envs)
    obs, _ = env.reset(seed=seed)
    digest = hashlib.sha256(obs.tobytes())
    rng = np.random.default_rng(0)
    space = env.single_action_space
    for _ in range(steps):
        discrete = hasattr(space, "n")
        action = rng.integers(0, space.n, num_envs) if discrete else rng.uniform(-1.2, 1.2, (num_envs, *space.shape))
        obs, reward, terminated, truncated, info = env.step(action)
        for array in (obs, reward, terminated, truncated):
            digest.update(array.tobytes())
        if "final_obs" in info:
            digest.update(info["final_obs"][info["_final_obs"]].tobytes())
    digest.update(env.reset()[0].tobytes())  # the next episodes
    digest.update(env.reset(seed=list(range(100, 100 + num_envs)))[0].tobytes())
    return digest.hexdigest()


def _digest_single(task: str, steps: int, seed: int) -> str:
    env = make_single_env(task)
    obs, _ = env.reset(seed=seed)
    digest = hashlib.sha256(obs.tobytes())
    rng = np.random.default_rng(1)
    space = env.action_space
    for _ in range(steps):
        action = int(rng.integers(0, space.n)) if hasattr(space, "n") else rng.uniform(-1, 1, space.shape)
        obs, reward, terminated, truncated, _ = env.step(action)
        digest.update(obs.tobytes())
        digest.update(np.float64(reward).tobytes())
        digest.update(bytes([terminated, truncated]))
        if terminated or truncated:
            digest.update(env.reset()[0].tobytes())
    return digest.hexdigest()


# sha256 of fixed-seed rollouts: checking inputs must not change what valid inputs do
ROLLOUT_DIGESTS = {
    "navigation": (
        300,
        "07d27c626528ef330bdc0cc8b08520e856c48d109162ca7fd97f3eba8293d7f7",
        "35b2f9eef492af1704738a512ad39692406819c45eb7a5ce216f00717655f358",
    ),
    "maze2d": (
        120,
        "8bc71ea0af3448f59bd15a5273b6dc34353a4196a57a923353611d0e19397abc",
        "8bc92ad246f61680d74266e21b5a54edea6355955c749b743c88e5e78ae96618",
    ),
    "fetch_push": (
        40,
        "4e946186a92b025b26718db0b1f4ebb236e8793a752ba72dddbdb9e322f3333e",
        "90a80a6cd2b9718f6f00a9c5bec996ded234e337df26ba6acf7d9497b9382753",
    ),
    "fetch_pick": (
        40,
        "901176151c7db79ca07b6c9b887bafd91f7d972c17176a27e58d9d56a8a43f6a",
        "92d08595a77aacb3c17a19c1c7ada4a9ea824f7dfe5acc61f49f34b3678c7c51",
    ),
}


@pytest.mark.parametrize("task", ROLLOUT_DIGESTS)
def test_fixed_seed_rollouts_match_their_recorded_digests(task):
    steps, batch, single = ROLLOUT_DIGESTS[task]
    assert _digest_batch(task, 8, steps, 7) == batch
    assert _digest_single(task, min(steps, 60), 3) == single


# --- demonstration files ------------------------------------------------------------------------


@pytest.mark.parametrize("name", COMMITTED)
def test_every_committed_set_loads_unchanged(name):
    directory = DEMOS / name
    meta = json.loads((directory / METADATA_FILE).read_text())
    demos = load_demos(directory, task=meta["task"])
    assert demos.metadata == meta
    with np.load(directory / ARRAYS_FILE, allow_pickle=False) as archive:
        np.testing.assert_array_equal(np.concatenate(demos.observations), archive["observations"])
        np.testing.assert_array_equal(np.concatenate(demos.actions), archive["actions"])
        np.testing.assert_array_equal(demos.lengths, archive["lengths"])
    # sets written before metadata_sha256 existed are checked through LEGACY_METADATA_SHA256, later ones carry it
    recorded = meta.get("metadata_sha256", LEGACY_METADATA_SHA256.get(meta["sha256"][:16]))
    assert recorded == metadata_sha256(meta)
    assert ("metadata_sha256" in meta) != (meta["sha256"][:16] in LEGACY_METADATA_SHA256)


def _arrays(directory: Path) -> dict[str, np.ndarray]:
    with np.load(directory / ARRAYS_FILE, allow_pickle=False) as archive:
        return {name: archive[name].copy() for name in archive.files}


def _write_consistent(directory: Path, arrays: dict[str, np.ndarray], meta: dict) -> None:
    """Write ``arrays`` and ``meta`` with both hashes recomputed: only a content check can object."""
    np.savez(directory / ARRAYS_FILE, **arrays)
    meta = {**meta, "sha256": arrays_sha256(arrays)}
    meta["metadata_sha256"] = metadata_sha256(meta)
    (directory / METADATA_FILE).write_text(json.dumps(meta))


def _copy(name: str, tmp_path: Path) -> Path:
    return Path(shutil.copytree(DEMOS / name, tmp_path / name))


def _set(array_name: str, index, value):
    """A corruption: ``arrays[array_name][index] = value``."""
    return lambda arrays, meta: arrays[array_name].__setitem__(index(arrays) if callable(index) else index, value)


def _replace(array_name: str, change):
    """A corruption: ``arrays[array_name] = change(arrays[array_name])``."""
    return lambda arrays, meta: arrays.update({array_name: change(arrays[array_name])})


def _meta(**entries):
    """A corruption of the metadata (with a consistent metadata_sha256)."""
    return lambda arrays, meta: meta.update(entries)


def _empty(arrays, meta):
    for name in arrays:
        arrays[name] = arrays[name][:0]
    meta.update(num_demos=0, num_transitions=0)


def _cell(index, where, channels):
    """A corruption: cell ``where`` ((row, col) or a function of the state) of state ``index`` set to ``channels``."""

    def corrupt(arrays, meta):
        state = arrays["observations"][index]
        row, col = where(state) if callable(where) else where
        state[row, col] = channels

    return corrupt


def _of(channel: int):
    """The (row, col) of ``channel``'s (first) cell in a state."""
    return lambda state: tuple(np.argwhere(state[..., channel] == 1)[0])


EMPTY_CELL, AGENT_CELL, GOAL_CELL = _of(1), _of(2), _of(3)


def _agent_on_goal_early(arrays, meta):
    state = arrays["observations"][0]
    agent, goal = AGENT_CELL(state), GOAL_CELL(state)
    state[goal], state[agent] = (0, 1, 0, 0), (0, 0, 1, 1)


ONE_HOT = "expected exactly one of them set (agent and goal share a cell only in a trajectory's final state)"
CHANNELS = "has (wall, empty, agent, goal) ="
NAV, MAZE, PUSH = "navigation_cov0.25", "maze2d_cov1.0", "fetch_push_noise1.0"
T1 = lambda arrays: arrays["lengths"][0] + 1  # noqa: E731  (the first state of trajectory 1)
NEEDS = "every trajectory needs >= 1 transition"
DEMO_CASES = [
    # (set, corruption(arrays, meta), message fragment); lengths of NAV start 15, 2; of MAZE 154, 110
    (NAV, lambda a, m: a["lengths"].__setitem__([0, 1], [0, 17]), f"trajectory 0 has length 0; {NEEDS}"),
    (NAV, lambda a, m: a["lengths"].__setitem__([0, 1], [-1, 18]), f"trajectory 0 has length -1; {NEEDS}"),
    (NAV, _replace("lengths", lambda x: x.astype(float)), "must be integers of shape (num_demos,), got float64"),
    (NAV, _empty, "the set holds no trajectories (lengths is empty)"),
    (NAV, _meta(num_transitions=3211), "lengths add up to 3210 transitions, metadata says num_transitions=3211"),
    (NAV, _replace("actions", lambda x: x[:-1]), "actions of shape (3209,), expected (3210,) (one per transition"),
    (NAV, _replace("actions", lambda x: x[:, None]), "actions of shape (3210, 1), expected (3210,)"),
    (NAV, _meta(has_actions=False), "demos.npz holds actions but metadata says has_actions=False"),
    (NAV, lambda a, m: a.pop("actions"), "demos.npz holds no actions but metadata says has_actions=True"),
    (NAV, _set("actions", 0, 4), "trajectory 0, action 0 is 4, expected in 0..3"),
    (NAV, _set("actions", 16, -1), "trajectory 1, action 1 is -1, expected in 0..3"),
    (NAV, _replace("actions", lambda x: x.astype(np.float32)), "must be integers for task 'navigation', got float32"),
    (NAV, _cell(0, (0, 0), (1, 1, 0, 0)), f"trajectory 0, state 0: cell (0, 0) {CHANNELS} (1, 1, 0, 0), {ONE_HOT}"),
    (NAV, _cell(1, (0, 0), (0, 0, 0, 0)), f"trajectory 0, state 1: cell (0, 0) {CHANNELS} (0, 0, 0, 0)"),
    (NAV, _cell(0, (0, 3), (2, 0, 0, 0)), "trajectory 0, state 0: channel wall of cell (0, 3) is 2, not 0 or 1"),
    (NAV, _agent_on_goal_early, f"{CHANNELS} (0, 0, 1, 1), {ONE_HOT}"),
    (NAV, _cell(0, EMPTY_CELL, (0, 0, 1, 0)), "trajectory 0, state 0: 2 agent cells, expected exactly 1"),
    (NAV, _cell(2, GOAL_CELL, (0, 1, 0, 0)), "trajectory 0, state 2: 0 goal cells, expected exactly 1"),
    (NAV, _cell(17, AGENT_CELL, (0, 1, 0, 0)), "trajectory 1, state 1: 0 agent cells, expected exactly 1"),
    (NAV, _meta(state_layout=["empty", "wall", "agent", "goal"]), "laid out as ['empty', 'wall', 'agent', 'goal']"),
    (MAZE, _set("observations", lambda a: (T1(a) + 2, 2), NAN), "trajectory 1, state 2 is not finite (NaN or inf)"),
    (MAZE, _set("observations", (0, 0), -INF), "trajectory 0, state 0 is not finite (NaN or inf)"),
    (MAZE, _set("actions", lambda a: (a["lengths"][0], 0), INF), "trajectory 1, action 0 is [inf"),
    (MAZE, _replace("actions", lambda x: x[:, :1]), "actions of shape (9927, 1), expected (9927, 2)"),
    (MAZE, _replace("actions", lambda x: x.astype(np.int64)), "actions must be floats for task 'maze2d', got int64"),
    (MAZE, _replace("observations", lambda x: x > 0), "states must be numbers, got dtype bool"),
    (PUSH, _set("observations", (5, 15), NAN), "trajectory 0, state 5 is not finite (NaN or inf)"),
    # entries of the wrong type: a DemoFileError naming the entry, not a TypeError from inside the checks
    (NAV, _meta(task=["x"]), 'metadata.json: task must be a task name (a string), got ["x"]'),
    (NAV, _meta(params=[1]), "metadata.json: params must be an object of environment parameters, got [1]"),
    (NAV, _meta(state_shape=19), "metadata.json: state_shape must be a list of integers, got 19"),
    (NAV, _meta(num_demos="250"), 'metadata.json: num_demos must be an integer, got "250"'),
    (NAV, _meta(has_actions="yes"), 'metadata.json: has_actions must be true or false, got "yes"'),
    (NAV, _meta(state_layout="wall"), 'metadata.json: state_layout must be a list of names, got "wall"'),
    (PUSH, lambda a, m: m["params"].update(state_layout=["x"]), "params: fetch_push has no state_layout ['x']"),
]


@pytest.mark.parametrize("name, corrupt, fragment", DEMO_CASES)
def test_a_corrupt_demonstration_set_is_refused_in_one_line(tmp_path, name, corrupt, fragment):
    directory = _copy(name, tmp_path)
    arrays = _arrays(directory)
    meta = json.loads((directory / METADATA_FILE).read_text())
    corrupt(arrays, meta)
    _write_consistent(directory, arrays, meta)
    message = raises_one_line(DemoFileError, fragment, load_demos, directory)
    assert str(directory) in message


def test_the_final_state_of_a_trajectory_may_hold_agent_and_goal_on_one_cell(tmp_path):
    """Every committed trajectory ends so; the same state anywhere else is refused (see DEMO_CASES)."""
    directory = _copy(NAV, tmp_path)
    arrays = _arrays(directory)
    ends = np.cumsum(arrays["lengths"] + 1) - 1
    final = arrays["observations"][ends]
    assert ((final[..., 2] == 1) & (final[..., 3] == 1)).any(axis=(1, 2)).all()
    _write_consistent(directory, arrays, json.loads((directory / METADATA_FILE).read_text()))
    assert len(load_demos(directory)) == 250  # rewritten with metadata_sha256: still valid


@pytest.mark.parametrize("name", [NAV, MAZE])
def test_edited_params_are_caught_by_the_metadata_hash(tmp_path, name):
    directory = _copy(name, tmp_path)
    path = directory / METADATA_FILE
    meta = json.loads(path.read_text())
    meta["params"]["coverage"] = 0.5 if meta["params"]["coverage"] != 0.5 else 0.75
    path.write_text(json.dumps(meta, indent=2))  # a committed set: checked through the legacy table
    raises_one_line(DemoFileError, "metadata.json does not match its metadata_sha256", load_demos, directory)
    _write_consistent(directory, _arrays(directory), json.loads((DEMOS / name / METADATA_FILE).read_text()))
    path = directory / METADATA_FILE
    meta = json.loads(path.read_text())
    assert len(load_demos(directory)) == meta["num_demos"]  # a new-format set with its own hash
    meta["params"]["max_steps"] += 1
    path.write_text(json.dumps(meta))
    raises_one_line(DemoFileError, "metadata.json does not match its metadata_sha256", load_demos, directory)


def test_saved_sets_record_the_metadata_hash_and_a_resave_recomputes_it(tmp_path):
    demos = collect_demos("navigation", num_demos=3, seed=4, coverage=0.5)
    first = save_demos(demos, tmp_path / "a")
    meta = json.loads((first / METADATA_FILE).read_text())
    assert meta["metadata_sha256"] == metadata_sha256(meta)
    loaded = load_demos(first)
    assert loaded.metadata["metadata_sha256"] == meta["metadata_sha256"]
    second = save_demos(loaded, tmp_path / "b")  # the loaded metadata carries the old hash
    assert load_demos(second).metadata["params"] == demos.metadata["params"]
    # metadata_sha256 set to null is a mismatch, not a way around the check
    (first / METADATA_FILE).write_text(json.dumps({**meta, "metadata_sha256": None}))
    raises_one_line(DemoFileError, "does not match its metadata_sha256", load_demos, first)
    # a set without metadata_sha256 that LEGACY_METADATA_SHA256 does not hold loads unchecked
    del meta["metadata_sha256"]
    (first / METADATA_FILE).write_text(json.dumps(meta))
    assert len(load_demos(first)) == 3


# --- checkpoints ----------------------------------------------------------------------------------


def _finished_run(directory: Path, weight: float = 0.5) -> torch.nn.Module:
    config = TrainConfig.for_task("navigation", torch_threads=1)
    run = start_run(config, directory, "test", None)
    run.metrics.append(
        {"env_steps": 0, "wall_time_s": 0.0, "goal_completion": 0.0, "goal_completion_deterministic": 0.0}
    )
    model = torch.nn.Linear(3, 2)
    torch.nn.init.constant_(model.weight, weight)
    run.finish(model, {"extra": {"scale": torch.ones(2)}})
    return model


def test_final_json_records_the_checkpoint_hash_and_load_checkpoint_checks_it(tmp_path, monkeypatch):
    model = _finished_run(tmp_path / "run")
    final = json.loads((tmp_path / "run" / "final.json").read_text())
    data = (tmp_path / "run" / "checkpoint.pt").read_bytes()
    assert final["checkpoint_sha256"] == hashlib.sha256(data).hexdigest()
    checkpoint = load_checkpoint(tmp_path / "run")
    assert set(checkpoint) == {"policy", "extra", "config"} and checkpoint["config"]["task"] == "navigation"
    torch.testing.assert_close(checkpoint["policy"]["weight"], model.weight.detach())

    # a changed checkpoint is refused before anything is unpickled
    flipped = bytearray(data)
    flipped[len(flipped) // 2] ^= 1
    (tmp_path / "run" / "checkpoint.pt").write_bytes(bytes(flipped))
    monkeypatch.setattr(torch, "load", lambda *a, **k: pytest.fail("torch.load ran before the hash was checked"))
    message = raises_one_line(
        CheckpointError, "does not match the checkpoint_sha256 in", load_checkpoint, tmp_path / "run"
    )
    assert str(tmp_path / "run" / "checkpoint.pt") in message
    monkeypatch.undo()

    # the checkpoint of another run
    _finished_run(tmp_path / "other", weight=0.25)
    shutil.copy(tmp_path / "other" / "checkpoint.pt", tmp_path / "run" / "checkpoint.pt")
    raises_one_line(
        CheckpointError, "checkpoint.pt does not match the checkpoint_sha256", load_checkpoint, tmp_path / "run"
    )


def test_a_run_written_before_the_hash_still_loads(tmp_path):
    model = _finished_run(tmp_path / "run")
    path = tmp_path / "run" / "final.json"
    final = json.loads(path.read_text())
    del final["checkpoint_sha256"]
    path.write_text(json.dumps(final))
    torch.testing.assert_close(load_checkpoint(tmp_path / "run")["policy"]["weight"], model.weight.detach())
    (tmp_path / "run" / "checkpoint.pt").write_bytes(b"not a checkpoint")  # unchecked, but still one line
    raises_one_line(CheckpointError, "could not be loaded with weights_only=True", load_checkpoint, tmp_path / "run")


@pytest.mark.parametrize(
    "damage, error, fragment",
    [
        (lambda d: (d / "checkpoint.pt").unlink(), FileNotFoundError, "no checkpoint.pt in"),
        (lambda d: (d / "final.json").unlink(), FileNotFoundError, "no final.json in"),
        (lambda d: (d / "final.json").write_text("{"), CheckpointError, "final.json is not valid JSON"),
        (lambda d: (d / "final.json").write_text("[1]"), CheckpointError, "final.json is not a run summary"),
    ],
)
def test_load_checkpoint_of_an_unfinished_or_damaged_run(tmp_path, damage, error, fragment):
    _finished_run(tmp_path / "run")
    damage(tmp_path / "run")
    raises_one_line(error, fragment, load_checkpoint, tmp_path / "run")


# --- training and evaluation seeds ------------------------------------------------------------------


def test_the_stride_is_the_one_the_trainers_use():
    assert TRAINING_SEED_STRIDE == 10_000 and config_module.SEED_LIMIT == 2**31 // TRAINING_SEED_STRIDE
    for module in (training, bco, sqil):
        assert "env.reset(seed=config.seed * 10_000)" in inspect.getsource(module), module.__name__


def _brute_force_overlap(seed: int, num_envs: int, eval_episodes: int) -> bool:
    """The per-copy seeds the two batched envs really get (``reset`` of each), intersected."""
    train = checked_seeds(seed * TRAINING_SEED_STRIDE, num_envs)
    evaluation = checked_seeds(eval_seeds(eval_episodes).tolist(), eval_episodes)
    return bool(np.intersect1d(train, evaluation).size)


LIMIT = config_module.SEED_LIMIT
OVERLAP_CASES = [
    # (seed, num_envs, eval_episodes, overlap): [10_000 s, 10_000 s + N) meets [1e6, 1e6 + E)
    (0, 32, 200, False),
    (99, 32, 200, False),
    (100, 32, 200, True),  # the only overlapping seed at the defaults: copies 0..31 = evaluation episodes 0..31
    (101, 32, 200, False),
    (100, 1, 1, True),
    (100, 500, 200, True),
    (99, 10_000, 200, False),  # 990_000 + 10_000 = 1_000_000: just apart
    (99, 10_001, 200, True),
    (101, 32, 10_000, False),  # 1_000_000 + 10_000 = 1_010_000: just apart
    (101, 32, 10_001, True),
    (102, 32, 20_001, True),
    (LIMIT - 1, 32, 200, False),  # the largest valid seed
    (LIMIT - 1, 4096, 5000, False),
]


@pytest.mark.parametrize("seed, num_envs, eval_episodes, overlap", OVERLAP_CASES)
def test_the_overlap_condition_is_exact(seed, num_envs, eval_episodes, overlap):
    assert seeds_overlap(seed, num_envs, eval_episodes) is overlap
    assert _brute_force_overlap(seed, num_envs, eval_episodes) is overlap
    train = training_env_seeds(seed, num_envs)
    assert (
        overlap
        == (1_000_000 - num_envs < 10_000 * seed < 1_000_000 + eval_episodes)
        == (train.start < EVAL_SEED_START + eval_episodes and EVAL_SEED_START < train.stop)
    )


def test_at_the_defaults_only_seed_100_overlaps():
    defaults = TrainConfig.for_task("navigation")
    num_envs, eval_episodes = defaults.num_envs, defaults.eval_episodes
    assert [s for s in range(LIMIT) if seeds_overlap(s, num_envs, eval_episodes)] == [100]
    seeds = np.arange(LIMIT)  # the same from the seed ranges, written out
    train_start = seeds * TRAINING_SEED_STRIDE
    overlapping = seeds[(train_start < EVAL_SEED_START + eval_episodes) & (EVAL_SEED_START < train_start + num_envs)]
    assert overlapping.tolist() == [100]


def test_the_overlap_is_real_episodes_and_start_run_refuses_it():
    """Seed 100's training copies play the evaluation episodes first; start_run refuses the run."""
    config = TrainConfig.for_task("navigation", seed=100, torch_threads=1)
    train_env = make_env("navigation", num_envs=config.num_envs, **config.env_params())
    train_obs, _ = train_env.reset(seed=config.seed * 10_000)
    eval_env = make_env("navigation", num_envs=config.eval_episodes, **config.env_params(evaluation=True))
    eval_obs, _ = eval_env.reset(seed=eval_seeds(config.eval_episodes).tolist())
    np.testing.assert_array_equal(train_obs, eval_obs[: config.num_envs])
    fragment = (
        "seed=100 would train on evaluation episodes: its 32 training envs are seeded [1000000, 1000032), "
        "the 200 evaluation episodes [1000000, 1000200)"
    )
    raises_one_line(ValueError, fragment, start_run, config, None, "test", None)
    for seed in (99, 101):
        start_run(TrainConfig.for_task("navigation", seed=seed, torch_threads=1), None, "test", None)
        other, _ = train_env.reset(seed=seed * 10_000)
        assert not (other[:, None] == eval_obs[None]).all(axis=(2, 3, 4)).any()


def test_no_other_valid_seed_shares_a_random_key_with_evaluation():
    """Beyond equal seeds: episode k of copy seed t draws from key splitmix64(splitmix64(t) ^ k), a
    bijection, so it equals evaluation episode 0 of seed e only if splitmix64(t) ^ splitmix64(e) == k.
    For every valid run seed but 100, its 32 copies and episodes k < 2**24 (16.7M steps per copy),
    no training key is an evaluation key."""
    k_bits = np.uint64(24)
    seeds = np.arange(LIMIT, dtype=np.uint64)
    seeds = seeds[seeds != 100]
    train = (seeds[:, None] * np.uint64(10_000) + np.arange(32, dtype=np.uint64)).ravel()
    high = np.sort(splitmix64(train) >> k_bits)
    targets = splitmix64(eval_seeds(200).astype(np.uint64)) >> k_bits
    position = np.minimum(np.searchsorted(high, targets), len(high) - 1)
    assert not (high[position] == targets).any()


def test_the_package_draws_episode_bits_from_the_key_the_search_above_assumes():
    """The search above computes keys itself; here the package's draws follow that formula: its bits
    are the splitmix64 streams of splitmix64(splitmix64(t) ^ k), so (t, k) with
    k = splitmix64(t) ^ splitmix64(e) draws exactly what evaluation episode 0 of seed e draws."""
    rng = np.random.default_rng(0)
    seeds = np.concatenate([rng.integers(0, LIMIT * TRAINING_SEED_STRIDE, 6), eval_seeds(2)]).astype(np.uint64)
    episodes = np.array([0, 1, 2, 7, 2**20, 2**40, 0, 3], dtype=np.uint64)
    keys = splitmix64(splitmix64(seeds) ^ episodes)
    streams = splitmix64(np.arange(1, 5, dtype=np.uint64))
    implied = splitmix64(keys[:, None] ^ streams[None, :]) >> np.uint64(11)
    np.testing.assert_array_equal(episode_random_bits(seeds, episodes, 4), implied)
    train, evaluation = seeds[:6], np.repeat(eval_seeds(1).astype(np.uint64), 6)
    shared = splitmix64(train) ^ splitmix64(evaluation)  # the episode of each t whose key is e's first
    at_eval = episode_random_bits(evaluation, np.zeros(6, dtype=np.uint64), 4)
    np.testing.assert_array_equal(episode_random_bits(train, shared, 4), at_eval)
    assert (episode_random_bits(train, shared ^ np.uint64(1), 4) != at_eval).all()
