"""What robots here share: the actuation kinds and the physics step their gains assume."""

from __future__ import annotations

from typing import Literal

__all__ = ["TIMESTEP", "Actuation", "check_actuation"]

Actuation = Literal["velocity", "torque"]
TIMESTEP = 0.02  # [s]: the step robot builders set, and that their servo gains assume
_ACTUATIONS = ("velocity", "torque")


def check_actuation(actuation: str) -> None:
    """Raise a ValueError naming the choices unless ``actuation`` is one of them."""
    if actuation not in _ACTUATIONS:
        raise ValueError(f"actuation must be 'velocity' or 'torque', got {actuation!r}")
