"""Mobile bases as MjSpecs: an omnidirectional base and a differential-drive robot.

Both are built in code (no asset file) and attached into a task's scene with
:func:`~mppi_gym.robots.attach_robot`; both have a site ``center`` at the footprint's centre at
floor height (its frame's x axis is the heading) and the collision bits of :data:`COLLISION`.

- :func:`omni_base_spec`: planar joints ``x``, ``y`` (slides) and ``yaw`` (hinge) under velocity
  servos, ctrl = (vx, vy, wz) in the world frame; the footprint is a box that collides (it
  pushes, and touches obstacles). No wheels: an omnidirectional base (the paper's holonomic
  base, mecanum wheels) is velocity-controlled in x, y and yaw, and is modelled as such.
- :func:`diff_drive_spec`: a free-floating chassis resting on two driven wheels and two
  frictionless casters, ctrl = (v, omega). Two fixed tendons measure v = r (qd_l + qd_r) / 2
  and omega = r (qd_r - qd_l) / b (r the wheel radius, b the track), and one velocity servo on
  each drives it, so the command becomes wheel torques; the robot then moves only where the
  wheels' friction on the floor takes it. Nothing kinematic: no sideways motion because the
  wheels grip, not because a model forbids it.

Dimensions: the paper names its robots only by picture (an omnidirectional base, a
differential-drive "Boxer"-like platform); the sizes, masses and limits here are of that class,
chosen here, not copied from a datasheet.

Wheels and casters are spheres, which every engine (MuJoCo C, MJX, MuJoCo Warp) collides with a
plane analytically.
"""

from __future__ import annotations

import dataclasses

import mujoco

from mppi_gym.robots.actuation import TIMESTEP

__all__ = ["COLLISION", "DIFF_DRIVE", "OMNI_BASE", "DiffDriveDims", "OmniBaseDims",
           "diff_drive_spec", "omni_base_spec"]

# Collision bits (contype, conaffinity) shared with the scenes of the mobile tasks:
#   floor: collides with wheels and bodies; wheels: the floor only; bodies (chassis, objects,
#   obstacles): the floor and each other.
COLLISION: dict[str, tuple[int, int]] = {
    "floor": (1, 6),
    "wheel": (2, 1),
    "body": (4, 5),
}


@dataclasses.dataclass(frozen=True)
class OmniBaseDims:
    """An omnidirectional base: square footprint, planar velocity limits."""

    half_length: float = 0.25  # footprint half extent along x [m]
    half_width: float = 0.25  # along y [m]
    half_height: float = 0.1  # chassis box half height [m]
    clearance: float = 0.05  # floor to chassis bottom [m]
    mass: float = 20.0  # [kg]
    max_speed: float = 1.0  # per axis [m/s]
    max_yaw_rate: float = 1.5  # [rad/s]


@dataclasses.dataclass(frozen=True)
class DiffDriveDims:
    """A differential-drive robot: box chassis, two driven wheels, two casters."""

    half_length: float = 0.3  # chassis half extent along x [m]
    half_width: float = 0.22  # along y [m]
    half_height: float = 0.08  # chassis box half height [m]
    wheel_radius: float = 0.08  # [m]
    track: float = 0.40  # distance between the wheels' contact points [m]
    caster_radius: float = 0.04  # [m]
    caster_offset: float = 0.22  # casters ahead and behind the wheel axle [m]
    mass: float = 25.0  # chassis [kg]
    wheel_mass: float = 1.0  # each [kg]
    max_speed: float = 1.0  # |v| [m/s]
    max_yaw_rate: float = 2.0  # |omega| [rad/s]
    wheel_friction: float = 1.0  # sliding friction of the wheels' rubber
    # Each wheel hinge's armature [kg m^2]: the motor's rotor inertia reflected through its
    # gearbox (about 1e-5 kg m^2 x a 30-40:1 ratio). Physically there, and needed: the v / omega
    # servos act on tendons that span both wheels (cross-branch), whose velocity damping MuJoCo
    # >= 4.2 integrates explicitly, and with the bare 0.00256 kg m^2 sphere a lifted wheel is
    # unstable at 0.02-0.04 s steps (h d / I = 2.9-5.8 > 2).
    wheel_armature: float = 0.015


