"""The shared palette: every method and preset has its colour and line style, the plotting functions
draw with them, bands stay within a fraction's [0, 1], and the agent and the goal have one colour
each in the grid, the maze plots and the rendered frames."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.colors  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from goalprox_tutorial import plotting  # noqa: E402
from goalprox_tutorial.config import METHODS  # noqa: E402
from goalprox_tutorial.presets import PRESETS  # noqa: E402
from goalprox_tutorial.tasks import navigation  # noqa: E402


def rows(values, steps=1000):
    return [{"env_steps": i * steps, "goal_completion": v} for i, v in enumerate(values)]


def test_every_method_and_preset_has_a_colour_and_the_methods_differ():
    assert set(plotting.METHOD_COLORS) == set(METHODS)
    colours = [matplotlib.colors.to_hex(c) for c in plotting.METHOD_COLORS.values()]
    assert len(set(colours)) == len(colours)
    assert set(PRESETS) <= set(plotting.VARIANTS)
    for method in METHODS:
        assert plotting.method_style(method) == {"color": plotting.METHOD_COLORS[method], "linestyle": "-"}
        styles = {tuple(map(str, plotting.method_style(f"{method}+{p}").values())) for p in plotting.VARIANTS[:12]}
        assert len(styles) == 12  # twelve variants of one method drawn together stay distinct
        assert plotting.METHOD_COLORS[method] not in {color for color, _ in styles}


def test_labels_name_their_method():
    assert plotting.method_of("gaifo-s") == ("gaifo-s", None)
    assert plotting.method_of("gaifo (3 seeds)") == ("gaifo", None)
    assert plotting.method_of("GAIfO-s, stochastic") == ("gaifo-s", None)
    assert plotting.method_of("goalprox+delta0.8") == ("goalprox", "delta0.8")
    assert plotting.method_of("goalprox+no-online (5 seeds)") == ("goalprox", "no-online")
    assert plotting.method_of("bcoracle") == (None, None) and plotting.method_of("random") == (None, None)
    assert plotting.method_style("random") == {}
    assert plotting.method_color("goalprox (ours), stochastic") == plotting.METHOD_COLORS["goalprox"]


def test_plot_curves_and_plot_sweep_draw_the_palette_and_clip_bands():
    runs = {"goalprox": [rows([0.0, 0.9, 1.0]), rows([0.0, 0.5, 0.6])], "goalprox+no-online": [rows([0.1, 0.2, 0.3])]}
    ax = plotting.plot_curves(runs)
    lines = {line.get_label().split(" (")[0]: line for line in ax.get_lines()}
    assert matplotlib.colors.to_hex(lines["goalprox"].get_color()) == plotting.METHOD_COLORS["goalprox"]
    assert lines["goalprox+no-online"].get_color() == plotting.method_color("goalprox+no-online")
    assert (
        lines["goalprox+no-online"].get_linestyle() == plotting.method_style("goalprox+no-online")["linestyle"] != "-"
    )
    (band,) = ax.collections
    assert band.get_paths()[0].vertices[:, 1].max() <= 1.0  # mean + std of the last point is above 1
    plt.close("all")

    figure = plotting.plot_sweep({"cov0.25": runs | {"bc": [rows([0.4]), rows([0.5])]}})
    legend = {h.get_label(): h for h in figure.legends[0].legend_handles}
    assert matplotlib.colors.to_hex(legend["goalprox"].get_color()) == plotting.METHOD_COLORS["goalprox"]
    assert legend["bc"].get_color() == plotting.METHOD_COLORS["bc"] and legend["bc"].get_linestyle() == "--"
    assert legend["goalprox+no-online"].get_linestyle() == lines["goalprox+no-online"].get_linestyle()
    plt.close(figure)

    ax = plotting.plot_across_settings({"cov0.25": {"gail": runs["goalprox"]}}, ["cov0.25"], ["gail"])
    assert matplotlib.colors.to_hex(ax.get_lines()[0].get_color()) == plotting.METHOD_COLORS["gail"]
    plt.close("all")


FRACTIONS = [("goal_completion", True), ("discriminator/agent_accuracy", True), ("reward/raw_mean", False)]


@pytest.mark.parametrize("key,expected", FRACTIONS)
def test_fraction_keys(key, expected):
    assert plotting.fraction_key(key) is expected


def test_the_agent_is_red_and_the_goal_green_everywhere():
    state = np.zeros((1, 3, 4), dtype=np.uint8)
    state[0, 0, navigation.AGENT] = state[0, 1, navigation.GOAL] = state[0, 2, navigation.EMPTY] = 1
    rgb = navigation.states_to_rgb(state)
    assert tuple(rgb[0, 0]) == navigation.AGENT_RGB and tuple(rgb[0, 1]) == navigation.GOAL_RGB
    assert plotting.AGENT_COLOR == matplotlib.colors.to_hex(np.array(navigation.AGENT_RGB) / 255)
    assert plotting.GOAL_COLOR == matplotlib.colors.to_hex(np.array(navigation.GOAL_RGB) / 255)
    ax = plotting.plot_maze(coverage=0.5)
    starts, goals = ax.collections[:2]
    assert matplotlib.colors.to_hex(starts.get_facecolor()[0]) == plotting.AGENT_COLOR
    assert matplotlib.colors.to_hex(goals.get_facecolor()[0]) == plotting.GOAL_COLOR
    plt.close("all")


def test_sweep_in_rows_legends_below_and_heatmaps_stretched_at_low_values():
    runs = {"goalprox": [rows([0.0, 0.5, 0.9])], "gail": [rows([0.0, 0.2, 0.4])]}
    figure = plotting.plot_sweep({"cov1.0": runs, "cov0.5": runs, "cov0.25": runs}, columns=2)
    assert len(figure.axes) == 4 and [ax.get_visible() for ax in figure.axes] == [True, True, True, False]
    assert figure.axes[0].get_ylabel() and not figure.axes[1].get_ylabel() and figure.axes[2].get_ylabel()
    plt.close(figure)
    ax = plotting.plot_curves(runs, legend="below")
    assert ax.get_legend() is not None and ax.get_legend()._loc == 9  # upper center, under the axes
    assert plotting.plot_curves(runs, legend=None).get_legend() is None
    plt.close("all")
    walls = np.zeros((3, 3), dtype=bool)
    cells = np.array([[0, 0], [1, 1], [2, 2]])
    norm = matplotlib.colors.PowerNorm(0.4, vmin=0, vmax=1)
    ax = plotting.plot_grid_values(np.array([0.0, 0.01, 1.0]), cells, walls, norm=norm)
    assert ax.get_images()[-1].norm is norm
    plt.close("all")
