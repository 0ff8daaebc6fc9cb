"""MAZE2D: maze geometry, coverage subsets, episodes (no early end, success at the last step),
the expert, the committed demonstrations and the CLI (batch == singles, seeding and bad actions:
test_task_contract.py)."""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.vector import AutoresetMode
from helpers import DEMOS_ROOT, regenerate_demos

from goalprox_tutorial import load_demos, make_env
from goalprox_tutorial.baselines.bco import InverseDynamics, UniformPolicy, inverse_update
from goalprox_tutorial.baselines.discriminators import DiscriminatorReward
from goalprox_tutorial.demos import ARRAYS_FILE, METADATA_FILE, metadata_sha256
from goalprox_tutorial.experts import MAZE_NEXT_CELLS, maze_expert_actions
from goalprox_tutorial.tasks import get_task
from goalprox_tutorial.tasks import maze2d as mz
from goalprox_tutorial.training import GoalProximityReward, TrainConfig, collect_rollout, make_reward_source

# D4RL maze2d-medium, written out here on purpose (1 = wall)
MEDIUM = [
    "########",
    "#..##..#",
    "#..#...#",
    "##...###",
    "#..#...#",
    "#.#..#.#",
    "#...#..#",
    "########",
]


def test_the_maze_is_d4rl_medium_with_26_free_cells():
    expected = np.array([[c == "#" for c in row] for row in MEDIUM], dtype=np.int64)
    np.testing.assert_array_equal(mz.MAZE_MAP, expected)
    assert mz.NUM_FREE_CELLS == 26 == len(mz.FREE_CELLS)


def test_cell_centres_and_back():
    # gymnasium-robotics: x = (col + 0.5) - 4, y = 4 - (row + 0.5)
    np.testing.assert_allclose(mz.cell_centres([[1, 1], [6, 6]]), [[-2.5, 2.5], [2.5, -2.5]])
    np.testing.assert_array_equal(mz.position_cells(mz.cell_centres(mz.FREE_CELLS) + [0.49, -0.49]), mz.FREE_CELLS)
    assert (mz.free_cell_index(mz.FREE_CELLS) == np.arange(26)).all()
    assert mz.free_cell_index(np.array([0, 0])) == -1


def test_states_at_rest_cover_every_free_cell_evenly_with_the_goal_fixed():
    states = mz.states_at_rest_over_the_maze(np.array([1.5, -0.5]), per_cell=4)
    assert states.shape == (26 * 16, 6) and states.dtype == np.float32
    cells = mz.position_cells(states[:, :2])
    assert (np.bincount(mz.free_cell_index(cells), minlength=26) == 16).all()  # 16 points in each free cell
    assert (states[:, 2:4] == 0).all() and (states[:, 4:] == [1.5, -0.5]).all()


def test_the_model_is_gymnasium_robotics_point_maze():
    model = mz.maze_model()
    assert model.nq == 2 and model.nv == 2 and model.nu == 2
    assert model.opt.timestep == pytest.approx(0.01)


def test_building_the_model_leaves_no_file_behind():
    env = mz._point_maze.__wrapped__()
    assert not os.path.exists(env.tmp_xml_file_path)


# --- coverage ---------------------------------------------------------------------------------


def test_coverage_subsets_sizes_nesting_and_independence():
    sizes = {c: tuple(len(x) for x in mz.coverage_cells(c)) for c in (1.0, 0.75, 0.5, 0.25)}
    assert sizes == {1.0: (26, 26), 0.75: (20, 20), 0.5: (13, 13), 0.25: (7, 7)}
    for small, large in ((0.25, 0.5), (0.5, 0.75), (0.75, 1.0)):
        for a, b in zip(mz.coverage_cells(small), mz.coverage_cells(large)):
            assert set(a) <= set(b)
    starts, goals = mz.coverage_cells(0.25)
    assert set(starts) != set(goals)  # two independent permutations


