"""Interactive helpers for the notebooks. They build plain ipywidgets, so a headless run
(nbval, CI) executes them without a browser; only the sliders need a live front end."""

from __future__ import annotations

import ipywidgets as widgets
import matplotlib.pyplot as plt
import numpy as np

from goalprox_tutorial.demos import Demonstrations
from goalprox_tutorial.plotting import plot_state
from goalprox_tutorial.tasks.navigation import ACTION_NAMES


def demo_browser(demos: Demonstrations, static: bool = True) -> widgets.Widget:
    """Sliders to pick a demonstration and step through its states (shows the expert's action).
    With ``static``, first draws demonstration 0 at four steps as a plain figure, which stays in
    an executed or exported notebook (widget output does not)."""
    if static:
        states = demos.observations[0]
        steps = np.unique(np.linspace(0, len(states) - 1, 4).round().astype(int))
        fig, axes = plt.subplots(1, len(steps), figsize=(3 * len(steps), 3))
        for ax, t in zip(np.atleast_1d(axes), steps):
            plot_state(states[t], ax=ax, title=f"demo 0, step {t}/{len(states) - 1}")
        plt.tight_layout()
        plt.show()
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
