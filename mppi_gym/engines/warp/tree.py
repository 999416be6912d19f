"""MuJoCo Warp's physics step with one kernel launch for each backward pass over the kinematic tree.

MuJoCo Warp accumulates three quantities from the leaves of the kinematic tree to its root:
the subtree centres of mass (in ``com_pos``), the composite rigid-body inertias (``crb``) and the
internal body forces of recursive Newton-Euler (``rne``). It does each as one kernel launch per
tree level (all worlds, all bodies of that level), and each launch costs its latency however
little it computes. Here each pass is one launch with one thread per (world, body), which adds
the body's own value to each of its ancestors with atomic adds: a sum over a subtree is the same
whichever order its terms arrive in, so no level has to wait for the one below. The tree is walked
through ``body_parentid`` (at most the tree's depth per thread). Like MuJoCo Warp's own passes
(without its deterministic mode) the order of the float additions varies from run to run.

:class:`FusedTreeStep` is a drop-in for ``mujoco_warp.step(m, d)`` that the engine calls instead
of it: it composes MuJoCo Warp's own stage functions in the order of ``mujoco_warp._src.forward``
(``step`` -> ``forward`` -> ``fwd_position`` / ``fwd_velocity`` / ...) with the three fused passes
in place of the per-level ones. MuJoCo Warp itself is not modified: every other caller of it gets
its own passes. ``rne_postconstraint`` (run only when a sensor needs it, e.g. an accelerometer or
force sensor, or with ``opt.run_rne_postconstraint``) stays MuJoCo Warp's own, per-level pass:
fusing it would mean copying its ~200 lines of contact, equality and tendon force gathering.

The step covers the paths this package's models take; :func:`unsupported_reasons` lists what it
does not (RK4, the discrete integrator, sleeping, deterministic atomics), and the engine refuses
such a model with ``fused_tree=True`` rather than stepping it differently.
"""

from __future__ import annotations

import typing
from typing import Any

import mujoco_warp as mjw
import warp as wp

from mppi_gym.engines.warp import _mjw

__all__ = ["FusedTreeStep", "check_fused_tree_supported", "unsupported_reasons"]

_Integrator = mjw.IntegratorType


def unsupported_reasons(m: Any) -> list[str]:
    """Why :class:`FusedTreeStep` cannot step the MuJoCo Warp model ``m``; empty when it can."""
    reasons = []
    integrator = int(m.opt.integrator)
    if integrator == _Integrator.RK4:
        reasons.append("the RK4 integrator runs MuJoCo Warp's own forward() three more times "
                       "per step")
    if integrator == _Integrator.DISCRETE:
        reasons.append("the discrete integrator's effective-mass stages are not part of the "
                       "fused step")
    if _sleep_enabled(m):
        reasons.append("sleeping (mjENBL_SLEEP) wakes and sorts trees into islands between "
                       "stages, which the fused step does not")
    if int(m.opt.deterministic) & int(mjw.DeterminismType.ATOMICS):
        reasons.append("deterministic atomics (opt.deterministic) fix the order of sums that "
                       "the fused passes add in any order")
    return reasons


def check_fused_tree_supported(m: Any) -> None:
    """Raise a ValueError that says why, if :class:`FusedTreeStep` cannot step ``m``."""
    reasons = unsupported_reasons(m)
    if reasons:
        raise ValueError(
            f"fused_tree=True cannot step this model: {'; '.join(reasons)}. Pass "
            "settings=WarpSettings(fused_tree=False) to step it with mujoco_warp.step and "
            "MuJoCo Warp's per-level tree passes."
        )


def _sleep_enabled(m: Any) -> bool:
    return bool(m.opt.enableflags & mjw.EnableBit.SLEEP) and not bool(
        m.opt.disableflags & mjw.DisableBit.ISLAND)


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


