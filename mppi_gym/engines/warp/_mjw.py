"""The one module that reaches into MuJoCo Warp's internals (``mujoco_warp._src``).

Everything else in the warp engine uses MuJoCo Warp's public API (``mujoco_warp.step``,
``put_model``, ``OverflowType``, ...). What the public API lacks is bound here under plain names:
the kernels and stage helpers the fused step (:mod:`.tree`) composes in MuJoCo Warp's own order,
and the function that marks per-world model arrays as batched. They are internals of the version
this code was written against (mujoco-warp 3.17), so at import this module checks the installed
version and that every name exists, and raises :class:`MujocoWarpVersionError` naming the version
found, each missing name and the version to install, instead of failing somewhere mid-rollout.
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
    "smooth_tree_functions",
]

SUPPORTED_VERSION = "3.17"  # major.minor; any 3.17.x patch release
_PIN = "mujoco-warp>=3.17,<3.18"

# module of mujoco_warp._src -> the names of it this package uses.
PRIVATE_NAMES: dict[str, tuple[str, ...]] = {
    "smooth": (
        # The stages of com_pos, crb and rne around their backward passes (see .tree).
        "_subtree_com_init", "_subtree_div", "_cinert", "_cdof", "_M",
        "_rne_cacc_world", "_rne_cacc_forward", "_rne_cfrc", "_qfrc_bias",
        # Stage functions the public API does not export.
        "tendon_armature", "tendon_bias",
        # What the fused step replaces; read only, to show that it stays MuJoCo Warp's own.
        "com_pos", "crb", "_rne_cfrc_backward", "rne", "rne_postconstraint",
    ),
    "forward": ("_actuator_velocity", "_tendon_velocity", "check_discrete"),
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
    """Raise :class:`MujocoWarpVersionError` unless ``version`` is 3.17.x and ``modules`` has
    every name this package uses.

    Args:
        version: the installed mujoco-warp version (``mujoco_warp.__version__``).
        modules: ``mujoco_warp._src`` modules by short name (``"smooth"``, ...); a module that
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
_smooth, _forward, _warp_util = _modules["smooth"], _modules["forward"], _modules["warp_util"]

# Kernels (launched with MuJoCo Warp's own argument lists; see .tree).
subtree_com_init_kernel: Any = _smooth._subtree_com_init
subtree_div_kernel: Any = _smooth._subtree_div
cinert_kernel: Any = _smooth._cinert
cdof_kernel: Any = _smooth._cdof
mass_matrix_kernel: Any = _smooth._M
qfrc_bias_kernel: Any = _smooth._qfrc_bias
actuator_velocity_kernel: Any = _forward._actuator_velocity
tendon_velocity_kernel: Any = _forward._tendon_velocity

# Stage functions, each ``f(m, d)`` unless noted.
rne_cacc_world: Callable[[Any, Any], None] = _smooth._rne_cacc_world
rne_cacc_forward: Callable[..., None] = _smooth._rne_cacc_forward  # (m, d, flg_acc=False)
rne_cfrc: Callable[..., None] = _smooth._rne_cfrc  # (m, d, flg_cfrc_ext=False)
tendon_armature: Callable[[Any, Any], None] = _smooth.tendon_armature
tendon_bias: Callable[[Any, Any, Any], None] = _smooth.tendon_bias  # (m, d, qfrc)
check_discrete: Callable[[Any], None] = _forward.check_discrete  # (m): raises on bad options
mark_batched: Callable[[Any], None] = _warp_util.mark_batched  # (model): marks in place


def smooth_tree_functions() -> dict[str, Any]:
    """The functions MuJoCo Warp's ``smooth`` module holds now for its tree passes.

    The fused step calls its own passes and never rebinds these: compare two snapshots to check.
    """
    return {name: getattr(_smooth, name)
            for name in ("com_pos", "crb", "_rne_cfrc_backward", "rne", "rne_postconstraint")}
