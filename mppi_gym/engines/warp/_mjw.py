"""The one module that reaches into MuJoCo Warp's internals (``mujoco_warp._src``).

Everything else in the warp engine uses MuJoCo Warp's public API (``mujoco_warp.step``,
``put_model``, ``make_data``, ``OverflowType``, ...). The public API lacks one thing this package
needs: marking the per-world model arrays that :func:`~.batching.put_batched` makes itself (an
``opt`` field that varies between variants) as batched, as ``put_model`` marks its own. That
function is an internal of the version this code was written against (mujoco-warp 4.2), so at
import this module checks the installed version and that the name exists, and raises
:class:`MujocoWarpVersionError` naming the version found, each missing name and the version to
install, instead of failing somewhere mid-rollout.
"""

from __future__ import annotations

import contextlib
import importlib
import re
from collections.abc import Callable, Mapping
from typing import Any

import mujoco_warp as mjw

__all__ = [
    "PRIVATE_NAMES",
    "SUPPORTED_VERSION",
    "MujocoWarpVersionError",
    "check_mujoco_warp",
    "missing_names",
]

SUPPORTED_VERSION = "4.2"  # major.minor; any 4.2.x patch release
_PIN = "mujoco-warp>=4.2,<4.3"

# module of mujoco_warp._src -> the names of it this package uses.
PRIVATE_NAMES: dict[str, tuple[str, ...]] = {
    # Marks per-world (batched) model arrays, as put_model does for the arrays it makes.
    "warp_util": ("mark_batched",),
}


class MujocoWarpVersionError(RuntimeError):
    """The installed mujoco-warp is not the version whose internals this package uses.

    A RuntimeError rather than an ImportError: ``make_engine`` reports an ImportError as a
    missing package, which this is not.
    """


def missing_names(modules: Mapping[str, Any]) -> list[str]:
    """The names of :data:`PRIVATE_NAMES` that ``modules`` (short name -> module) lack, dotted."""
    out = []
    for short, names in PRIVATE_NAMES.items():
        module = modules.get(short)
        out += [f"mujoco_warp._src.{short}.{name}" for name in names
                if module is None or not hasattr(module, name)]
    return out


def check_mujoco_warp(version: str, modules: Mapping[str, Any]) -> None:
    """Raise :class:`MujocoWarpVersionError` unless ``version`` is 4.2.x and ``modules`` has
    every name this package uses.

    Args:
        version: the installed mujoco-warp version (``mujoco_warp.__version__``).
        modules: ``mujoco_warp._src`` modules by short name (``"warp_util"``, ...); a module that
            could not be imported is left out, and all its names count as missing.
    """
    missing = missing_names(modules)
    right_version = re.match(rf"{re.escape(SUPPORTED_VERSION)}(\.|$)", version) is not None
    if right_version and not missing:
        return
    found = f"found mujoco-warp {version}"
    if missing:
        found += f", which lacks {len(missing)} of them: {', '.join(missing)}"
    else:
        found += (" (it has every name used, but what they compute is only checked against "
                  f"{SUPPORTED_VERSION})")
    raise MujocoWarpVersionError(
        f"mppi_gym's warp engine uses MuJoCo Warp internals (mujoco_warp._src) of mujoco-warp "
        f"{SUPPORTED_VERSION}.x; {found}. Install the supported version: "
        f"pip install '{_PIN}' (the pin of mppi_gym's gpu extra: pip install 'mppi_gym[gpu]')."
    )


def _import_private() -> dict[str, Any]:
    modules = {}
    for short in PRIVATE_NAMES:
        # A module that is gone has all its names reported missing by the check.
        with contextlib.suppress(ImportError):
            modules[short] = importlib.import_module(f"mujoco_warp._src.{short}")
    return modules


_modules = _import_private()
check_mujoco_warp(mjw.__version__, _modules)

mark_batched: Callable[[Any], None] = _modules["warp_util"].mark_batched  # (model): in place