@pytest.mark.parametrize("coverage", [0.0, -0.5, 1.01, float("nan")])
def test_bad_coverage_raises(coverage):
    with pytest.raises(ValueError, match=r"\(0, 1\]"):
        mz.Maze2DVecEnv(coverage=coverage)


def test_starts_and_goals_stay_in_their_cells():
    env = mz.Maze2DVecEnv(2000, coverage=0.25, seed=3)
    starts, goals = mz.coverage_cells(0.25)
    start_cells = mz.free_cell_index(mz.position_cells(env.qpos))
    goal_cells = mz.free_cell_index(mz.position_cells(env.goal))
    assert set(start_cells) == set(starts) and set(goal_cells) == set(goals)
    assert (start_cells != goal_cells).all()
    offset = env.qpos - mz.cell_centres(mz.FREE_CELLS[start_cells])
    assert np.abs(offset).max() <= mz.POSITION_NOISE and np.abs(offset).max() > 0.2
    assert (env.qvel == 0).all()


# --- episodes ---------------------------------------------------------------------------------


def test_state_layout_and_spaces():
    env = make_env("maze2d", num_envs=3, seed=0)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (3, 6) and obs.dtype == np.float32
    assert mz.STATE_LAYOUT == ("x", "y", "vx", "vy", "goal_x", "goal_y")
    np.testing.assert_allclose(obs[:, 0:2], env.qpos, atol=1e-6)
    np.testing.assert_allclose(obs[:, 4:6], env.goal, atol=1e-6)
    spec = get_task("maze2d")
    assert spec.state_shape == (6,) and spec.num_actions == 2 and not spec.discrete
    assert spec.state_layout == mz.STATE_LAYOUT


def test_no_early_end_and_success_only_at_the_last_step():
    env = mz.Maze2DVecEnv(1, max_steps=30, seed=0)
    env.qpos[:] = env.goal  # on the goal, standing still
    for t in range(1, 31):
        obs, reward, terminated, truncated, info = env.step(np.zeros((1, 2)))
        assert not terminated[0] and info["at_goal"][0] and reward[0] == 1.0
        assert truncated[0] == (t == 30) and info["success"][0] == (t == 30)
    # autoreset in the same step: a new start, the last state in final_obs
    assert info["_final_obs"][0]
    final = info["final_obs"][0]
    assert np.linalg.norm(final[:2] - final[4:6]) <= mz.SUCCESS_DISTANCE
    assert env.elapsed_steps[0] == 0 and not np.allclose(env.qpos[0], final[:2])
    assert not env.reached_goal[0]  # the new episode has not been at its goal


def test_leaving_the_goal_before_the_end_is_no_success():
    env = mz.Maze2DVecEnv(1, max_steps=20, seed=0)
    env.qpos[:] = env.goal
    for t in range(20):
        if t == 10:  # at the goal for 10 steps, then somewhere else
            env.qpos[:] = mz.cell_centres(mz.FREE_CELLS[mz.free_cell_index(mz.position_cells(env.goal[0])) - 3])
        _, _, _, truncated, info = env.step(np.zeros((1, 2)))
        assert info["at_goal"][0] == (t < 10) and not info["success"][0]
        assert env.reached_goal[0] != truncated[0]  # once at the goal, until the episode ends (autoreset)
    assert truncated[0]


