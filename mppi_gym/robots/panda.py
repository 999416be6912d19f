"""The Franka Emika Panda as an MjSpec, written in MJCF here (``assets/panda/``) from Franka's
published kinematics and limits and Gaz et al.'s identified inertial parameters, with a choice of
end effector (pushing stick, parallel gripper, bare flange) and of actuation (joint velocity or
joint torque)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Literal

import mujoco
import numpy as np

from mppi_gym.robots.actuation import Actuation, check_actuation

__all__ = ["PANDA_ASSETS", "PANDA_HOME", "PANDA_JOINTS", "EndEffector", "panda_spec"]

EndEffector = Literal["stick", "gripper", "none"]

PANDA_ASSETS = Path(__file__).resolve().parents[1] / "assets" / "panda"
PANDA_JOINTS: tuple[str, ...] = tuple(f"joint{i}" for i in range(1, 8))
# Franka's "ready" pose (the keyframe `home` of panda_arm.xml), shape (7,) [rad]. Note that q = 0
# lies outside joint4's range [-3.0718, -0.0698].
PANDA_HOME: np.ndarray = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])
PANDA_HOME.setflags(write=False)

_ARM_FILE = "panda_arm.xml"
# end effector -> (MJCF file, the site in it that becomes the arm's `ee`)
_END_EFFECTORS: dict[str, tuple[str, str]] = {
    "stick": ("panda_stick.xml", "tip"),
    "gripper": ("panda_gripper.xml", "tcp"),
}
# Friction-to-normal impedance ratio that lets the gripper hold an object at a 0.02 s step.
_GRASP_IMPRATIO = 10.0


def panda_spec(
    end_effector: EndEffector = "stick",
    actuation: Actuation = "velocity",
    *,
    gravity_compensation: bool = True,
    kv: Sequence[float] | None = None,
) -> mujoco.MjSpec:
    """Build the Franka Emika Panda as a spec that a task attaches into its scene.

    Args:
        end_effector: ``"stick"``: a 0.2 m pushing rod on the flange, ``ee`` at its tip;
            ``"gripper"``: the Franka Hand, two coupled slide fingers 0-0.04 m each driven by one
            actuator on their opening (the tendon ``gripper/width`` measures it), ``ee`` at the
            point between the fingertips (0.1034 m from the flange, turned -pi/4 about z as in
            franka_description);
            also sets ``option.impratio = 10``, without which held objects slip at a 0.02 s step;
            ``"none"``: ``ee`` at the flange.
        actuation: ``"velocity"``: MuJoCo velocity servos, ctrl = joint velocity [rad/s] within
            Franka's limits, force bounded by its torque limits; ``"torque"``: motors, ctrl =
            joint torque [N m] within the torque limits. The gripper's actuator follows: opening
            speed [m/s] within +-0.2, or squeeze force [N] within +-70; positive opens.
        gravity_compensation: ``gravcomp="1"`` on every moving body, as the Panda's controller
            compensates gravity under both interfaces, so a zero command holds the pose. False
            makes the commands act against gravity.
        kv: (7,) velocity gains of the arm's servos [N m s/rad] instead of the MJCF's
            tau_max / (2 dq_max), which never reach the torque clamp from within the velocity
            limits. Stiffer gains resist loads better, but where the clamp binds MuJoCo C and MJX
            integrate differently (see ``assets/panda/panda_arm.xml``). Velocity actuation only.

    Returns:
        A fresh, uncompiled spec: bodies ``link0``..``link7`` (``link0`` is the fixed base at the
        spec's origin), joints ``joint1``..``joint7``, actuators ``actuator1``..``actuator7`` (+
        ``gripper/fingers``), sites ``flange`` and ``ee`` on ``link7``, keyframe ``home``
        (`PANDA_HOME`, fingers closed). End-effector elements are prefixed ``stick/`` or
        ``gripper/``. qpos is (7,) or, with the gripper, (9,): the arm then fingers left, right.

    Raises:
        ValueError: an unknown ``end_effector`` or ``actuation``, or ``kv`` not 7 positive gains
            or given with torque actuation.
    """
    if end_effector not in ("stick", "gripper", "none"):
        raise ValueError(f"end_effector must be 'stick', 'gripper' or 'none', got {end_effector!r}")
    check_actuation(actuation)
    spec = mujoco.MjSpec.from_file(str(PANDA_ASSETS / _ARM_FILE))
    if kv is not None:
        gains = np.asarray(kv, dtype=float)
        if actuation != "velocity" or gains.shape != (7,) or not (gains > 0).all():
            raise ValueError(
                f"kv must be 7 positive velocity gains, with actuation='velocity'; got {kv!r} "
                f"with actuation={actuation!r}"
            )
        for i, gain in enumerate(gains):
            spec.actuator(f"actuator{i + 1}").set_to_velocity(kv=float(gain))
    if end_effector != "none":
        _mount_end_effector(spec, end_effector)
    if end_effector == "gripper":
        spec.option.impratio = _GRASP_IMPRATIO
    if actuation == "torque":
        _to_torque(spec)
    if not gravity_compensation:
        for body in spec.bodies:
            body.gravcomp = 0.0
    return spec


def _mount_end_effector(spec: mujoco.MjSpec, name: str) -> None:
    """Attach an end effector at the arm's flange and move ``ee`` to its tool point.

    The tool body is rigid on ``link7``, so a site on ``link7`` at the composed pose is the same
    frame as a site on the tool; moving the arm's own ``ee`` keeps that name unprefixed (attaching
    with an empty prefix would keep the tool's names too, but MuJoCo then cannot save the model).
    """
    file, tool_site = _END_EFFECTORS[name]
    tool = mujoco.MjSpec.from_file(str(PANDA_ASSETS / file))
    root = tool.worldbody.first_body()
    site = tool.site(tool_site)
    # The tool site's pose in the flange frame: root body pose (in the flange) composed with the
    # site's pose in the root body. Both files give orientations as quaternions, never euler, so
    # the spec fields are the final values.
    pos = np.asarray(root.pos, dtype=float) + _rotate(root.quat, site.pos)
    quat = np.zeros(4)
    mujoco.mju_mulQuat(quat, np.asarray(root.quat, dtype=float), np.asarray(site.quat, dtype=float))
    flange = spec.site("flange")
    ee = spec.site("ee")
    ee.pos = np.asarray(flange.pos, dtype=float) + _rotate(flange.quat, pos)
    ee_quat = np.zeros(4)
    mujoco.mju_mulQuat(ee_quat, np.asarray(flange.quat, dtype=float), quat)
    ee.quat = ee_quat
    spec.attach(tool, prefix=f"{name}/", site=flange)


def _rotate(quat: Sequence[float] | np.ndarray, vec: Sequence[float] | np.ndarray) -> np.ndarray:
    """Rotate ``vec`` (3,) by the unit quaternion ``quat`` (4,) (w, x, y, z); returns (3,)."""
    out = np.zeros(3)
    q = np.asarray(quat, dtype=float)
    mujoco.mju_rotVecQuat(out, np.asarray(vec, dtype=float), q / np.linalg.norm(q))
    return out


def _to_torque(spec: mujoco.MjSpec) -> None:
    """Turn every velocity servo of ``spec`` into a motor whose ctrlrange is its forcerange."""
    for act in spec.actuators:
        lo, hi = (float(v) for v in act.forcerange)
        if act.forcelimited == mujoco.mjtLimited.mjLIMITED_FALSE or not lo < hi:
            raise ValueError(f"actuator {act.name!r} has no forcerange to become its torque range")
        act.set_to_motor()
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [lo, hi]
        # A motor's force is its ctrl, which ctrlrange already bounds.
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE
