"""Any robot from a URDF file, compiled by MuJoCo's own URDF importer once the file is read as a
tree (`mppi_gym.robots.urdf_tree`) and its mesh paths are resolved, with one actuator per driven
joint and an ``ee`` site."""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

import mujoco
import numpy as np

from mppi_gym.robots.actuation import TIMESTEP, Actuation, check_actuation
from mppi_gym.robots.urdf_collada import collada_vertices
from mppi_gym.robots.urdf_paths import PackageDirs, find_package
from mppi_gym.robots.urdf_tree import UrdfJoint, read_urdf

__all__ = ["find_package", "load_urdf"]

# Configurations sampled to find each joint's smallest inertia for the URDF velocity gains.
_INERTIA_SAMPLES = 64


def load_urdf(
    path: str | os.PathLike[str],
    *,
    ee_link: str,
    package_dirs: PackageDirs | None = None,
    actuation: Actuation = "velocity",
    kv: float | Mapping[str, float] | None = None,
    armature: float | Mapping[str, float] = 0.0,
    ee_pos: Sequence[float] = (0.0, 0.0, 0.0),
    ee_quat: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
    gravity_compensation: bool = True,
    timestep: float = TIMESTEP,
    fix_inertia: bool = False,
) -> mujoco.MjSpec:
    """Load a fixed-base robot from a URDF file as an uncompiled spec with actuators and ``ee``.

    The file is read as a tree: the robot is its top-level ``<link>`` and ``<joint>`` elements,
    which must form one tree (its root link is fixed to the world). ``<gazebo>``,
    ``<transmission>``, ``<ros2_control>`` and other top-level elements are dropped, and so is
    every ``<visual>``: the planner needs only collision geometry, and visuals often use meshes
    MuJoCo cannot read. Each ``<collision>`` ``<mesh filename>`` (``package://pkg/rest``,
    ``file://``, absolute or relative to the URDF) is resolved to an absolute path (see
    `find_package`). MuJoCo reads STL, OBJ and MSH meshes; a COLLADA (.dae) collision mesh is
    read here for its vertices (`mppi_gym.robots.urdf_collada`), and MuJoCo collides their
    convex hull, as it would for any mesh. MuJoCo's URDF importer then builds the model, with
    static links kept as bodies so that any link can carry ``ee``:

    - a link's mass and inertia are its ``<inertial>``; a link with ``<collision>`` geometry
      must have one (MuJoCo would otherwise make up a mass from that geometry), unless the
      URDF's ``<mujoco><compiler inertiafromgeom="auto"/></mujoco>`` asks for exactly that
      (for the links without an ``<inertial>`` only). A
      link with neither (a tool frame) is massless.

    - ``<limit lower upper>`` is the joint range; a continuous joint has none (URDF ignores its
      lower and upper, and so does this loader), nor does a joint with lower = upper (a warning
      says so). ``<limit effort>`` is the joint's actuator force range.
    - a ``<mimic>`` joint becomes a joint equality on the joint it follows (and gets no
      actuator); a mimic on a fixed joint is dropped with a warning.
    - a ``floating`` or ``planar`` joint is refused: fixed-base arms are the target; give a
      mobile base its freedom in the scene.

    Each revolute, continuous and prismatic joint that no mimic drives gets one actuator, named
    after the joint:

    - ``"velocity"``: a velocity servo, ctrlrange +-``<limit velocity>``, forcerange
      +-``<limit effort>``. Its default gain follows the Panda MJCF's rules (see
      ``assets/panda/panda_arm.xml``): at most effort / (2 velocity), so that commands within the
      limits never reach the force clamp (where MuJoCo C and MJX would integrate differently),
      and at most the joint's smallest diagonal inertia M_ii over sampled configurations divided
      by ``timestep``, so that the servo does not overshoot.
    - ``"torque"``: a motor, ctrlrange +-effort.

    A limit that is absent or zero (as in example-robot-data's double pendulums) leaves that
    control unbounded, with a warning; bound it on the returned spec
    (``spec.actuator(name).ctrlrange``) if it matters.

    Args:
        path: the URDF file.
        ee_link: the link that carries the ``ee`` site.
        package_dirs: ``{package name: folder}`` for ``package://`` paths, searched first.
        actuation: ``"velocity"`` or ``"torque"``.
        kv: velocity gain [N m s/rad or N s/m], for every joint or ``{joint: gain}``; None (or a
            joint missing from the mapping) takes the rule above.
        armature: rotor inertia added to each joint [kg m^2 or kg] (URDF has none), for every
            joint or ``{joint: value}``.
        ee_pos: (3,) ``ee`` position in ``ee_link``'s frame [m].
        ee_quat: (4,) ``ee`` orientation in ``ee_link``'s frame (w, x, y, z).
        gravity_compensation: ``gravcomp = 1`` on every body.
        timestep: ``option.timestep`` [s]; the integrator is implicitfast.
        fix_inertia: where a link's ``<inertia>`` is one MuJoCo rejects (a principal moment that
            is zero, or larger than the sum of the other two), raise its small principal moments
            to the least valid values instead of raising, with a warning that lists them.

    Raises:
        FileNotFoundError: ``path`` or a mesh does not exist, or a ``package://`` path does not
            resolve (the message names it and the ``package_dirs`` entry to pass).
        ValueError: malformed XML or not a URDF; no links, or links that are not one tree; a
            floating or planar joint, a revolute or prismatic joint without ``<limit>``, a
            limit that is not a number; a link with ``<collision>`` but no ``<inertial>``; an
            invalid inertia (without ``fix_inertia``); a mesh
            MuJoCo cannot read (it says to convert it to STL or OBJ); MuJoCo cannot compile it
            (its message and the file); ``ee_link``, a ``kv`` or an ``armature`` key naming no
            such link or joint.
    """
    check_actuation(actuation)
    urdf = Path(path).expanduser()
    parsed = read_urdf(urdf, package_dirs, fix_inertia)
    for note in parsed.notes:
        warnings.warn(note, stacklevel=2)
    try:
        spec = mujoco.MjSpec.from_string(parsed.xml)
    except ValueError as err:
        raise ValueError(f"MuJoCo could not read URDF {str(urdf)!r}: {err}") from err
    _assign_meshes(spec, parsed.meshes, urdf)
    for mesh in spec.meshes:
        file = Path(mesh.file)
        if file in parsed.collada:
            try:
                vertices = collada_vertices(file)
            except ValueError as err:
                raise ValueError(
                    f"URDF {str(urdf)!r}, <collision> of links {parsed.collada[file]}: {err}"
                ) from None
            mesh.file = ""
            mesh.uservert = vertices.ravel().tolist()
    try:
        spec.compile()
    except ValueError as err:
        hint = ""
        if "decoder" in str(err):
            hint = ("\nMuJoCo reads STL, OBJ and MSH meshes (and this loader COLLADA collision "
                    "meshes): convert that file to STL or OBJ and point the URDF at it")
        elif "mesh volume" in str(err):
            hint = "\nThat mesh is open or flat, so it has no volume: repair or replace it"
        elif "moving bodies" in str(err):
            hint = ("\nA link that a joint moves needs mass (in it or the links it carries): "
                    "give it an <inertial> with mass > 0")
        elif "inertia" in str(err):
            hint = "\nCorrect the link's <inertial> or pass fix_inertia=True"
        raise ValueError(f"MuJoCo could not compile URDF {str(urdf)!r}: {err}{hint}") from err

    spec.option.timestep = timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    if gravity_compensation:
        for body in spec.bodies:
            if body.name != "world":
                body.gravcomp = 1.0
    link_names = [b.name for b in spec.bodies if b.name != "world"]
    if ee_link not in link_names:
        merged = " (MuJoCo makes the URDF's root link 'world' its world body)" * (
            ee_link == "world" and ee_link in parsed.links)
        raise ValueError(
            f"ee_link {ee_link!r} is not a link of {str(urdf)!r}{merged}; links: {link_names}"
        )
    spec.body(ee_link).add_site(name="ee", pos=list(ee_pos), quat=list(ee_quat))

    driven = [
        parsed.joints[joint.name]
        for joint in spec.joints
        if joint.name in parsed.joints and parsed.joints[joint.name].mimic is None
        and parsed.joints[joint.name].type != "fixed"
    ]
    all_joints = [j.name for j in spec.joints]
    for joint_name, value in _per_joint(armature, all_joints, "armature", urdf).items():
        spec.joint(joint_name).armature = value
    gains = _per_joint(kv, [j.name for j in driven], "kv", urdf) if kv is not None else {}
    if actuation == "velocity" and len(gains) < len(driven):
        inertia_gains = _min_inertia(spec.compile(), timestep)
        for joint in driven:
            if joint.name not in gains:
                gain = inertia_gains[joint.name]
                if joint.velocity is not None and joint.effort is not None:
                    gain = min(gain, joint.effort / (2 * joint.velocity))
                gains[joint.name] = gain
    for joint in driven:
        _add_joint_actuator(spec, joint, actuation, gains, urdf)
    return spec


