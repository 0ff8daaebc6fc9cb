"""Headless rendering (MUJOCO_GL=osmesa, Debian's libosmesa6): frames of MAZE2D and FETCH episodes,
and an expert replayed from a demonstration's seed redraws that demonstration."""

from __future__ import annotations

import matplotlib
import numpy as np
import pytest
from helpers import DEMOS_ROOT

from goalprox_tutorial import experts, load_demos, plotting, rendering

matplotlib.use("Agg")
pytestmark = pytest.mark.skipif(rendering.rendering_problem() is not None, reason=str(rendering.rendering_problem()))


@pytest.mark.parametrize(
    "task, expert, params",
    [
        ("fetch_push", experts.fetch_push_expert_actions, {"noise": 1.0}),
        ("fetch_pick", experts.fetch_pick_expert_actions, {"noise": 1.0}),
    ],
)
def test_replaying_the_expert_redraws_demonstration_zero(task, expert, params):
    frames, states, success = rendering.episode_frames(task, expert, seed=0, every=10, **params)
    demo = load_demos(DEMOS_ROOT / f"{task}_noise1.0", task=task).observations[0]
    np.testing.assert_array_equal(states, demo)
    assert success and frames.dtype == np.uint8 and frames.shape[1:] == (240, 320, 3)
    assert len(frames) == len(range(0, len(states), 10)) + (0 if (len(states) - 1) % 10 == 0 else 1)
    assert frames.std() > 10 and not np.array_equal(frames[0], frames[-1])  # a picture, and it changes


def test_maze_frames_and_filmstrip():
    rng = np.random.default_rng(0)
    frames, states, _ = rendering.episode_frames(
        "maze2d", lambda s: experts.maze_expert_actions(s, 0.0, rng), seed=1, every=25, max_steps=100
    )
    assert frames.shape[1:] == (240, 240, 3) and frames.std() > 10
    assert len(states) == 101
    figure = plotting.plot_filmstrip(frames, [str(i) for i in range(len(frames))])
    assert len(figure.axes) == len(frames)
