"""Figures used by the notebooks: grid states, demonstration paths, coverage splits, training
curves, and the sweep figure of ``python -m goalprox_tutorial plot`` (cf. the paper's Figure 7).

Two colour conventions hold in every figure of the package and the notebooks (``styles.py``,
whose names are importable from here):

- **one colour per method** (``METHOD_COLORS``, ``method_style``): goal proximity is always blue,
  GAIfO-s orange, and so on; a variant such as ``goalprox+no-online`` is a shade of its method's
  colour with a line style of its own, so a method's variants read as one family;
- **the agent red, the goal green** (``AGENT_COLOR``, ``GOAL_COLOR``): NAVIGATION's grid, the
  start and goal cells of MAZE2D, and the rendered MuJoCo frames (MAZE2D's ball and goal,
  FETCH's target, ANT's flag).
"""

from __future__ import annotations

from typing import Any

import matplotlib
import matplotlib.colors
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from goalprox_tutorial.demos import Demonstrations
from goalprox_tutorial.styles import (  # noqa: F401 (METHOD_COLORS, VARIANTS, method_of: re-exported for the notebooks)
    AGENT_COLOR,
    GOAL_COLOR,
    METHOD_COLORS,
    VARIANTS,
    method_color,
    method_of,
    method_style,
)
from goalprox_tutorial.tasks.navigation import (
    GRID_SIZE,
    ROOM_CELLS,
    WALL,
    agent_cells,
    coverage_cells,
    goal_cells,
    states_to_rgb,
)


def _legend(ax: Axes, where: str | None, **kwargs: Any) -> None:
    if where == "outside":  # to the right of the panel, clear of the data
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, frameon=False, **kwargs)
    elif where == "below":  # under the panel's x-axis label, two columns
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, frameon=False, **kwargs)
    elif where is not None:
        ax.legend(loc=where, **kwargs)


# --- grids, mazes, frames ------------------------------------------------------------------------


def _axes(ax: Axes | None, size: float = 4.0) -> Axes:
    return ax if ax is not None else plt.subplots(figsize=(size, size))[1]


def _style_grid(ax: Axes, title: str | None) -> None:
    ax.set_xticks([])
    ax.set_yticks([])
    if title:
        ax.set_title(title)


def plot_state(state: np.ndarray, ax: Axes | None = None, title: str | None = None) -> Axes:
    """Draw one NAVIGATION state (19, 19, 4): walls grey, the agent red, the goal green."""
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
    ax.imshow(np.where(first[..., WALL : WALL + 1] == 1, 90, 250).repeat(3, -1).astype(np.uint8))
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
    """Shade the room cells allowed at ``coverage`` (light blue: the cells starts and goals are
    drawn from) and mark the goals of ``demos`` in the goal's green (cf. Fig. 12)."""
    ax = _axes(ax)
    image = np.full((GRID_SIZE, GRID_SIZE, 3), 90, dtype=np.uint8)  # walls
    image[ROOM_CELLS[:, 0], ROOM_CELLS[:, 1]] = 250  # held-out room cells: white
    allowed = ROOM_CELLS[coverage_cells(coverage)]
    image[allowed[:, 0], allowed[:, 1]] = (170, 200, 240)  # allowed cells (starts and goals): light blue
    ax.imshow(image)
    if demos is not None:
        goals = np.array([goal_cells(o[0]) for o in demos.observations])
        ax.plot(goals[:, 1], goals[:, 0], "s", color=GOAL_COLOR, ms=5, label="demonstrations' goals")
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.02), frameon=False)
    _style_grid(ax, title or f"coverage {coverage:.0%}: {len(allowed)} of {len(ROOM_CELLS)} cells")
    return ax


def plot_grid_values(
    values: np.ndarray,
    cells: np.ndarray,
    walls: np.ndarray,
    goal: np.ndarray | None = None,
    ax: Axes | None = None,
    title: str | None = None,
    cmap: str = "viridis",
    vmin: float | None = None,
    vmax: float | None = None,
    norm: matplotlib.colors.Normalize | None = None,
) -> Axes:
    """Heatmap of ``values`` (K,) at grid ``cells`` (K, 2), walls (19, 19) in grey, goal as a star.
    ``norm`` (e.g. ``matplotlib.colors.PowerNorm(0.4, 0, 1)``, which spreads the low values) replaces
    ``vmin`` and ``vmax``."""
    ax = _axes(ax)
    grid = np.full(walls.shape, np.nan)
    grid[cells[:, 0], cells[:, 1]] = values
    ax.imshow(np.where(walls, 90, 255)[..., None].repeat(3, -1).astype(np.uint8))
    limits = {"norm": norm} if norm is not None else {"vmin": vmin, "vmax": vmax}
    image = ax.imshow(np.ma.masked_invalid(grid), cmap=cmap, **limits)
    if goal is not None:
        ax.plot(goal[1], goal[0], "*", color="white", ms=13, mec="k")
    plt.colorbar(image, ax=ax, fraction=0.046, pad=0.04)
    _style_grid(ax, title)
    return ax


