"""NAVIGATION: walls and doors, termination/truncation/autoreset, state layout, batch == singles,
seeding, coverage and the task registry."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode
from helpers import AGENT, DELTAS, GOAL, WALL, check_states, single_cell

from goalprox_tutorial import make_env, make_single_env
from goalprox_tutorial.experts import bfs_expert_actions, shortest_distances
from goalprox_tutorial.tasks import TASKS, get_task
from goalprox_tutorial.tasks import navigation as nav

RIGHT, DOWN, LEFT, UP = 0, 1, 2, 3


def test_action_deltas_match_the_documented_directions():
    for action, delta in DELTAS.items():
        assert tuple(nav.ACTION_DELTAS[action]) == delta


# --- walls and doors --------------------------------------------------------------------------


def test_walls_from_doors_layout():
    doors = np.array([[0, 7, 3, 5]])
    walls = nav.walls_from_doors(doors)[0]
    assert walls.shape == (19, 19) and walls.dtype == bool
    # border
    assert walls[0].all() and walls[-1].all() and walls[:, 0].all() and walls[:, -1].all()
    # the four doors: row 9 left at col 1 + 0, row 9 right at col 10 + 7,
    # column 9 top at row 1 + 3, column 9 bottom at row 10 + 5
    door_cells = {(9, 1), (9, 17), (4, 9), (15, 9)}
    for r, c in door_cells:
        assert not walls[r, c]
    inner = {(9, i) for i in range(19)} | {(i, 9) for i in range(19)}
    for r, c in inner - door_cells:
        assert walls[r, c], (r, c)
    # the rooms are open
    rooms = np.ones((19, 19), dtype=bool)
    rooms[[0, 9, 18], :] = rooms[:, [0, 9, 18]] = False
    assert not walls[rooms].any()
    assert rooms.sum() == nav.NUM_ROOM_CELLS == 256
    # exactly the base walls minus 4 doors
    assert walls.sum() == nav.BASE_WALLS.sum() - 4


def test_move_agents_walls_block_and_doors_pass():
    walls = nav.walls_from_doors(np.array([[0, 0, 0, 0]]))  # doors (9,1) (9,10) (1,9) (10,9)
    cases = [
        # (agent, action, expected)
        ((8, 1), DOWN, (9, 1)),  # into the row-9 door
        ((9, 1), DOWN, (10, 1)),  # out of it into the room below
        ((8, 2), DOWN, (8, 2)),  # the inner wall next to the door blocks
        ((1, 8), RIGHT, (1, 9)),  # into the column-9 door
        ((2, 8), RIGHT, (2, 8)),  # column-9 wall blocks
        ((10, 10), LEFT, (10, 9)),  # the bottom column-9 door
        ((10, 10), UP, (9, 10)),  # the right row-9 door
        ((10, 11), UP, (10, 11)),  # row-9 wall blocks
        ((1, 1), UP, (1, 1)),  # border walls block
        ((1, 1), LEFT, (1, 1)),
        ((17, 17), DOWN, (17, 17)),
        ((17, 17), RIGHT, (17, 17)),
        ((5, 5), RIGHT, (5, 6)),  # open room
        ((5, 5), UP, (4, 5)),
    ]
    agents = np.array([a for a, _, _ in cases])
    actions = np.array([act for _, act, _ in cases])
    moved = nav.move_agents(np.repeat(walls, len(cases), axis=0), agents, actions)
    np.testing.assert_array_equal(moved, np.array([e for _, _, e in cases]))


def _placed_env(agent, goal, doors=(0, 0, 0, 0), **kwargs):
    env = nav.NavigationVecEnv(num_envs=1, **kwargs)
    env.reset(seed=0)
    env.walls = nav.walls_from_doors(np.array([doors]))
    env.agent = np.array([agent])
    env.goal = np.array([goal])
    return env


@pytest.mark.parametrize(
    "agent, action, expected",
    [
        ((8, 2), DOWN, (8, 2)),  # inner wall
        ((8, 1), DOWN, (9, 1)),  # door
        ((1, 3), UP, (1, 3)),  # top border
        ((3, 17), RIGHT, (3, 17)),  # right border
        ((17, 3), DOWN, (17, 3)),  # bottom border
        ((3, 1), LEFT, (3, 1)),  # left border
    ],
)
def test_env_step_walls_block_doors_pass(agent, action, expected):
    env = _placed_env(agent, goal=(16, 16))
    obs, reward, terminated, truncated, _ = env.step(np.array([action]))
    np.testing.assert_array_equal(env.agent[0], expected)
    assert single_cell(obs[0, ..., AGENT]) == expected
    assert single_cell(obs[0, ..., GOAL]) == (16, 16)
    assert obs[0][expected][WALL] == 0
    assert not terminated[0] and not truncated[0] and reward[0] == 0


def test_walking_through_all_four_doors():
    env = _placed_env(agent=(1, 1), goal=(17, 17), doors=(0, 0, 0, 0))
    # doors at (9, 1), (9, 10), (1, 9), (10, 9).
    # (1,1) -R9-> (1,10) via door (1,9); -D9-> (10,10) via door (9,10); -L2-> (10,8) via door
    # (10,9); then U9 is blocked at once by the wall (9,8), so the agent stays at (10,8)
    path = [RIGHT] * 9 + [DOWN] * 9 + [LEFT, LEFT] + [UP] * 9
    for action in path:
        env.step(np.array([action]))
    np.testing.assert_array_equal(env.agent[0], (10, 8))
    # -L7-> (10,1); -U9-> (1,1) via door (9,1)
    for action in [LEFT] * 7 + [UP] * 9:
        env.step(np.array([action]))
    np.testing.assert_array_equal(env.agent[0], (1, 1))


# --- termination, truncation, autoreset --------------------------------------------------------


def test_reaching_the_goal_terminates_and_autoresets_same_step():
    env = _placed_env(agent=(5, 5), goal=(5, 6))
    obs, reward, terminated, truncated, info = env.step(np.array([RIGHT]))
    assert terminated.tolist() == [True]
    assert truncated.tolist() == [False]
    assert reward.tolist() == [1.0] and reward.dtype == np.float32
    assert info["success"].tolist() == [True]
    assert info["_final_obs"].tolist() == [True]
    final = info["final_obs"]
    assert final.shape == (1, 19, 19, 4)
    # the true last state: agent on the goal, both channels set, placed walls still there
    assert tuple(final[0, 5, 6]) == (0, 0, 1, 1)
    assert single_cell(final[0, ..., AGENT]) == (5, 6) == single_cell(final[0, ..., GOAL])
    check_states(final, agent_on_goal=[True])
    np.testing.assert_array_equal(final[0, ..., WALL], nav.walls_from_doors(np.array([[0, 0, 0, 0]]))[0])
    # obs is the first state of the next episode (episode 1 of seed 0)
    check_states(obs, agent_on_goal=[False])
    single = make_single_env("navigation")
    single.reset(seed=0)
    expected_next, _ = single.reset()
    np.testing.assert_array_equal(obs[0], expected_next)
    np.testing.assert_array_equal(obs[0], nav.render_states(env.walls, env.agent, env.goal)[0])
    assert env.elapsed_steps[0] == 0


def test_truncation_exactly_at_max_steps():
    env = _placed_env(agent=(1, 1), goal=(17, 17), max_steps=5)
    for t in range(1, 6):
        obs, reward, terminated, truncated, info = env.step(np.array([UP]))  # into the border
        assert not terminated[0] and reward[0] == 0 and not info["success"][0]
        if t < 5:
            assert not truncated[0], f"truncated early at step {t}"
            assert "final_obs" not in info
            np.testing.assert_array_equal(env.agent[0], (1, 1))
        else:
            assert truncated[0]
            assert info["_final_obs"].tolist() == [True]
            assert single_cell(info["final_obs"][0, ..., AGENT]) == (1, 1)
            assert single_cell(info["final_obs"][0, ..., GOAL]) == (17, 17)
            check_states(info["final_obs"], agent_on_goal=[False])
            # obs is already the next episode's first state
            assert not np.array_equal(obs[0], info["final_obs"][0])
            assert env.elapsed_steps[0] == 0


def test_default_max_steps_is_50():
    env = make_env("navigation", num_envs=3, seed=0)
    assert env.max_steps == 50 == TASKS["navigation"].default_max_steps
    env.agent[:] = (1, 1)
    env.goal[:] = (17, 17)
    for t in range(1, 51):
        _, _, terminated, truncated, _ = env.step(np.full(3, UP))
        assert not terminated.any()
        assert truncated.all() == (t == 50) and truncated.any() == (t == 50)


def test_autoreset_only_touches_finished_copies():
    env = nav.NavigationVecEnv(num_envs=3, max_steps=50)
    env.reset(seed=10)
    walls = nav.walls_from_doors(np.zeros((3, 4), dtype=np.int64))
    env.walls = walls.copy()
    env.agent = np.array([[5, 5], [5, 5], [1, 1]])
    env.goal = np.array([[5, 6], [7, 7], [17, 17]])
    obs, reward, terminated, truncated, info = env.step(np.array([RIGHT, RIGHT, UP]))
    assert terminated.tolist() == [True, False, False]
    assert info["_final_obs"].tolist() == [True, False, False]
    np.testing.assert_array_equal(env.agent[1:], [[5, 6], [1, 1]])
    np.testing.assert_array_equal(env.walls[1:], walls[1:])
    np.testing.assert_array_equal(obs[1:], info["final_obs"][1:])


def test_disabled_autoreset_keeps_the_final_state():
    env = _placed_env(agent=(5, 5), goal=(5, 6), autoreset_mode=AutoresetMode.DISABLED)
    obs, reward, terminated, truncated, info = env.step(np.array([RIGHT]))
    assert terminated[0] and reward[0] == 1
    assert "final_obs" not in info
    assert tuple(obs[0, 5, 6]) == (0, 0, 1, 1)


def test_single_env_refuses_to_step_after_the_episode_ends():
    env = make_single_env("navigation", max_steps=1)
    env.reset(seed=0)
    env.step(0)
    with pytest.raises(RuntimeError):
        env.step(0)


def test_step_before_reset_and_bad_actions_raise():
    env = nav.NavigationVecEnv(num_envs=2)
    with pytest.raises(RuntimeError):
        env.step(np.array([0, 0]))
    env.reset(seed=0)
    for bad in (np.array([0]), np.array([0, 4]), np.array([-1, 0]), np.array([[0, 0]])):
        with pytest.raises(ValueError):
            env.step(bad)


# --- state layout over many random steps --------------------------------------------------------


def test_state_invariants_over_random_steps():
    num_envs, steps = 64, 300
    env = make_env("navigation", num_envs=num_envs, seed=123, max_steps=20)
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=123)
    check_states(obs, agent_on_goal=np.zeros(num_envs, bool))
    seen_terminal = seen_truncated = 0
    for _ in range(steps):
        # half the time the BFS expert (so goals are reached), otherwise a random action
        expert = bfs_expert_actions(shortest_distances(env.walls, env.goal), env.agent)
        random = rng.integers(0, 4, num_envs)
        actions = np.where(rng.random(num_envs) < 0.5, expert, random)
        obs, reward, terminated, truncated, info = env.step(actions)
        assert not (terminated & truncated).any()
        np.testing.assert_array_equal(reward, terminated.astype(np.float32))
        np.testing.assert_array_equal(info["success"], terminated)
        # obs always shows a running episode: the agent is never on its goal
        check_states(obs, agent_on_goal=np.zeros(num_envs, bool))
        done = terminated | truncated
        if done.any():
            np.testing.assert_array_equal(info["_final_obs"], done)
            final = info["final_obs"][done]
            # a terminal state has agent on goal, a truncated one does not
            check_states(final, agent_on_goal=terminated[done])
            seen_terminal += int(terminated.sum())
            seen_truncated += int(truncated.sum())
        else:
            assert "final_obs" not in info
        # obs agrees with the env's public state
        np.testing.assert_array_equal(obs[..., AGENT].reshape(num_envs, -1).argmax(1), env.agent @ [19, 1])
        np.testing.assert_array_equal(obs[..., GOAL].reshape(num_envs, -1).argmax(1), env.goal @ [19, 1])
        np.testing.assert_array_equal(obs[..., WALL].astype(bool), env.walls)
    assert seen_terminal > 50 and seen_truncated > 50  # both kinds of episode end were exercised


# --- the batch equals N single envs ------------------------------------------------------------


def test_batch_equals_single_envs_step_for_step():
    num_envs, seed, steps = 6, 1000, 250
    batch = make_env("navigation", num_envs=num_envs, seed=seed, max_steps=15)
    singles = [make_single_env("navigation", max_steps=15) for _ in range(num_envs)]
    obs, _ = batch.reset(seed=seed)
    for i, env in enumerate(singles):
        single_obs, _ = env.reset(seed=seed + i)
        np.testing.assert_array_equal(obs[i], single_obs)
    rng = np.random.default_rng(1)
    endings = {"terminated": 0, "truncated": 0}
    for _ in range(steps):
        expert = bfs_expert_actions(shortest_distances(batch.walls, batch.goal), batch.agent)
        actions = np.where(rng.random(num_envs) < 0.6, expert, rng.integers(0, 4, num_envs))
        obs, reward, terminated, truncated, info = batch.step(actions)
        for i, env in enumerate(singles):
            s_obs, s_reward, s_term, s_trunc, s_info = env.step(int(actions[i]))
            assert (s_reward, s_term, s_trunc) == (reward[i], terminated[i], truncated[i])
            assert s_info["success"] == info["success"][i]
            if s_term or s_trunc:
                endings["terminated" if s_term else "truncated"] += 1
                np.testing.assert_array_equal(info["final_obs"][i], s_obs)
                s_obs, _ = env.reset()  # continues with the next episode of its seed
            np.testing.assert_array_equal(obs[i], s_obs)
    assert endings["terminated"] >= 10 and endings["truncated"] >= 10


def test_reset_with_a_list_of_seeds_equals_single_envs():
    seeds = [5, 99, 0, 12345]
    obs, _ = nav.NavigationVecEnv(num_envs=4).reset(seed=seeds)
    for i, s in enumerate(seeds):
        np.testing.assert_array_equal(obs[i], make_single_env("navigation").reset(seed=s)[0])


def test_check_env_passes():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # only "no spec, cannot test other render modes"
        check_env(make_single_env("navigation"))
        check_env(make_single_env("navigation", render_mode="rgb_array", coverage=0.25))


def test_single_env_render():
    env = make_single_env("navigation", render_mode="rgb_array")
    obs, _ = env.reset(seed=3)
    image = env.render()
    assert image.shape == (19, 19, 3) and image.dtype == np.uint8
    np.testing.assert_array_equal(env.unwrapped.state(), obs)
    assert make_single_env("navigation").render() is None


# --- seeding ----------------------------------------------------------------------------------


def _rollout(seed, num_envs=8, steps=60):
    env = make_env("navigation", num_envs=num_envs, seed=seed, max_steps=20)
    rng = np.random.default_rng(7)
    frames = [env.reset(seed=seed)[0]]
    for _ in range(steps):
        frames.append(env.step(rng.integers(0, 4, num_envs))[0])
    return np.stack(frames)


def test_same_seed_same_observations():
    np.testing.assert_array_equal(_rollout(42), _rollout(42))


def test_make_env_with_seed_is_already_reset():
    a = make_env("navigation", num_envs=4, seed=9)
    b, _ = make_env("navigation", num_envs=4).reset(seed=9)
    np.testing.assert_array_equal(nav.render_states(a.walls, a.agent, a.goal), b)


def test_different_seeds_different_layouts():
    a = make_env("navigation", num_envs=32, seed=0)
    b = make_env("navigation", num_envs=32, seed=1000)
    differs = (a.walls != b.walls).any(axis=(1, 2)) | (a.agent != b.agent).any(1) | (a.goal != b.goal).any(1)
    assert differs.all()
    assert not np.array_equal(_rollout(1), _rollout(2))
    # within one batch the copies (seeds s, s+1, ...) differ from each other too
    assert len({(a.walls[i].tobytes(), a.agent[i].tobytes(), a.goal[i].tobytes()) for i in range(32)}) == 32


def test_unseeded_resets_draw_fresh_layouts():
    a, _ = nav.NavigationVecEnv(num_envs=4).reset()
    b, _ = nav.NavigationVecEnv(num_envs=4).reset()
    assert not np.array_equal(a, b)


def test_door_positions_vary_across_episodes():
    env = make_single_env("navigation")
    env.reset(seed=0)
    doors = set()
    for _ in range(40):
        walls = env.unwrapped.state()[..., WALL].astype(bool)
        doors.add(
            (
                tuple(np.flatnonzero(~walls[9, 1:9])),
                tuple(np.flatnonzero(~walls[9, 10:18])),
                tuple(np.flatnonzero(~walls[1:9, 9])),
                tuple(np.flatnonzero(~walls[10:18, 9])),
            )
        )
        env.reset()
    assert all(len(segment) == 1 for config in doors for segment in config)  # one door per segment
    assert len(doors) > 30
    for segment in range(4):  # each segment's door moves
        assert len({config[segment] for config in doors}) >= 4


def test_reset_seed_none_after_seeding_continues_episodes():
    env = nav.NavigationVecEnv(num_envs=3)
    env.reset(seed=4)
    second, _ = env.reset()
    singles = []
    for i in range(3):
        s = make_single_env("navigation")
        s.reset(seed=4 + i)
        singles.append(s.reset()[0])
    np.testing.assert_array_equal(second, np.stack(singles))


def test_episode_random_integers_in_bounds_and_pure():
    seeds = np.arange(1000)
    episodes = np.arange(1000) % 7
    draws = nav.episode_random_integers(seeds, episodes, (8, 3, 256))
    assert draws.shape == (1000, 3) and draws.dtype == np.int64
    assert (draws >= 0).all() and (draws < [8, 3, 256]).all()
    assert set(np.unique(draws[:, 0])) == set(range(8))
    np.testing.assert_array_equal(draws, nav.episode_random_integers(seeds, episodes, (8, 3, 256)))
    np.testing.assert_array_equal(draws[10:20], nav.episode_random_integers(seeds[10:20], episodes[10:20], (8, 3, 256)))


# --- coverage ---------------------------------------------------------------------------------


def _cell_ids(cells):
    return set((np.asarray(cells) @ [19, 1]).tolist())


def test_coverage_cells_sizes_and_nesting():
    sets = {c: nav.coverage_cells(c) for c in (0.25, 0.5, 0.75, 1.0)}
    assert [len(sets[c]) for c in (0.25, 0.5, 0.75, 1.0)] == [64, 128, 192, 256]
    for cells in sets.values():
        assert cells.dtype == np.int64
        assert (np.diff(cells) > 0).all()  # sorted, no repeats
        assert cells.min() >= 0 and cells.max() < 256
    assert set(sets[0.25]) < set(sets[0.5]) < set(sets[0.75]) < set(sets[1.0]) == set(range(256))
    # the subsets are spread over the grid, not e.g. the first room
    rooms = {(r > 9, c > 9) for r, c in nav.ROOM_CELLS[sets[0.25]]}
    assert len(rooms) == 4


@pytest.mark.parametrize("coverage", [0, -0.1, 1.5, float("nan")])
def test_bad_coverage_raises(coverage):
    with pytest.raises(ValueError, match=r"\(0, 1\]"):
        nav.coverage_cells(coverage)
    with pytest.raises(ValueError, match=r"\(0, 1\]"):
        make_env("navigation", num_envs=1, coverage=coverage)


def test_coverage_one_env_uses_cells_outside_the_quarter_set():
    quarter = _cell_ids(nav.ROOM_CELLS[nav.coverage_cells(0.25)])
    env = make_env("navigation", num_envs=128, seed=0, coverage=1.0)
    starts, goals = set(), set()
    for _ in range(4):
        starts |= _cell_ids(env.agent)
        goals |= _cell_ids(env.goal)
        env.reset()
    assert starts - quarter and goals - quarter
    assert len(starts) > 200 and len(goals) > 200


@pytest.mark.parametrize("coverage", [0.25, 0.5])
def test_low_coverage_env_never_leaves_its_set(coverage):
    allowed = _cell_ids(nav.ROOM_CELLS[nav.coverage_cells(coverage)])
    env = make_env("navigation", num_envs=128, seed=0, coverage=coverage, max_steps=3)
    rng = np.random.default_rng(0)
    starts, goals = set(), set()
    for _ in range(5):
        assert (env.agent != env.goal).any(axis=1).all()  # start and goal are distinct
        starts |= _cell_ids(env.agent)
        goals |= _cell_ids(env.goal)
        env.reset()
    # also the episodes started by autoreset inside step()
    for _ in range(9):
        _, _, terminated, truncated, _ = env.step(rng.integers(0, 4, 128))
        done = terminated | truncated
        starts |= _cell_ids(env.agent[done])
        goals |= _cell_ids(env.goal[done])
    assert starts <= allowed and goals <= allowed
    assert len(starts) > 0.9 * len(allowed) and len(goals) > 0.9 * len(allowed)


# --- registry ---------------------------------------------------------------------------------


def test_unknown_task_names_the_known_ones():
    for make in (make_env, make_single_env, get_task):
        with pytest.raises(ValueError, match="unknown task 'nope'") as error:
            make("nope")
        assert "navigation" in str(error.value)


def test_task_spec_matches_the_env():
    spec = get_task("navigation")
    env = make_env("navigation", num_envs=2, seed=0)
    assert spec.state_shape == env.single_observation_space.shape == (19, 19, 4)
    assert spec.num_actions == env.single_action_space.n == 4
    assert env.observation_space.shape == (2, 19, 19, 4)
    assert env.params == {"coverage": 1.0, "max_steps": 50, "coverage_seed": 0}