def test_agent_states_after_the_first_visit_of_the_goal_stay_out_of_the_reward_learners_data():
    env = make_env("maze2d", num_envs=4, coverage=1.0, seed=0)
    env.qpos[1] = env.goal[1]  # copy 1 starts on its goal: all its states come after the goal
    policy = UniformPolicy(gym.spaces.Box(-1.0, 1.0, shape=mz.ACTION_SHAPE))
    rollout, _ = collect_rollout(env, policy, env.observe(), 16)
    assert not rollout.after_goal[0].any()  # s_0 of copy 1 was put there, not reached
    assert rollout.after_goal[1:, 1].all()
    demos = load_demos(DEMOS_ROOT / "maze2d_cov0.5", task="maze2d")
    for cut, added in ((True, 64 - int(rollout.after_goal.sum())), (False, 64)):
        config = TrainConfig.for_task("maze2d", cut_agent_at_goal=cut)
        source = make_reward_source(config, demos, torch.Generator().manual_seed(0))
        assert isinstance(source, GoalProximityReward)
        source.update(rollout)
        assert source.agent_buffer.size == added
    # the discriminators of the baselines get the same agent data: nothing after the goal
    all_after_goal = dataclasses.replace(rollout, after_goal=torch.ones_like(rollout.after_goal))
    for cut in (True, False):
        config = TrainConfig.for_task("maze2d", method="gaifo-s", cut_agent_at_goal=cut)
        source = make_reward_source(config, demos, torch.Generator().manual_seed(0))
        assert isinstance(source, DiscriminatorReward)
        logs = source.update(all_after_goal)
        assert ("discriminator/loss" in logs) != cut


def test_demo_episodes_end_at_the_goal():
    env = mz.Maze2DVecEnv(1, seed=0, terminate_on_success=True)
    env.qpos[:] = env.goal + [0.3, 0.0]
    _, _, terminated, truncated, info = env.step(np.zeros((1, 2)))
    assert terminated[0] and info["success"][0] and not truncated[0]


def test_actions_and_velocities_are_clipped_as_in_gymnasium_robotics():
    a = mz.Maze2DVecEnv(1, seed=0)
    b = mz.Maze2DVecEnv(1, seed=0)
    a.step(np.array([[5.0, -7.0]]))
    b.step(np.array([[1.0, -1.0]]))
    np.testing.assert_array_equal(a.qvel, b.qvel)
    env = mz.Maze2DVecEnv(1, seed=0)
    for _ in range(400):
        env.step(np.array([[1.0, 0.0]]))
        env.qpos[:] = [0.5, 0.5]  # keep it in the open so that it only accelerates
    assert np.abs(env.qvel).max() <= mz.MAX_SPEED + 0.5


def test_walls_stop_the_ball():
    env = mz.Maze2DVecEnv(1, seed=0)
    env.qpos[:] = mz.cell_centres([1, 1])  # top-left free cell: walls above and to the left
    for _ in range(300):
        env.step(np.array([[-1.0, 1.0]]))
    assert (mz.position_cells(env.qpos) == [1, 1]).all()


def test_disabled_autoreset_keeps_the_final_state():
    env = mz.Maze2DVecEnv(1, max_steps=3, seed=0, autoreset_mode=AutoresetMode.DISABLED)
    for _ in range(3):
        obs, *_ = env.step(np.zeros((1, 2)))
    assert env.elapsed_steps[0] == 3
    np.testing.assert_allclose(obs[0, :2], env.qpos[0], atol=1e-6)


# --- the expert -------------------------------------------------------------------------------


def test_next_cells_follow_shortest_paths():
    # from every cell, following next cells reaches every goal in exactly the BFS distance
    cells = [tuple(cell) for cell in mz.FREE_CELLS.tolist()]
    assert sorted(cells) == [(r, c) for r, row in enumerate(MEDIUM) for c, char in enumerate(row) if char == "."]
    neighbours = [[j for j, other in enumerate(cells) if abs(other[0] - r) + abs(other[1] - c) == 1] for r, c in cells]
    for goal in range(26):
        distance, queue = {goal: 0}, [goal]  # BFS over the free cells' adjacency
        for cell in queue:
            for nxt in neighbours[cell]:
                if nxt not in distance:
                    distance[nxt] = distance[cell] + 1
                    queue.append(nxt)
        assert len(distance) == 26  # the maze is connected
        for start in range(26):
            cell, steps = start, 0
            while cell != goal:
                nxt = MAZE_NEXT_CELLS[goal, cell]
                assert nxt in neighbours[cell]
                cell, steps = nxt, steps + 1
                assert steps <= 26
            assert steps == distance[start]
    assert (np.diag(MAZE_NEXT_CELLS) == np.arange(26)).all()