def fraction_key(key: str) -> bool:
    """Whether metric ``key`` is a fraction in [0, 1] (goal completion, a discriminator's accuracy)."""
    return "goal_completion" in key or key.endswith("accuracy")


def plot_curves(
    runs: dict[str, list[list[dict[str, float]]]],
    key: str = "goal_completion",
    ax: Axes | None = None,
    title: str | None = None,
    colors: dict[str, str] | None = None,
    ylabel: str | None = None,
    linestyles: dict[str, Any] | None = None,
    legend: str | None = "best",
    bounds: tuple[float, float] | None = None,
) -> Axes:
    """``key`` against environment steps; ``runs`` maps a label to a list of runs' metric rows
    (each run a list of dicts). Several runs under one label are drawn as mean +- std, the band
    clipped to ``bounds`` (by default [0, 1] for a fraction, ``fraction_key``). A label whose runs
    have a single evaluation (BC: no environment interaction) is drawn as a flat dashed line with
    its band across the panel. Each label is drawn in its method's colour and line style
    (``method_style``), unless ``colors`` or ``linestyles`` name it. ``legend`` is a matplotlib
    ``loc``, ``"outside"`` (to the right of the panel), ``"below"`` (under it) or None. The y-axis
    is labelled ``ylabel``, else by ``key`` unless an earlier call on ``ax`` labelled it (several
    measures on one panel keep the first one's label)."""
    ax = ax if ax is not None else plt.subplots(figsize=(6, 4))[1]
    low, high = bounds if bounds is not None else (0.0, 1.0) if fraction_key(key) else (-np.inf, np.inf)
    for label, label_runs in runs.items():
        if not any(key in row for run in label_runs for row in run):
            continue  # a method that does not log ``key`` (BC has no training episodes)
        steps = np.array([row["env_steps"] for row in label_runs[0]], dtype=float)
        length = min(len(run) for run in label_runs)
        values = np.array([[float(row.get(key, np.nan)) for row in run[:length]] for run in label_runs])
        mean, std = values.mean(0), values.std(0)
        name = f"{label} ({len(label_runs)} seed{'s' * (len(label_runs) > 1)})"
        style = method_style(label)
        color = (colors or {}).get(label, style.get("color"))
        linestyle = (linestyles or {}).get(label, style.get("linestyle", "-"))
        if length == 1:
            line = ax.axhline(mean[0], color=color, ls="--", label=name)
            if len(label_runs) > 1:
                band = np.clip([mean[0] - std[0], mean[0] + std[0]], low, high)
                ax.axhspan(*band, color=line.get_color(), alpha=0.2)
            continue
        (line,) = ax.plot(steps[:length], mean, color=color, ls=linestyle, label=name)
        if len(label_runs) > 1:
            band = np.clip(mean - std, low, high), np.clip(mean + std, low, high)
            ax.fill_between(steps[:length], *band, color=line.get_color(), alpha=0.15, lw=0)
    ax.set_xlabel("environment steps")
    if ylabel is not None or not ax.get_ylabel():
        ax.set_ylabel(ylabel or key.replace("_", " "))
    _legend(ax, legend)
    ax.grid(alpha=0.3)
    if title:
        ax.set_title(title)
    return ax