OMNI_BASE = OmniBaseDims()
DIFF_DRIVE = DiffDriveDims()


def _bits(geom: mujoco.MjsGeom, kind: str) -> None:
    geom.contype, geom.conaffinity = COLLISION[kind]


def omni_base_spec(dims: OmniBaseDims = OMNI_BASE, *, kv: float | None = None) -> mujoco.MjSpec:
    """The omnidirectional base: body ``base`` on joints ``x``, ``y``, ``yaw``.

    Args:
        dims: footprint, mass and limits.
        kv: the x and y servos' gain [N s/m]; default mass / 0.02 s (the velocity follows the
            command within about one 0.04 s control step under implicitfast).

    Returns:
        A fresh spec; actuators ``vx``, ``vy`` (world frame, within +-max_speed) and ``wz``
        (within +-max_yaw_rate); geom ``footprint``; site ``center``. qpos (3,): x, y, yaw.
    """
    spec = mujoco.MjSpec()
    spec.modelname = "omni_base"
    spec.option.timestep = TIMESTEP
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    z = dims.clearance + dims.half_height
    base = spec.worldbody.add_body(name="base", pos=[0.0, 0.0, z])
    base.add_joint(name="x", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1, 0, 0])
    base.add_joint(name="y", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 1, 0])
    base.add_joint(name="yaw", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1])
    foot = base.add_geom(name="footprint", type=mujoco.mjtGeom.mjGEOM_BOX,
                         size=[dims.half_length, dims.half_width, dims.half_height],
                         mass=dims.mass, rgba=[0.3, 0.3, 0.35, 1.0])
    _bits(foot, "body")
    base.add_geom(name="front", type=mujoco.mjtGeom.mjGEOM_BOX,
                  size=[0.02, dims.half_width * 0.6, 0.01],
                  pos=[dims.half_length - 0.03, 0.0, dims.half_height + 0.01],
                  rgba=[0.9, 0.9, 0.2, 1.0], contype=0, conaffinity=0, mass=0.0)
    base.add_site(name="center", pos=[0.0, 0.0, -z])
    gain = dims.mass / 0.02 if kv is None else kv
    # Yaw: inertia of the square footprint about z, the same time constant.
    inertia = dims.mass * (dims.half_length ** 2 + dims.half_width ** 2) / 3.0
    for name, joint, limit, k in (("vx", "x", dims.max_speed, gain),
                                  ("vy", "y", dims.max_speed, gain),
                                  ("wz", "yaw", dims.max_yaw_rate, inertia / 0.02)):
        act = spec.add_actuator(name=name, target=joint,
                                trntype=mujoco.mjtTrn.mjTRN_JOINT,
                                ctrlrange=[-limit, limit], ctrllimited=True)
        act.set_to_velocity(kv=k)
    return spec


