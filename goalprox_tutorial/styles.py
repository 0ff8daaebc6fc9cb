"""The package's two colour conventions, in every figure of the package and the notebooks
(``plotting`` draws with them):

- **one colour per method** (``METHOD_COLORS``, ``method_style``): goal proximity is always blue,
  GAIfO-s orange, and so on; a variant such as ``goalprox+no-online`` is a shade of its method's
  colour with a line style of its own (by its place in ``VARIANTS``), so a method's variants read
  as one family;
- **the agent red, the goal green** (``AGENT_COLOR``, ``GOAL_COLOR``, from NAVIGATION's palette).
"""

from __future__ import annotations

import colorsys
import re
from typing import Any

import matplotlib.colors
import numpy as np

from goalprox_tutorial.config import METHODS
from goalprox_tutorial.presets import PRESETS
from goalprox_tutorial.tasks.navigation import AGENT_RGB, GOAL_RGB

AGENT_COLOR = matplotlib.colors.to_hex(np.asarray(AGENT_RGB) / 255)  # the agent (and its start) in every figure
GOAL_COLOR = matplotlib.colors.to_hex(np.asarray(GOAL_RGB) / 255)  # the goal in every figure

METHOD_COLORS: dict[str, str] = {  # every method of config.METHODS (a test checks)
    "goalprox": "#1f77b4",  # blue
    "gaifo-s": "#ff7f0e",  # orange
    "gaifo": "#8c564b",  # brown
    "gail": "#d62728",  # red
    "bc": "#2ca02c",  # green
    "bco": "#bcbd22",  # olive
    "sqil": "#9467bd",  # purple
    "goalgail": "#e377c2",  # pink
    "ddpg-her": "#17becf",  # cyan
    "bfs-oracle": "#000000",  # black: the controls, not imitation
    "task-reward": "#7f7f7f",  # grey
}

# A variant's place in this order picks its shade and line style, so that the variants drawn
# together (notebook 04: the online update, delta, the ablations; GAIfO-s's inputs and spectral
# norm) differ in both as far as they can. Presets missing here follow in presets.PRESETS order.
_VARIANT_ORDER = (
    "authors-online",
    "delta0.8",
    "delta0.9",
    "delta0.99",
    "delta0.95",
    "no-online",
    "no-uncertainty",
    "linear",
    "no-pretrain",
    "ranking",
    "action-input",
    "authors",
    "spectral-norm",
    "standardized-inputs",
    "spectral-norm-standardized",
    "raw-inputs",
    "spectral-norm-raw-inputs",
    "marker-noise",
    "marker-noise-raw-inputs",
    "authors-state",
    "no-step-penalty",
)
VARIANTS = (*_VARIANT_ORDER, *(p for p in PRESETS if p not in _VARIANT_ORDER))
_SHADES = (  # (lightness, saturation, hue shift) of each shade: dark, light, greyed, dark and shifted
    (0.55, 1.0, 0.0),
    (1.4, 1.0, 0.02),
    (0.95, 0.4, 0.0),
    (0.8, 1.0, -0.035),
)
_VARIANT_LINESTYLES = ("--", ":", "-.", (0, (5, 1, 1, 1, 1, 1)))
_BY_LENGTH = sorted(METHODS, key=len, reverse=True)  # "gaifo-s" before "gaifo"


def method_of(label: str) -> tuple[str | None, str | None]:
    """The method and variant a label names: ``"goalprox+no-online (3 seeds)"`` -> ``("goalprox",
    "no-online")``, ``"GAIfO-s, stochastic"`` -> ``("gaifo-s", None)``; ``(None, None)`` for a
    label that starts with no method's name."""
    lower = label.lower()
    for method in _BY_LENGTH:
        if lower.startswith(method) and not re.match(r"[\w-]", lower[len(method) : len(method) + 1]):
            rest = lower[len(method) :]
            variant = re.match(r"\+([\w.+-]+)", rest)
            return method, variant.group(1) if variant else None
    return None, None


def _shade(color: str, lightness: float, saturation: float, hue_shift: float) -> str:
    hue, light, sat = colorsys.rgb_to_hls(*matplotlib.colors.to_rgb(color))
    light = min(0.68, max(0.15, light) * lightness)  # never too pale on white; black too has shades
    return matplotlib.colors.to_hex(colorsys.hls_to_rgb((hue + hue_shift) % 1, light, sat * saturation))


def method_style(label: str) -> dict[str, Any]:
    """``color`` and ``linestyle`` of the method a label names (``method_of``): its colour of
    ``METHOD_COLORS`` and a solid line; a variant ``method+P`` a shade of that colour and a line
    style picked by P's place in ``VARIANTS``. An empty dict for a label that names no method (the
    caller's colour cycle then picks)."""
    method, variant = method_of(label)
    if method is None:
        return {}
    if variant is None:
        return {"color": METHOD_COLORS[method], "linestyle": "-"}
    index = VARIANTS.index(variant) if variant in VARIANTS else sum(map(ord, variant))  # unknown: any fixed slot
    style = _VARIANT_LINESTYLES[(index // len(_SHADES)) % len(_VARIANT_LINESTYLES)]
    return {"color": _shade(METHOD_COLORS[method], *_SHADES[index % len(_SHADES)]), "linestyle": style}


def method_color(label: str) -> str | None:
    """The colour of the method or variant a label names (``method_style``), None for no method."""
    return method_style(label).get("color")