def plot_maze(
    coverage: float | None = None,
    demos: Demonstrations | None = None,
    ax: Axes | None = None,
    title: str | None = None,
) -> Axes:
    """The MAZE2D maze (walls dark) in world coordinates; with ``coverage`` its start cells (squares
    in the agent's red) and goal cells (circles in the goal's green); with ``demos`` the paths of
    the demonstrations, each ending at its goal (a green star)."""
    from goalprox_tutorial.tasks import maze2d

    ax = _axes(ax)
    half = maze2d.MAZE_MAP.shape[0] / 2
    ax.imshow(maze2d.MAZE_MAP, cmap="Greys", vmin=0, vmax=1.6, extent=(-half, half, -half, half))
    if coverage is not None:
        starts, goals = (maze2d.cell_centres(maze2d.FREE_CELLS[c]) for c in maze2d.coverage_cells(coverage))
        ax.scatter(starts[:, 0] - 0.15, starts[:, 1], marker="s", s=60, color=AGENT_COLOR, label="start cells")
        ax.scatter(goals[:, 0] + 0.15, goals[:, 1], marker="o", s=60, color=GOAL_COLOR, label="goal cells")
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=2, fontsize=7, frameon=False)
    for states in [] if demos is None else demos.observations:
        ax.plot(states[:, 0], states[:, 1], lw=0.8, alpha=0.6)
        ax.plot(*states[-1, 4:6], "*", color=GOAL_COLOR, mec="k", mew=0.4, ms=7)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(
        title
        or (
            "MAZE2D"
            if coverage is None
            else f"coverage {coverage:.0%}: {len(maze2d.coverage_cells(coverage)[0])} start and goal cells"
        )
    )
    return ax


def plot_maze_values(
    values: np.ndarray,
    states: np.ndarray,
    ax: Axes | None = None,
    title: str | None = None,
    vmin: float | None = None,
    vmax: float | None = None,
    norm: matplotlib.colors.Normalize | None = None,
) -> Axes:
    """Heatmap over the MAZE2D maze of ``values`` (K,) at the ball positions of ``states`` (K, 6)
    (``maze2d.states_at_rest_over_the_maze``), their goal as a star; ``norm`` as in
    ``plot_grid_values``."""
    from goalprox_tutorial.tasks import maze2d

    ax = plot_maze(ax=ax, title=title)
    per_cell = round(np.sqrt(len(states) / maze2d.NUM_FREE_CELLS))
    size = (ax.get_window_extent().width / maze2d.MAZE_MAP.shape[0] / per_cell * 72 / ax.figure.dpi) ** 2
    limits = {"norm": norm} if norm is not None else {"vmin": vmin, "vmax": vmax}
    image = ax.scatter(states[:, 0], states[:, 1], c=values, marker="s", s=size, linewidths=0, **limits)
    ax.plot(*states[0, 4:6], "*", color="white", ms=13, mec="k")
    plt.colorbar(image, ax=ax, fraction=0.046, pad=0.04)
    return ax


def plot_filmstrip(
    frames: np.ndarray, titles: list[str] | None = None, height: float = 2.0, suptitle: str | None = None
) -> Figure:
    """Frames (F, H, W, 3) side by side in one row (e.g. from ``rendering.episode_frames``), each
    with its ``titles`` entry; ``suptitle`` goes above the row, clear of the frames' titles."""
    width = height * frames.shape[2] / frames.shape[1]
    extra = 0.35 if suptitle else 0.0  # inches above the frames' titles
    figure, axes = plt.subplots(1, len(frames), figsize=(width * len(frames), height + extra), squeeze=False)
    for i, (ax, frame) in enumerate(zip(axes[0], frames)):
        ax.imshow(frame)
        ax.set_axis_off()
        if titles is not None:
            ax.set_title(titles[i], fontsize=9)
    if suptitle:
        figure.suptitle(suptitle, fontsize=10)
    figure.tight_layout()
    return figure


def setting_title(setting: str) -> str:
    """A panel title for a results setting: ``"cov0.25"`` -> ``"coverage 25%"``,
    ``"noise1.75"`` -> ``"noise 1.75x"``."""
    if setting.startswith("cov"):
        return f"coverage {float(setting[3:]):.0%}"
    if setting.startswith("noise"):
        return f"noise {float(setting[5:]):g}x"
    return setting


def plot_across_settings(
    curves: dict[str, dict[str, list[list[dict[str, float]]]]],
    settings: list[str],
    methods: list[str],
    reference: dict[str, dict[str, float]] | None = None,
    ax: Axes | None = None,
    title: str | None = None,
) -> Axes:
    """Final goal completion against the setting (the paper's Figure 7): for each of ``methods``
    the mean +- std over its runs' last evaluations at each of ``settings`` (``curves[setting]
    [method]``, as ``experiments.load_curves`` reads them; a setting without runs is left out),
    and ``reference[setting][method]`` (e.g. ``experiments.paper_generalisation``) as hollow
    markers on a dotted line of the same colour; each method in its colour (``method_color``).
    Error bars are clipped to [0, 1]."""
    ax = _axes(ax, 5.0)
    x = np.arange(len(settings))
    for i, method in enumerate(methods):
        color = method_color(method) or f"C{i}"
        finals = [[run[-1]["goal_completion"] for run in curves.get(s, {}).get(method, [])] for s in settings]
        shown = [j for j, values in enumerate(finals) if values]
        if shown:
            mean = np.array([np.mean(finals[j]) for j in shown])
            std = np.array([np.std(finals[j]) for j in shown])
            yerr = np.stack([mean - np.clip(mean - std, 0, 1), np.clip(mean + std, 0, 1) - mean])
            ax.errorbar(x[shown], mean, yerr=yerr, color=color, marker="o", capsize=3, label=f"{method} (ours)")
        paper = [(j, (reference or {}).get(s, {}).get(method)) for j, s in enumerate(settings)]
        paper = [(j, value) for j, value in paper if value is not None]
        if paper:
            ax.plot(*zip(*paper), ":", color=color, marker="o", mfc="none", label=f"{method} (paper)")
    ax.set_xticks(x, [setting_title(s) for s in settings])
    ax.set_ylim(-0.02, 1.02)
    ax.set_ylabel("final goal completion")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    if title:
        ax.set_title(title)
    return ax


