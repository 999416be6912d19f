"""One kernel per backward pass over the kinematic tree, for MuJoCo Warp's physics step.

MuJoCo Warp accumulates three quantities from the leaves of the kinematic tree to its root:
the subtree centres of mass (``com_pos``), the composite rigid-body inertias (``crb``) and the
internal body forces of recursive Newton-Euler (``rne`` and ``rne_postconstraint``). It does each
as one kernel launch per tree level (all worlds, all bodies of that level). With a 7-link arm
that is 8 launches per pass, 24 of a Panda push step's ~125, each costing its launch latency
however little it computes (5-10 us each when launched one by one on an H100, less inside a
CUDA graph).

Here each pass is one launch with one thread per (world, body), which adds the body's own value
to each of its ancestors with atomic adds: a sum over a subtree is the same whichever order its
terms arrive in, so no level has to wait for the one below. The tree is walked through
``body_parentid`` (at most the tree's depth per thread). Like MuJoCo Warp's own passes (without
its deterministic mode) the order of the float additions varies from run to run.

A first version walked each world's bodies leaves-first in one thread per world (MuJoCo C's order,
no atomics); on an H100 it made the Panda push step slower than MuJoCo Warp's per-level kernels
(graph replay 10.32 vs 9.83 ms for 16 steps at K = 1024, benchmarks/NOTES.md): one thread per
world chains every memory access of the pass. This version, one thread per (world, body), made
the same rollout faster on an H200 (9.19 vs 9.90 ms), so the warp engine runs it by default
(``fused_tree=False`` gives MuJoCo Warp's passes back); it is checked against MuJoCo Warp's
passes and MuJoCo C on Warp's CPU device (``tests/test_warp_tree.py``).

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

__all__ = ["check_supported", "fused_tree_passes"]

# What the replacements call (MuJoCo Warp's own kernels) and what they replace.
_USED = ("_subtree_com_init", "_subtree_div", "_cinert", "_cdof", "_M", "com_pos", "crb",
         "_rne_cfrc_backward")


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
def _subtree_com_to_ancestors(
    body_parentid: wp.array[int],
    body_mass: wp.array2d[float],
    xipos: wp.array2d[wp.vec3],
    subtree_com: wp.array2d[wp.vec3],
):
    """Add body b's mass-weighted position to every ancestor's sum, the world body included."""
    worldid, b = wp.tid()
    if b == 0:
        return
    value = xipos[worldid, b] * body_mass[worldid % body_mass.shape[0], b]
    a = body_parentid[b]
    while True:
        wp.atomic_add(subtree_com, worldid, a, value)
        if a == 0:
            break
        a = body_parentid[a]


@wp.kernel(module="unique", enable_backward=False)
@typing.no_type_check  # Warp's kernel language, not Python: its stubs do not model it
def _add_to_ancestors(
    body_parentid: wp.array[int],
    own: wp.array2d[Any],
    into_world: bool,
    total: wp.array2d[Any],
):
    """Add own[w, b] to total[w, a] for every ancestor a of b; the world body only if asked."""
    worldid, b = wp.tid()
    if b == 0:
        return
    value = own[worldid, b]
    a = body_parentid[b]
    while a != 0:
        wp.atomic_add(total, worldid, a, value)
        a = body_parentid[a]
    if into_world:
        wp.atomic_add(total, worldid, 0, value)


def com_pos(m: Any, d: Any) -> None:
    """MuJoCo Warp's ``smooth.com_pos`` with its per-level kernels as one."""
    wp.launch(smooth._subtree_com_init, dim=(d.nworld, m.nbody), inputs=[m.body_mass, d.xipos],
              outputs=[d.subtree_com])
    wp.launch(_subtree_com_to_ancestors, dim=(d.nworld, m.nbody),
              inputs=[m.body_parentid, m.body_mass, d.xipos], outputs=[d.subtree_com])
    wp.launch(smooth._subtree_div, dim=(d.nworld, m.nbody),
              inputs=[m.body_subtreemass, d.subtree_com], outputs=[d.subtree_com])
    wp.launch(smooth._cinert, dim=(d.nworld, m.nbody),
              inputs=[m.body_rootid, m.body_mass, m.body_inertia, d.xipos, d.ximat,
                      d.subtree_com],
              outputs=[d.cinert])
    wp.launch(smooth._cdof, dim=(d.nworld, m.njnt),
              inputs=[m.body_rootid, m.jnt_type, m.jnt_dofadr, m.jnt_bodyid, d.xmat, d.xanchor,
                      d.xaxis, d.subtree_com],
              outputs=[d.cdof])


def crb(m: Any, d: Any) -> None:
    """MuJoCo Warp's ``smooth.crb`` with its per-level kernels as one."""
    wp.copy(d.crb, d.cinert)
    # Each tree's root stops the sum: the world body has no composite inertia.
    wp.launch(_add_to_ancestors, dim=(d.nworld, m.nbody),
              inputs=[m.body_parentid, d.cinert, False], outputs=[d.crb])
    d.M.zero_()
    wp.launch(smooth._M, dim=(d.nworld, m.nv),
              inputs=[m.dof_bodyid, m.dof_parentid, m.dof_armature, m.M_rownnz, m.M_rowadr,
                      d.cdof, d.crb],
              outputs=[d.M])


def rne_cfrc_backward(m: Any, d: Any, own: Any = None) -> None:
    """MuJoCo Warp's ``smooth._rne_cfrc_backward`` (used by rne and rne_postconstraint).

    ``own``: a (nworld, nbody) spatial-vector buffer for each body's own force, read while the
    sums are built in ``cfrc_int``; None allocates one (not inside a CUDA graph capture).
    """
    if own is None:
        own = wp.empty_like(d.cfrc_int)
    wp.copy(own, d.cfrc_int)
    wp.launch(_add_to_ancestors, dim=(d.nworld, m.nbody),
              inputs=[m.body_parentid, own, True], outputs=[d.cfrc_int])


@contextlib.contextmanager
def fused_tree_passes(cfrc_scratch: Any = None) -> Iterator[None]:
    """Within the block, MuJoCo Warp's physics step runs the fused tree passes.

    ``cfrc_scratch``: a buffer shaped like the stepped Data's ``cfrc_int``, which a block that a
    CUDA graph captures must pass (allocate it before the capture); None allocates one per pass.
    Not thread-safe: another thread stepping MuJoCo Warp meanwhile would get the passes too.
    """
    check_supported()
    replacements = {
        "com_pos": com_pos,
        "crb": crb,
        "_rne_cfrc_backward": lambda m, d: rne_cfrc_backward(m, d, cfrc_scratch),
    }
    saved = {name: getattr(smooth, name) for name in replacements}
    try:
        for name, fn in replacements.items():
            setattr(smooth, name, fn)
        yield
    finally:
        for name, fn in saved.items():
            setattr(smooth, name, fn)