@pytest.mark.parametrize("noise", [0.0, 0.5])
def test_the_expert_reaches_and_holds_the_goal_on_fresh_seeds(noise):
    env = mz.Maze2DVecEnv(300, seed=123_456)  # training episodes: success = at the goal at the end
    obs, _ = env.reset(seed=123_456)
    rng = np.random.default_rng(0)
    for _ in range(mz.DEFAULT_MAX_STEPS):
        obs, _, _, truncated, info = env.step(maze_expert_actions(obs, noise, rng))
    assert truncated.all()
    assert info["success"].mean() >= 0.95


def test_expert_rejects_states_outside_the_maze():
    with pytest.raises(ValueError, match="outside"):
        maze_expert_actions(np.array([[10.0, 10.0, 0, 0, 0.5, 0.5]]))


# --- demonstrations ---------------------------------------------------------------------------


@pytest.mark.parametrize("coverage", [1.0, 0.75, 0.5, 0.25])
def test_committed_maze_demos(coverage):
    demos = load_demos(DEMOS_ROOT / f"maze2d_cov{coverage}", task="maze2d")
    meta = demos.metadata
    assert len(demos) == 100 and demos.state_shape == (6,)
    assert meta["state_layout"] == list(mz.STATE_LAYOUT)
    assert meta["params"]["coverage"] == coverage and meta["params"]["terminate_on_success"]
    assert meta["versions"]["mujoco"]
    starts, goals = mz.coverage_cells(coverage)
    for states, actions in zip(demos.observations, demos.actions):
        assert actions.shape == (len(states) - 1, 2) and actions.dtype == np.float32
        assert np.abs(actions).max() <= 1.0
        assert mz.free_cell_index(mz.position_cells(states[0, :2])) in starts
        assert mz.free_cell_index(mz.position_cells(states[0, 4:6])) in goals
        assert np.linalg.norm(states[-1, :2] - states[-1, 4:6]) <= mz.SUCCESS_DISTANCE  # ends at the goal
        assert (np.linalg.norm(states[:-1, :2] - states[:-1, 4:6], axis=1) > mz.SUCCESS_DISTANCE).all()


def test_cli_regenerates_the_committed_half_set_byte_for_byte(tmp_path):
    reference = DEMOS_ROOT / "maze2d_cov0.5"
    meta = json.loads((reference / METADATA_FILE).read_text())
    regenerate_demos(reference, tmp_path / "regen", timeout=120)
    assert (tmp_path / "regen" / ARRAYS_FILE).read_bytes() == (reference / ARRAYS_FILE).read_bytes()
    new_meta = json.loads((tmp_path / "regen" / METADATA_FILE).read_text())
    # the committed metadata.json has no metadata_sha256 entry
    assert new_meta.pop("metadata_sha256") == metadata_sha256(new_meta)
    new_meta.pop("versions"), meta.pop("versions")
    assert new_meta == meta


# --- training ---------------------------------------------------------------------------------


def test_maze_settings_are_tables_2_and_3():
    config = TrainConfig.for_task("maze2d")
    assert (config.max_steps, config.policy.normalize_obs, config.proximity.batch_size) == (400, True, 128)
    assert config.proximity.online_samples == 4096
    assert (config.ppo.epochs, config.ppo.minibatches, config.ppo.entropy_coef, config.ppo.learning_rate) == (
        10,
        32,
        0.001,
        3e-4,
    )
    assert config.proximity.uncertainty_coef == 0.01 and config.proximity.lr == 1e-3
    assert config.proximity.agent_buffer_size == 4096
    assert TrainConfig.for_task("maze2d", max_steps=100, ppo={"epochs": 3}).ppo.epochs == 3
    assert TrainConfig.for_task("navigation") == TrainConfig()