def plot_sweep(
    curves: dict[str, dict[str, list[list[dict[str, float]]]]],
    key: str = "goal_completion",
    colors: dict[str, str] | None = None,
    title: str | None = None,
    reference: dict[str, dict[str, float]] | None = None,
    columns: int | None = None,
) -> Figure:
    """One panel per setting (``curves[setting][method]``: runs' metric rows, as
    ``experiments.load_curves`` reads them), in one row or in rows of ``columns`` panels; mean +- std
    across seeds, each method in its colour and line style in every panel (``method_style``;
    ``colors`` overrides it; a label that names no method gets a colour of its own), one legend for
    the figure. ``reference[setting][method]`` (e.g. ``experiments.paper_numbers``) is drawn as a
    triangle of the method's colour on the panel's right edge."""
    if not curves:
        raise ValueError("no finished runs to plot")
    logged = {k for by_method in curves.values() for runs in by_method.values() for run in runs for r in run for k in r}
    if key not in logged:
        raise ValueError(f"no run logs {key!r}; logged: {', '.join(sorted(logged))}")
    methods = list(dict.fromkeys(method for by_method in curves.values() for method in by_method))
    colors = {m: method_color(m) for m in methods} | dict(colors or {})
    uncoloured = [m for m in methods if colors[m] is None]  # labels that name no method
    colors.update({m: matplotlib.colormaps["tab20b"](i % 20) for i, m in enumerate(uncoloured)})
    linestyles = {m: method_style(m).get("linestyle", "-") for m in methods}
    has_reference = bool(reference and any(reference.get(setting) for setting in curves))
    legend_rows = 1 + (len(methods) + has_reference - 1) // 4
    if columns is None:  # one row
        nrows, ncols = 1, len(curves)
        width, height = max(4.2 * len(curves), 1.3 * len(methods) + 1.5), 3.8  # room for the title and the legend
        bottom = 0.06 * legend_rows + 0.04
    else:
        ncols = min(columns, len(curves))
        nrows = -(-len(curves) // ncols)
        width, height = 4.6 * ncols, 3.3 * nrows + 0.25 * legend_rows + 0.1
        bottom = (0.25 * legend_rows + 0.1) / height
    fig, grid = plt.subplots(nrows, ncols, figsize=(width, height), sharey=True, squeeze=False)
    axes = grid.reshape(1, -1)
    for ax in axes[0, len(curves) :]:
        ax.set_visible(False)
    for ax, (setting, by_method) in zip(axes[0], curves.items()):
        plot_curves(
            by_method, key, ax=ax, title=setting_title(setting), colors=colors, linestyles=linestyles, legend=None
        )
        if key.startswith("goal_completion"):
            ax.set_ylim(-0.02, 1.02)
        for method, value in (reference or {}).get(setting, {}).items():
            if method in by_method:
                ax.plot(1, value, "<", color=colors[method], transform=ax.get_yaxis_transform(), clip_on=False, ms=7)
    for ax in grid[:, 1:].flat:
        ax.set_ylabel("")
    flat = {m for m in methods if all(len(run) == 1 for by_method in curves.values() for run in by_method.get(m, []))}
    handles = [Line2D([], [], color=colors[m], ls="--" if m in flat else linestyles[m], label=m) for m in methods]
    if has_reference:
        handles.append(Line2D([], [], color="grey", marker="<", ls="", label="paper, 5M steps"))
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 4), frameon=False)
    if title:
        fig.suptitle(title, fontsize="medium")
    fig.tight_layout(rect=(0, bottom, 1, 1))
    return fig