def diff_drive_spec(dims: DiffDriveDims = DIFF_DRIVE, *, kv: float | None = None
                    ) -> mujoco.MjSpec:
    """The differential-drive robot: body ``chassis`` on a free joint ``chassis``, wheels
    ``left_wheel`` / ``right_wheel`` on hinges ``left`` / ``right``, casters ahead and behind.

    Args:
        dims: chassis, wheels, casters, masses and limits.
        kv: the forward servo's gain [N s/m]; default total mass / 0.25 s. The turning servo's
            gain follows from the chassis' yaw inertia with the same time constant. A stiffer
            servo asks more torque of a step in the command than the wheels' grip passes
            (about 3 m/s^2), and the wheels spin.

    Returns:
        A fresh spec; actuators ``v`` (forward speed [m/s], within +-max_speed) and ``omega``
        (yaw rate [rad/s], within +-max_yaw_rate) on the tendons ``forward`` and ``turn``;
        geom ``footprint`` (the chassis box, which pushes); site ``center`` on the axle's
        midpoint at floor height. qpos (9,): chassis position (3) and quaternion (4), then the
        left and right wheel angles.
    """
    spec = mujoco.MjSpec()
    spec.modelname = "diff_drive"
    spec.option.timestep = TIMESTEP
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    r = dims.wheel_radius
    # The chassis frame sits at the wheel axle's height; the box hangs around it.
    chassis = spec.worldbody.add_body(name="chassis", pos=[0.0, 0.0, r])
    chassis.add_freejoint(name="chassis")
    box_z = dims.half_height + 0.01 - r + dims.caster_radius
    foot = chassis.add_geom(name="footprint", type=mujoco.mjtGeom.mjGEOM_BOX,
                            size=[dims.half_length, dims.half_width, dims.half_height],
                            pos=[0.0, 0.0, box_z], mass=dims.mass,
                            rgba=[0.85, 0.45, 0.1, 1.0])
    _bits(foot, "body")
    chassis.add_geom(name="front", type=mujoco.mjtGeom.mjGEOM_BOX,
                     size=[0.02, dims.half_width * 0.6, 0.01],
                     pos=[dims.half_length - 0.03, 0.0, box_z + dims.half_height + 0.01],
                     rgba=[0.1, 0.1, 0.1, 1.0], contype=0, conaffinity=0, mass=0.0)
    chassis.add_site(name="center", pos=[0.0, 0.0, -r])
    half_track = dims.track / 2.0
    for side, y in (("left", half_track), ("right", -half_track)):
        wheel = chassis.add_body(name=f"{side}_wheel", pos=[0.0, y, 0.0])
        wheel.add_joint(name=side, type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0],
                        armature=dims.wheel_armature)
        geom = wheel.add_geom(name=f"{side}_wheel", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                              size=[r, 0, 0], mass=dims.wheel_mass,
                              friction=[dims.wheel_friction, 0.005, 0.0001],
                              rgba=[0.1, 0.1, 0.1, 1.0])
        _bits(geom, "wheel")
    cz = dims.caster_radius - r  # casters touch the floor too
    for name, x in (("front_caster", dims.caster_offset), ("rear_caster", -dims.caster_offset)):
        # condim 1 with priority over the floor: a frictionless contact, a caster that turns
        # freely in every direction (equal priorities would take the larger condim).
        geom = chassis.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_SPHERE,
                                size=[dims.caster_radius, 0, 0], pos=[x, 0.0, cz], mass=0.2,
                                condim=1, priority=1, friction=[0.0, 0.0, 0.0],
                                rgba=[0.5, 0.5, 0.5, 1.0])
        _bits(geom, "wheel")
    # Wheel angles -> chassis speeds: v = r (qd_l + qd_r) / 2, omega = r (qd_r - qd_l) / b.
    # The hinges turn about +y: rolling forward (+x) turns a wheel by a positive angle.
    for name, coef in (("forward", (r / 2.0, r / 2.0)),
                       ("turn", (-r / dims.track, r / dims.track))):
        tendon = spec.add_tendon(name=name)
        tendon.wrap_joint("left", coef[0])
        tendon.wrap_joint("right", coef[1])
    total = dims.mass + 2 * dims.wheel_mass + 0.4
    tau = 0.25  # [s]
    gain = total / tau if kv is None else kv
    yaw_inertia = (dims.mass * (dims.half_length ** 2 + dims.half_width ** 2) / 3.0
                   + 2 * dims.wheel_mass * half_track ** 2)
    for name, tendon_name, limit, k in (("v", "forward", dims.max_speed, gain),
                                        ("omega", "turn", dims.max_yaw_rate,
                                         yaw_inertia / tau)):
        act = spec.add_actuator(name=name, target=tendon_name,
                                trntype=mujoco.mjtTrn.mjTRN_TENDON,
                                ctrlrange=[-limit, limit], ctrllimited=True)
        act.set_to_velocity(kv=k)
    return spec
