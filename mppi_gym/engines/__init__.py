"""Rollout engines behind one interface; :func:`make_engine` builds one by name.

Engines are imported lazily so that ``import mppi_gym`` stays light and a missing optional
dependency (Warp) only matters to whoever asks for that engine.
"""

from __future__ import annotations

import ctypes.util
import importlib
import importlib.util
from collections.abc import Sequence
from typing import Any

import mujoco

from mppi_gym.engines.base import (
    Engine,
    FieldEdits,
    SensorLayout,
    State,
    Trajectory,
)
from mppi_gym.engines.model_edits import apply_edits, primitive_geom_edits

ENGINES: dict[str, tuple[str, str]] = {
    "mujoco": ("mppi_gym.engines.mujoco", "MujocoEngine"),
    "mjx": ("mppi_gym.engines.mjx", "MjxEngine"),
    "warp": ("mppi_gym.engines.warp", "WarpEngine"),
}
ENGINE_CHOICES = ("auto", *ENGINES)


def cuda_available() -> bool:
    """True when Warp is installed and sees a CUDA device."""
    if importlib.util.find_spec("warp") is None or importlib.util.find_spec("mujoco_warp") is None:
        return False
    # Without NVIDIA's driver library there is no GPU to find: do not start Warp (which would
    # print that it found none).
    if ctypes.util.find_library("cuda") is None:
        return False
    import warp as wp

    # `auto` only asks whether a GPU is there: no banner for that (quiet until Warp 1.19,
    # log_level since).
    if hasattr(wp.config, "log_level"):
        wp.config.log_level = max(wp.config.log_level, 30)  # logging.WARNING
    else:
        wp.config.quiet = True  # type: ignore[attr-defined]
    try:
        wp.init()
        return wp.get_cuda_device_count() > 0
    except Exception:  # a broken driver means no usable GPU, which `auto` must survive
        return False


def resolve_engine(name: str) -> str:
    """The concrete engine for ``name``: ``auto`` is ``warp`` with a CUDA GPU, else ``mujoco``."""
    if name == "auto":
        return "warp" if cuda_available() else "mujoco"
    if name not in ENGINES:
        raise ValueError(f"unknown engine {name!r}; choose one of {', '.join(ENGINE_CHOICES)}")
    return name


def engine_class(name: str) -> type[Engine]:
    """The class of the engine called ``name`` (``auto`` resolved), imported on demand."""
    concrete = resolve_engine(name)
    module_name, class_name = ENGINES[concrete]
    try:
        module = importlib.import_module(module_name)
    except ImportError as err:
        raise type(err)(
            f"engine {concrete!r} needs a package that is not installed ({err.name}); "
            f"for 'warp' install the gpu extra: pip install 'mppi_gym[gpu]'", name=err.name
        ) from err
    return getattr(module, class_name)


def make_engine(
    name: str,
    variants: Sequence[mujoco.MjModel],
    num_samples: int,
    horizon: int,
    substeps: int = 1,
    settings: Any = None,
) -> Engine:
    """Build the engine called ``name`` (``auto``, ``mujoco``, ``mjx`` or ``warp``).

    ``settings``: that engine's settings (``MujocoSettings``, ``MjxSettings`` or
    ``WarpSettings`` from :mod:`mppi_gym.settings`); None: their defaults.
    """
    return engine_class(name)(variants, num_samples, horizon, substeps, settings)


__all__ = [
    "ENGINES",
    "ENGINE_CHOICES",
    "Engine",
    "FieldEdits",
    "SensorLayout",
    "State",
    "Trajectory",
    "apply_edits",
    "engine_class",
    "make_engine",
    "primitive_geom_edits",
    "resolve_engine",
]
