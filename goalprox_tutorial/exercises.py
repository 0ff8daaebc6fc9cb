"""Checks for the notebooks' exercises. Each ``check_*`` prints whether a learner's function
is right, on fixed random inputs, and never raises, so a notebook with an unfinished exercise
still runs from top to bottom. The reference solutions live in the package modules."""

from __future__ import annotations

from typing import Callable

import numpy as np

from goalprox_tutorial.experts import shortest_distances
from goalprox_tutorial.tasks.navigation import (
    ROOM_CELLS,
    render_states,
    sample_layouts,
    walls_from_doors,
)


def _random_layouts(count: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    doors, agent, goal = sample_layouts(np.full(count, seed), np.arange(count), np.arange(len(ROOM_CELLS)))
    return walls_from_doors(doors), agent, goal


def _cell(cell: np.ndarray) -> tuple[int, int]:
    return int(cell[0]), int(cell[1])


def _report(name: str, wrong: list[str], count: int) -> bool:
    if wrong:
        print(f"✗ {name}: wrong on {len(wrong)} of {count} cases, e.g. {wrong[0]}")
        return False
    print(f"✓ {name}: correct on all {count} cases")
    return True


def check_shortest_path_length(
    learner: Callable[[np.ndarray, tuple[int, int], tuple[int, int]], int | None], count: int = 100
) -> bool:
    """``learner(walls (19, 19) bool, start (row, col), goal (row, col)) -> moves``."""
    walls, agent, goal = _random_layouts(count, seed=12345)
    expected = shortest_distances(walls, goal)[np.arange(count), agent[:, 0], agent[:, 1]]
    wrong = []
    for i in range(count):
        answer = learner(walls[i], _cell(agent[i]), _cell(goal[i]))
        if answer is None:
            print("… shortest_path_length: not done yet (it returned None)")
            return False
        if answer != expected[i]:
            wrong.append(f"start {_cell(agent[i])}, goal {_cell(goal[i])}: got {answer}, expected {expected[i]}")
    return _report("shortest_path_length", wrong, count)


def check_one_hot_state(
    learner: Callable[[np.ndarray, tuple[int, int], tuple[int, int]], np.ndarray | None], count: int = 20
) -> bool:
    """``learner(walls (19, 19) bool, agent (row, col), goal (row, col)) -> state (19, 19, 4)``."""
    walls, agent, goal = _random_layouts(count, seed=54321)
    expected = render_states(walls, agent, goal)
    wrong = []
    for i in range(count):
        answer = learner(walls[i], _cell(agent[i]), _cell(goal[i]))
        if answer is None:
            print("… one_hot_state: not done yet (it returned None)")
            return False
        answer = np.asarray(answer)
        if answer.shape != expected[i].shape or not np.array_equal(answer, expected[i]):
            bad = "shape " + str(answer.shape) if answer.shape != expected[i].shape else "values"
            wrong.append(f"agent {_cell(agent[i])}, goal {_cell(goal[i])}: {bad} differ")
    return _report("one_hot_state", wrong, count)
