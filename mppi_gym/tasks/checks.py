"""Checks of task options, so that a bad value fails where it is passed, with what to pass."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["positive", "positive_range"]


def positive(name: str, value: Any) -> float:
    """``value`` as a float > 0; else a TypeError or ValueError naming ``name`` and the value."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise TypeError(f"{name} must be a number, got {value!r} ({type(value).__name__})")
    if not value > 0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return float(value)


def positive_range(name: str, value: Any) -> tuple[float, float]:
    """``value`` as a pair (low, high) with 0 < low <= high."""
    try:
        low, high = (float(v) for v in value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a pair (low, high) of numbers, got {value!r}") from None
    if not 0 < low <= high:
        raise ValueError(f"{name} must satisfy 0 < low <= high, got {value!r}")
    return low, high