class FusedTreeStep:
    """``mujoco_warp.step(m, d)`` with the fused tree passes; call it as ``step(m, d)``.

    Args:
        m: the MuJoCo Warp model it will step (checked by :func:`check_fused_tree_supported`).
        d: the Data it will step: the RNE pass keeps a (nworld, nbody) buffer shaped like its
            ``cfrc_int``, allocated here so that a CUDA graph capture of the step allocates
            nothing.

    The stage methods (``forward``, ``fwd_position``, ``fwd_velocity``, ``com_pos``, ...) are
    MuJoCo Warp's functions of the same names with the fused passes, for profiling stage by
    stage. Like MuJoCo Warp's, they read ``m.opt.disableflags`` at every call.
    """

    def __init__(self, m: Any, d: Any) -> None:
        check_fused_tree_supported(m)
        _mjw.check_discrete(m)  # what mujoco_warp.forward checks at every step
        self._own_cfrc = wp.empty_like(d.cfrc_int)

    def __call__(self, m: Any, d: Any) -> None:
        self.step(m, d)

    def step(self, m: Any, d: Any) -> None:
        """``mujoco_warp.step``: forward dynamics, then the integrator."""
        self.forward(m, d)
        if m.opt.integrator == _Integrator.EULER:
            mjw.euler(m, d)
        elif m.opt.integrator in (_Integrator.IMPLICITFAST, _Integrator.IMPLICIT):
            mjw.implicit(m, d)
        else:
            check_fused_tree_supported(m)  # RK4 or discrete: says why and what to pass instead
            raise NotImplementedError(f"integrator {m.opt.integrator} not implemented.")

    def forward(self, m: Any, d: Any) -> None:
        """``mujoco_warp.forward``, without sleeping and the discrete integrator's stages."""
        self.fwd_position(m, d, factorize=False)
        d.sensordata.zero_()
        mjw.sensor_pos(m, d)
        _energy_pos(m, d)
        self.fwd_velocity(m, d)
        mjw.sensor_vel(m, d)
        _energy_vel(m, d)
        if not (m.opt.disableflags & mjw.DisableBit.ACTUATION) and m.callback.control:
            m.callback.control(m, d)
        mjw.fwd_actuation(m, d)
        mjw.fwd_acceleration(m, d, factorize=True)
        mjw.solve(m, d)
        sensors_on = not (m.opt.disableflags & mjw.DisableBit.SENSOR)
        if m.opt.run_rne_postconstraint or (sensors_on and m.sensor_rne_postconstraint):
            mjw.rne_postconstraint(m, d)  # MuJoCo Warp's own per-level pass: see the module doc
        mjw.sensor_acc(m, d, skip_rne_postconstraint=True)

    def fwd_kinematics(self, m: Any, d: Any) -> None:
        """``mujoco_warp.fwd_kinematics`` with the fused subtree centre-of-mass pass."""
        mjw.kinematics(m, d)
        self.com_pos(m, d)
        mjw.camlight(m, d)
        mjw.flex(m, d)
        mjw.tendon(m, d)

    def fwd_position(self, m: Any, d: Any, factorize: bool = True) -> None:
        """``mujoco_warp.fwd_position`` with the fused passes of kinematics and inertia."""
        self.fwd_kinematics(m, d)
        self.crb(m, d)
        _mjw.tendon_armature(m, d)
        if factorize:
            mjw.factor_m(m, d)
        if m.opt.run_collision_detection:
            mjw.collision(m, d)
        mjw.make_constraint(m, d)
        mjw.transmission(m, d)

    def fwd_velocity(self, m: Any, d: Any) -> None:
        """``mujoco_warp.fwd_velocity`` with the fused RNE pass."""
        wp.launch(_mjw.actuator_velocity_kernel, dim=(d.nworld, m.nactuator),
                  inputs=[d.qvel, d.moment_rownnz, d.moment_rowadr, d.moment_colind,
                          d.actuator_moment],
                  outputs=[d.actuator_velocity])
        wp.launch(_mjw.tendon_velocity_kernel, dim=(d.nworld, m.ntendon),
                  inputs=[m.ten_J_rownnz, m.ten_J_rowadr, m.ten_J_colind, d.qvel, d.ten_J],
                  outputs=[d.ten_velocity])
        mjw.com_vel(m, d)
        mjw.passive(m, d)
        self.rne(m, d)
        _mjw.tendon_bias(m, d, d.qfrc_bias)

    def com_pos(self, m: Any, d: Any) -> None:
        """``mujoco_warp.com_pos``: subtree centres of mass (one pass), cinert, cdof."""
        wp.launch(_mjw.subtree_com_init_kernel, dim=(d.nworld, m.nbody),
                  inputs=[m.body_mass, d.xipos], outputs=[d.subtree_com])
        wp.launch(_subtree_com_to_ancestors, dim=(d.nworld, m.nbody),
                  inputs=[m.body_parentid, m.body_mass, d.xipos], outputs=[d.subtree_com])
        wp.launch(_mjw.subtree_div_kernel, dim=(d.nworld, m.nbody),
                  inputs=[m.body_subtreemass, d.subtree_com], outputs=[d.subtree_com])
        wp.launch(_mjw.cinert_kernel, dim=(d.nworld, m.nbody),
                  inputs=[m.body_rootid, m.body_mass, m.body_inertia, d.xipos, d.ximat,
                          d.subtree_com],
                  outputs=[d.cinert])
        wp.launch(_mjw.cdof_kernel, dim=(d.nworld, m.njnt),
                  inputs=[m.body_rootid, m.jnt_type, m.jnt_dofadr, m.jnt_bodyid, d.xmat,
                          d.xanchor, d.xaxis, d.subtree_com],
                  outputs=[d.cdof])

    def crb(self, m: Any, d: Any) -> None:
        """``mujoco_warp.crb``: composite inertias (one pass) and the joint-space inertia M."""
        wp.copy(d.crb, d.cinert)
        # Each tree's root stops the sum: the world body has no composite inertia.
        wp.launch(_add_to_ancestors, dim=(d.nworld, m.nbody),
                  inputs=[m.body_parentid, d.cinert, False], outputs=[d.crb])
        d.M.zero_()
        wp.launch(_mjw.mass_matrix_kernel, dim=(d.nworld, m.nv),
                  inputs=[m.dof_bodyid, m.dof_parentid, m.dof_armature, m.M_rownnz, m.M_rowadr,
                          d.cdof, d.crb],
                  outputs=[d.M])

    def rne(self, m: Any, d: Any) -> None:
        """``mujoco_warp.rne`` (without joint accelerations): cacc, cfrc_int, qfrc_bias."""
        _mjw.rne_cacc_world(m, d)
        _mjw.rne_cacc_forward(m, d, flg_acc=False)
        _mjw.rne_cfrc(m, d)
        self.cfrc_backward(m, d)
        wp.launch(_mjw.qfrc_bias_kernel, dim=(d.nworld, m.nv),
                  inputs=[m.dof_bodyid, d.cdof, d.cfrc_int], outputs=[d.qfrc_bias])

    def cfrc_backward(self, m: Any, d: Any) -> None:
        """Add each body's ``cfrc_int`` (nworld, nbody) into all its ancestors', in one pass."""
        # Every body's own force is read from a copy while the sums build up in cfrc_int.
        wp.copy(self._own_cfrc, d.cfrc_int)
        wp.launch(_add_to_ancestors, dim=(d.nworld, m.nbody),
                  inputs=[m.body_parentid, self._own_cfrc, True], outputs=[d.cfrc_int])


def _energy_pos(m: Any, d: Any) -> None:
    # mujoco_warp.forward's potential energy: computed unless a sensor already did.
    if m.opt.enableflags & mjw.EnableBit.ENERGY:
        if m.sensor_e_potential == 0:
            mjw.energy_pos(m, d)
    else:
        d.energy.zero_()


def _energy_vel(m: Any, d: Any) -> None:
    if m.opt.enableflags & mjw.EnableBit.ENERGY and m.sensor_e_kinetic == 0:
        mjw.energy_vel(m, d)