def _assign_meshes(
    spec: mujoco.MjSpec, meshes: Mapping[str, list[tuple[Path, tuple[float, ...]]]], urdf: Path
) -> None:
    """Point every collision mesh geom at the file and scale its URDF names.

    MuJoCo's importer names a mesh after its file's stem and reuses a mesh of that name, so two
    files of one stem (``gripper/base_link.STL``, ``torso/base_link.STL``) would both get the
    first one's shape. Meshes left without geoms are deleted.
    """
    kind = mujoco.mjtGeom.mjGEOM_MESH
    made: dict[tuple[Path, tuple[float, ...]], str] = {}
    names = {mesh.name for mesh in spec.meshes}
    for link, wanted in meshes.items():
        geoms = [g for g in spec.body(link).geoms if g.type == kind]
        if len(geoms) != len(wanted):
            raise ValueError(
                f"MuJoCo's URDF importer made {len(geoms)} mesh geoms for link {link!r} of "
                f"{str(urdf)!r}, whose <collision> elements name {len(wanted)} meshes"
            )
        for geom, (file, scale) in zip(geoms, wanted, strict=True):
            mesh = spec.mesh(geom.meshname)
            if Path(mesh.file) == file and tuple(float(v) for v in mesh.scale) == scale:
                continue
            if (file, scale) not in made:
                name = next(f"{file.stem}_{i}" for i in range(1, len(names) + 2)
                            if f"{file.stem}_{i}" not in names)
                names.add(name)
                spec.add_mesh(name=name, file=str(file), scale=list(scale))
                made[file, scale] = name
            geom.meshname = made[file, scale]
    used = {g.meshname for g in spec.geoms if g.type == kind}
    for mesh in list(spec.meshes):
        if mesh.name not in used:
            spec.delete(mesh)


def _per_joint(
    value: float | Mapping[str, float], joints: list[str], what: str, urdf: Path
) -> dict[str, float]:
    """Expand a scalar or ``{joint: value}`` over ``joints``, rejecting unknown joint names."""
    if not isinstance(value, Mapping):
        return dict.fromkeys(joints, float(value))
    unknown = sorted(set(value) - set(joints))
    if unknown:
        raise ValueError(f"{what} names {unknown}, not among {joints} of {str(urdf)!r}")
    return {name: float(v) for name, v in value.items()}


def _min_inertia(model: mujoco.MjModel, timestep: float) -> dict[str, float]:
    """Velocity gain ``min_q M_ii(q) / timestep`` for every 1-dof joint, by joint name.

    M_ii (armature included) is sampled at qpos0 and at `_INERTIA_SAMPLES` configurations drawn
    uniformly within the joint ranges (hinges without one over [-pi, pi]), seed 0.
    """
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    dense = np.zeros((model.nv, model.nv))
    smallest = np.full(model.nv, np.inf)
    hinge, slide = int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)
    one_dof = [j for j in range(model.njnt) if model.jnt_type[j] in (hinge, slide)]
    for sample in range(_INERTIA_SAMPLES + 1):
        data.qpos[:] = model.qpos0
        if sample:
            for j in one_dof:
                if model.jnt_limited[j]:
                    lo, hi = model.jnt_range[j]
                elif model.jnt_type[j] == hinge:
                    lo, hi = -np.pi, np.pi
                else:  # an unlimited slide: its position does not change M
                    continue
                data.qpos[model.jnt_qposadr[j]] = rng.uniform(lo, hi)
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, dense)
        smallest = np.minimum(smallest, np.diag(dense))
    return {model.joint(j).name: float(smallest[model.jnt_dofadr[j]]) / timestep for j in one_dof}


def _add_joint_actuator(
    spec: mujoco.MjSpec,
    joint: UrdfJoint,
    actuation: str,
    gains: Mapping[str, float],
    urdf: Path,
) -> None:
    """Add a velocity servo or motor on ``joint``, bounded by its URDF limits."""
    act = spec.add_actuator(name=joint.name, target=joint.name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
    fix = f"set spec.actuator({joint.name!r}).ctrlrange to bound it"
    if actuation == "torque":
        act.set_to_motor()
        _bound_ctrl(act, joint.effort, f"joint {joint.name!r} of {str(urdf)!r} has no <limit "
                    f"effort> (absent or 0): its motor is unbounded; {fix}")
        return
    act.set_to_velocity(kv=gains[joint.name])
    _bound_ctrl(act, joint.velocity, f"joint {joint.name!r} of {str(urdf)!r} has no <limit "
                f"velocity>: its command is unbounded (the URDF gives none, or 0); {fix}")
    if joint.effort is not None:
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-joint.effort, joint.effort]


def _bound_ctrl(act: mujoco.MjsActuator, bound: float | None, missing: str) -> None:
    """Limit ``act``'s control to +-``bound``; without a bound, warn with ``missing``."""
    if bound is None:
        warnings.warn(missing, stacklevel=4)
        return
    act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    act.ctrlrange = [-bound, bound]


