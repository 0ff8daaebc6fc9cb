"""Interactive helpers for the notebooks. They build plain ipywidgets, so a headless run
(nbval, CI) executes them without a browser; only the sliders need a live front end."""

from __future__ import annotations

import ipywidgets as widgets
import matplotlib.pyplot as plt

from goalprox_tutorial.demos import Demonstrations
from goalprox_tutorial.plotting import plot_state
from goalprox_tutorial.tasks.navigation import ACTION_NAMES


def demo_browser(demos: Demonstrations) -> widgets.Widget:
    """Sliders to pick a demonstration and step through its states (shows the expert's action)."""
    demo = widgets.IntSlider(0, 0, len(demos) - 1, description="demo")
    step = widgets.IntSlider(0, 0, int(demos.lengths[0]), description="step")

    def clamp_step(change: dict) -> None:
        step.max = int(demos.lengths[change["new"]])

    demo.observe(clamp_step, names="value")

    def show(demo_index: int, step_index: int) -> None:
        states = demos.observations[demo_index]
        step_index = min(step_index, len(states) - 1)
        length = len(states) - 1
        title = f"demo {demo_index}, step {step_index}/{length}"
        if demos.actions is not None and step_index < length:
            title += f", next: {ACTION_NAMES[demos.actions[demo_index][step_index]]}"
        fig, ax = plt.subplots(figsize=(3.5, 3.5))
        plot_state(states[step_index], ax=ax, title=title)
        plt.show()

    output = widgets.interactive_output(show, {"demo_index": demo, "step_index": step})
    return widgets.VBox([widgets.HBox([demo, step]), output])
