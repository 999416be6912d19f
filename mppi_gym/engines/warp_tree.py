"""One kernel per backward pass over the kinematic tree, for MuJoCo Warp's physics step.

MuJoCo Warp accumulates three quantities from the leaves of the kinematic tree to its root:
the subtree centres of mass (``com_pos``), the composite rigid-body inertias (``crb``) and the
internal body forces of recursive Newton-Euler (``rne`` and ``rne_postconstraint``). It does each
as one kernel launch per tree level (all worlds, all bodies of that level). With a 7-link arm
that is 8 launches per pass, 24 per physics step, and on a GPU each launch costs its latency
(~5-10 us) however little it computes: about a quarter of a Panda push step.

Here each pass is one launch with one thread per world, walking the bodies from the last to the
first. MuJoCo orders bodies so that every parent precedes its children (``parentid[b] < b``), so
when body b adds itself to its parent all of b's children have already added theirs: the same
order as MuJoCo C's ``mj_comPos``, ``mj_crb`` and ``mj_rne``, and deterministic (no atomics).

:func:`fused_tree_passes` installs these passes into MuJoCo Warp's ``smooth`` module for the
duration of a ``with`` block (the engine wraps its rollout, so a captured CUDA graph holds the
fused kernels); everything else, and every other caller of MuJoCo Warp, is left as it was.
The functions it replaces are MuJoCo Warp internals of the pinned version (mujoco-warp 3.17);
:func:`check_supported` says clearly when an installed version does not have them.
"""

from __future__ import annotations

import contextlib
import typing
from collections.abc import Iterator
from typing import Any

import warp as wp
from mujoco_warp._src import smooth
from mujoco_warp._src.types import vec10

__all__ = ["check_supported", "fused_tree_passes"]

# What the replacements call (MuJoCo Warp's own kernels) and what they replace.
_USED = ("_cinert", "_cdof", "_M", "com_pos", "crb", "_rne_cfrc_backward")


def check_supported() -> None:
    """Raise a RuntimeError naming what is missing if MuJoCo Warp lacks the replaced functions."""
    missing = [name for name in _USED if not hasattr(smooth, name)]
    if missing:
        raise RuntimeError(
            f"fused_tree=True needs mujoco_warp._src.smooth.{', '.join(missing)} of mujoco-warp "
            "3.17, which this mujoco-warp does not have: install mujoco-warp>=3.17,<3.18 or "
            "pass fused_tree=False to the warp engine (MuJoCo Warp's per-level tree passes)")


@wp.kernel(module="unique", enable_backward=False)
@typing.no_type_check  # Warp's kernel language, not Python: its stubs do not model it
def _subtree_com_serial(
    body_parentid: wp.array[int],
    body_mass: wp.array2d[float],
    body_subtreemass: wp.array2d[float],
    xipos: wp.array2d[wp.vec3],
    subtree_com: wp.array2d[wp.vec3],
):
    """subtree_com[w, b] = mass-weighted mean of xipos over b's subtree; one thread per world."""
    worldid = wp.tid()
    nbody = xipos.shape[1]
    vm = worldid % body_mass.shape[0]
    vs = worldid % body_subtreemass.shape[0]
    for b in range(nbody):
        subtree_com[worldid, b] = xipos[worldid, b] * body_mass[vm, b]
    for i in range(nbody - 1):
        b = nbody - 1 - i
        pid = body_parentid[b]
        subtree_com[worldid, pid] = subtree_com[worldid, pid] + subtree_com[worldid, b]
    for b in range(nbody):
        mass = body_subtreemass[vs, b]
        if mass != 0.0:
            subtree_com[worldid, b] = subtree_com[worldid, b] / mass


@wp.kernel(module="unique", enable_backward=False)
@typing.no_type_check  # Warp's kernel language, not Python: its stubs do not model it
def _crb_serial(
    body_parentid: wp.array[int],
    cinert: wp.array2d[vec10],
    crb: wp.array2d[vec10],
):
    """crb[w, b] = sum of cinert over b's subtree, the world body's children left as roots."""
    worldid = wp.tid()
    nbody = cinert.shape[1]
    for b in range(nbody):
        crb[worldid, b] = cinert[worldid, b]
    for i in range(nbody - 1):
        b = nbody - 1 - i
        pid = body_parentid[b]
        if pid != 0:
            crb[worldid, pid] = crb[worldid, pid] + crb[worldid, b]


@wp.kernel(module="unique", enable_backward=False)
@typing.no_type_check  # Warp's kernel language, not Python: its stubs do not model it
def _cfrc_backward_serial(
    body_parentid: wp.array[int],
    cfrc_int: wp.array2d[wp.spatial_vector],
):
    """cfrc_int[w, b] += the internal forces of b's children, leaves first."""
    worldid = wp.tid()
    nbody = cfrc_int.shape[1]
    for i in range(nbody - 1):
        b = nbody - 1 - i
        pid = body_parentid[b]
        cfrc_int[worldid, pid] = cfrc_int[worldid, pid] + cfrc_int[worldid, b]


def com_pos(m: Any, d: Any) -> None:
    """MuJoCo Warp's ``smooth.com_pos`` with its init, per-level and divide kernels as one."""
    wp.launch(_subtree_com_serial, dim=d.nworld,
              inputs=[m.body_parentid, m.body_mass, m.body_subtreemass, d.xipos],
              outputs=[d.subtree_com])
    wp.launch(smooth._cinert, dim=(d.nworld, m.nbody),
              inputs=[m.body_rootid, m.body_mass, m.body_inertia, d.xipos, d.ximat,
                      d.subtree_com],
              outputs=[d.cinert])
    wp.launch(smooth._cdof, dim=(d.nworld, m.njnt),
              inputs=[m.body_rootid, m.jnt_type, m.jnt_dofadr, m.jnt_bodyid, d.xmat, d.xanchor,
                      d.xaxis, d.subtree_com],
              outputs=[d.cdof])


def crb(m: Any, d: Any) -> None:
    """MuJoCo Warp's ``smooth.crb`` with its copy and per-level kernels as one."""
    wp.launch(_crb_serial, dim=d.nworld, inputs=[m.body_parentid, d.cinert], outputs=[d.crb])
    d.M.zero_()
    wp.launch(smooth._M, dim=(d.nworld, m.nv),
              inputs=[m.dof_bodyid, m.dof_parentid, m.dof_armature, m.M_rownnz, m.M_rowadr,
                      d.cdof, d.crb],
              outputs=[d.M])


def rne_cfrc_backward(m: Any, d: Any) -> None:
    """MuJoCo Warp's ``smooth._rne_cfrc_backward`` (used by rne and rne_postconstraint)."""
    wp.launch(_cfrc_backward_serial, dim=d.nworld, inputs=[m.body_parentid],
              outputs=[d.cfrc_int])


_REPLACEMENTS = {"com_pos": com_pos, "crb": crb, "_rne_cfrc_backward": rne_cfrc_backward}


@contextlib.contextmanager
def fused_tree_passes() -> Iterator[None]:
    """Within the block, MuJoCo Warp's physics step runs the fused tree passes.

    Not thread-safe: another thread stepping MuJoCo Warp meanwhile would get them too.
    """
    check_supported()
    saved = {name: getattr(smooth, name) for name in _REPLACEMENTS}
    try:
        for name, fn in _REPLACEMENTS.items():
            setattr(smooth, name, fn)
        yield
    finally:
        for name, fn in saved.items():
            setattr(smooth, name, fn)