# goalprox stays in the quick set; every method has a quick NAVIGATION CLI run in test_baselines
@pytest.mark.parametrize(
    "method", ["goalprox", *(pytest.param(m, marks=pytest.mark.slow) for m in ("gaifo-s", "gail", "bc", "bco"))]
)
def test_cli_trains_maze2d(tmp_path, method):
    out = tmp_path / method
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "goalprox_tutorial",
            "train",
            "--task",
            "maze2d",
            "--method",
            method,
            "--coverage",
            "0.5",
            "--seed",
            "0",
            "--total-steps",
            "4096",
            "--eval-episodes",
            "8",
            "--torch-threads",
            "1",
            "--ppo-epochs",
            "1",
            "--bc-max-epochs",  # BC and BCO's cloning: a few epochs test the same code as 200
            "2",
            "--out",
            str(out),
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    config = json.loads((out / "config.json").read_text())
    assert config["task"] == "maze2d" and config["max_steps"] == 400 and config["ppo"]["epochs"] == 1
    assert config["ppo"]["minibatches"] == 32  # the task's default where no flag is given
    final = json.loads((out / "final.json").read_text())
    assert 0.0 <= final["goal_completion"] <= 1.0 and final["task"] == "maze2d"


def test_cli_trains_sqil_on_maze2d_with_a_soft_actor_critic(tmp_path):
    flags = ["--total-steps", "1024", "--num-envs", "8", "--num-steps", "16", "--eval-interval", "4"]
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "goalprox_tutorial",
            "train",
            "--task",
            "maze2d",
            "--method",
            "sqil",
            "--coverage",
            "0.5",
        ]
        + flags
        + [
            "--eval-episodes",
            "8",
            "--sqil-batch-size",
            "32",
            "--torch-threads",
            "1",
            "--out",
            str(tmp_path),
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    rows = list(csv.DictReader(open(tmp_path / "metrics.csv")))
    assert [int(float(r["env_steps"])) for r in rows] == [0, 512, 1024]
    assert 0 < float(rows[-1]["sqil/alpha"]) and float(rows[-1]["sqil/q_expert"]) > float(rows[-1]["sqil/q_agent"])
    checkpoint = torch.load(tmp_path / "checkpoint.pt", weights_only=True)
    assert {"policy", "critic", "target_critic", "log_alpha"} <= set(checkpoint)


def test_bco_inverse_model_learns_the_ball_dynamics_from_random_play():
    torch.manual_seed(0)
    space = gym.spaces.Box(-1.0, 1.0, shape=mz.ACTION_SHAPE)
    explorer = UniformPolicy(space)
    env = make_env("maze2d", num_envs=32, coverage=1.0)
    obs, _ = env.reset(seed=0)
    model = InverseDynamics(mz.STATE_SHAPE, space)
    optimizer = torch.optim.Adam(model.parameters(), lr=3e-3)
    generator = torch.Generator().manual_seed(0)
    for _ in range(24):
        rollout, obs = collect_rollout(env, explorer, obs, 32)
        inverse_update(
            model,
            optimizer,
            rollout.states.flatten(0, 1),
            rollout.actions.flatten(0, 1),
            rollout.next_states().flatten(0, 1),
            64,
            generator,
        )
    held_out_env = make_env("maze2d", num_envs=32, coverage=1.0)
    held_out, _ = collect_rollout(held_out_env, explorer, held_out_env.reset(seed=12_345)[0], 32)
    actions = held_out.actions.flatten(0, 1)
    assert ((actions >= -1) & (actions <= 1)).all()
    inferred = model.infer(held_out.states.flatten(0, 1), held_out.next_states().flatten(0, 1))
    squared_error = ((inferred - actions) ** 2).sum(-1).mean()
    assert squared_error < 0.05  # predicting 0 would give 2/3 (two uniform [-1, 1] components)
