"""Figures used by the notebooks: grid states, demonstration paths, coverage splits."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes

from goalprox_tutorial.demos import Demonstrations
from goalprox_tutorial.tasks.navigation import (
    GRID_SIZE,
    ROOM_CELLS,
    WALL,
    agent_cells,
    coverage_cells,
    goal_cells,
    states_to_rgb,
)


def _axes(ax: Axes | None, size: float = 4.0) -> Axes:
    return ax if ax is not None else plt.subplots(figsize=(size, size))[1]


def _style_grid(ax: Axes, title: str | None) -> None:
    ax.set_xticks([])
    ax.set_yticks([])
    if title:
        ax.set_title(title)


def plot_state(state: np.ndarray, ax: Axes | None = None, title: str | None = None) -> Axes:
    """Draw one NAVIGATION state (19, 19, 4): walls grey, agent red, goal green."""
    ax = _axes(ax)
    ax.imshow(states_to_rgb(state))
    _style_grid(ax, title)
    return ax


def plot_demo_paths(
    demos: Demonstrations, indices: list[int] | range, ax: Axes | None = None, title: str | None = None
) -> Axes:
    """Draw the agent's path of each demonstration in ``indices``, over the first one's walls.

    Doors move between episodes, so paths of different demonstrations may cross a wall drawn
    here; use one index to see a path with its own walls.
    """
    ax = _axes(ax)
    first = demos.observations[indices[0]][0]
    ax.imshow(np.where(first[..., WALL:WALL + 1] == 1, 90, 250).repeat(3, -1).astype(np.uint8))
    colours = plt.cm.viridis(np.linspace(0, 1, len(indices)))
    for colour, i in zip(colours, indices):
        path = agent_cells(demos.observations[i])  # (T + 1, 2) as (row, col)
        ax.plot(path[:, 1], path[:, 0], "-", color=colour, lw=2, alpha=0.8)
        ax.plot(path[0, 1], path[0, 0], "o", color=colour, ms=6)
        ax.plot(path[-1, 1], path[-1, 0], "*", color=colour, ms=12, mec="k")
    _style_grid(ax, title or "demonstrations: o start, * goal")
    return ax


def plot_coverage(
    coverage: float, demos: Demonstrations | None = None, ax: Axes | None = None, title: str | None = None
) -> Axes:
    """Shade the room cells allowed at ``coverage`` and mark the goals of ``demos`` (cf. Fig. 12)."""
    ax = _axes(ax)
    image = np.full((GRID_SIZE, GRID_SIZE, 3), 90, dtype=np.uint8)  # walls
    image[ROOM_CELLS[:, 0], ROOM_CELLS[:, 1]] = 250  # held-out room cells: white
    allowed = ROOM_CELLS[coverage_cells(coverage)]
    image[allowed[:, 0], allowed[:, 1]] = (250, 170, 170)  # allowed cells: light red
    ax.imshow(image)
    if demos is not None:
        goals = np.array([goal_cells(o[0]) for o in demos.observations])
        ax.plot(goals[:, 1], goals[:, 0], "s", color="crimson", ms=5, label="demo goals")
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.02), frameon=False)
    _style_grid(ax, title or f"coverage {coverage:.0%}: {len(allowed)} of {len(ROOM_CELLS)} cells")
    return ax
