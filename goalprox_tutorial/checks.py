"""One-line checks of settings: each raises ``ValueError`` naming the setting, what it may be and
what it got."""

from __future__ import annotations

import math
import numbers
from typing import Any


def shown(value: Any) -> str:
    return str(value) if isinstance(value, numbers.Real) and not isinstance(value, bool) else repr(value)


def check_int(name: str, value: Any, low: int, high: int | None = None) -> None:
    """Raise unless ``value`` is an integer >= ``low`` (and < ``high``)."""
    integer = isinstance(value, numbers.Integral) and not isinstance(value, bool)
    if integer and low <= value and (high is None or value < high):
        return
    allowed = f"an integer >= {low}" if high is None else f"an integer in [{low}, {high})"
    raise ValueError(f"{name} must be {allowed}, got {shown(value)}")


def check_real(name: str, value: Any, low: float, high: float | None = None, bounds: str = "()") -> None:
    """Raise unless ``value`` is a finite number between ``low`` and ``high`` (None: no upper bound),
    each end open or closed as ``bounds`` says: "(]" is low < value <= high."""
    if high is None:
        allowed = f"{'>' if bounds[0] == '(' else '>='} {low:g}"
    elif math.isinf(low) and math.isinf(high):
        allowed = ""
    else:
        allowed = f"in {bounds[0]}{low:g}, {high:g}{bounds[1]}"
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number {allowed}".rstrip() + f", got {shown(value)}")
    above = value > low if bounds[0] == "(" else value >= low
    below = high is None or (value < high if bounds[1] == ")" else value <= high)
    if not (above and below):
        raise ValueError(f"{name} must be {allowed}, got {shown(value)}")
