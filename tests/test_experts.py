"""The BFS expert: distances against a plain-Python BFS, and paths of exactly that length."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import python_bfs

from goalprox_tutorial.experts import UNREACHABLE, bfs_expert_actions, optimal_actions, shortest_distances
from goalprox_tutorial.tasks import navigation as nav


def _random_layouts(n, seed, coverage=1.0):
    doors, agent, goal = nav.sample_layouts(
        np.arange(n) + seed, np.zeros(n, dtype=np.uint64), nav.coverage_cells(coverage)
    )
    return nav.walls_from_doors(doors), agent, goal


def test_a_walled_off_open_cell_is_minus_one():
    walls, _, goal = _random_layouts(1, seed=5)
    before = shortest_distances(walls, goal)[0]
    cell = np.unravel_index(np.argmax(before), before.shape)  # the open cell farthest from the goal
    assert before[cell] > 0
    for dr, dc in ((0, 1), (1, 0), (0, -1), (-1, 0)):  # wall in its four neighbours; it stays open
        walls[0, cell[0] + dr, cell[1] + dc] = True
    assert not walls[0][cell]
    distances = shortest_distances(walls, goal)[0]
    assert distances[cell] == UNREACHABLE == -1
    np.testing.assert_array_equal(distances, python_bfs(walls[0], goal[0]))


def test_shortest_distances_equal_python_bfs_on_navigation_layouts():
    walls, _, goal = _random_layouts(40, seed=3)
    distances = shortest_distances(walls, goal)
    assert distances.shape == (40, 19, 19) and distances.dtype == np.int64
    for i in range(40):
        np.testing.assert_array_equal(distances[i], python_bfs(walls[i], goal[i]))
    # four rooms with four doors: every room cell is reachable, no wall is
    assert (distances[~walls] >= 0).all() and (distances[walls] == UNREACHABLE).all()


@pytest.mark.parametrize("shape, density", [((19, 19), 0.3), ((7, 13), 0.4), ((12, 5), 0.2)])
def test_shortest_distances_equal_python_bfs_on_random_mazes(shape, density):
    """Arbitrary walls (no border, cut-off regions, non-square grids)."""
    rng = np.random.default_rng([shape[0], shape[1]])
    n = 25
    walls = rng.random((n, *shape)) < density
    goal = np.stack([rng.integers(0, shape[0], n), rng.integers(0, shape[1], n)], axis=1)
    walls[np.arange(n), goal[:, 0], goal[:, 1]] = False
    distances = shortest_distances(walls, goal)
    unreachable_seen = False
    for i in range(n):
        expected = python_bfs(walls[i], goal[i])
        np.testing.assert_array_equal(distances[i], expected)
        unreachable_seen |= bool(((expected == -1) & ~walls[i]).any())
    assert unreachable_seen  # the mazes really had cut-off open cells


@pytest.mark.parametrize("use_rng", [False, True])
def test_following_the_expert_takes_exactly_the_bfs_distance(use_rng):
    n = 200
    walls, agent, goal = _random_layouts(n, seed=11)
    distances = shortest_distances(walls, goal)
    start_distance = distances[np.arange(n), agent[:, 0], agent[:, 1]]
    assert (start_distance > 0).all()
    rng = np.random.default_rng(0) if use_rng else None
    steps = np.zeros(n, dtype=np.int64)
    arrived = np.zeros(n, dtype=bool)
    for t in range(1, start_distance.max() + 1):
        actions = bfs_expert_actions(distances, agent, rng)
        moved = nav.move_agents(walls, agent, actions)
        # every step of an agent that has not arrived gets exactly one closer
        before = distances[np.arange(n), agent[:, 0], agent[:, 1]]
        after = distances[np.arange(n), moved[:, 0], moved[:, 1]]
        np.testing.assert_array_equal(after[~arrived], before[~arrived] - 1)
        agent = np.where(arrived[:, None], agent, moved)
        now = (agent == goal).all(axis=1) & ~arrived
        steps[now] = t
        arrived |= now
    assert arrived.all()
    np.testing.assert_array_equal(steps, start_distance)


def test_expert_ties_are_broken_by_the_rng_and_lowest_index_without():
    # open 5x5 room, goal in the bottom-right corner: from the top-left both right and down are optimal
    walls = np.zeros((1, 5, 5), dtype=bool)
    distances = shortest_distances(walls, np.array([[4, 4]]))
    agent = np.array([[0, 0]])
    assert bfs_expert_actions(distances, agent).tolist() == [0]  # right, the lowest index
    picks = {int(bfs_expert_actions(distances, agent, np.random.default_rng(s))[0]) for s in range(20)}
    assert picks == {0, 1}
    assert optimal_actions(distances, agent).tolist() == [[True, True, False, False]]


def test_expert_on_goal_or_cut_off_gets_action_zero():
    walls = np.zeros((2, 5, 5), dtype=bool)
    walls[1, :, 2] = True  # grid 1: a wall splits the room
    distances = shortest_distances(walls, np.array([[2, 2], [0, 4]]))
    assert bfs_expert_actions(distances, np.array([[2, 2], [0, 0]])).tolist() == [0, 0]
    assert not optimal_actions(distances, np.array([[2, 2], [0, 0]])).any()
