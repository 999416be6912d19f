"""Any robot from a URDF file, compiled by MuJoCo's own URDF importer once its ``package://``
mesh paths are resolved, with one actuator per driven joint and an ``ee`` site."""

from __future__ import annotations

import importlib.util
import os
import site
import sys
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path

import mujoco
import numpy as np

from mppi_gym.robots.actuation import TIMESTEP, Actuation, check_actuation

__all__ = ["find_package", "load_urdf"]

# Configurations sampled to find each joint's smallest inertia for the URDF velocity gains.
_INERTIA_SAMPLES = 64


def find_package(
    name: str, package_dirs: Mapping[str, str | os.PathLike[str]] | None = None
) -> Path:
    """Locate the folder that ``package://<name>/`` refers to.

    Searched in order: ``package_dirs[name]``; ``share/<name>`` under every site-packages'
    ``cmeel.prefix`` (where PyPI wheels of ROS packages, e.g. example-robot-data, install) and
    under ``sys.prefix``; ``share/<name>`` under each ``AMENT_PREFIX_PATH`` entry; ``<name>``
    under each ``ROS_PACKAGE_PATH`` entry; an importable Python package of that name.

    Raises:
        FileNotFoundError: not found; the message lists the places searched and what to pass.
    """
    if package_dirs and name in package_dirs:
        given = Path(package_dirs[name]).expanduser()
        if not given.is_dir():
            raise FileNotFoundError(f"package_dirs[{name!r}] = {str(given)!r} is not a directory")
        return given.resolve()
    site_dirs = [*site.getsitepackages(), site.getusersitepackages(), *sys.path]
    candidates = [Path(d) / "cmeel.prefix" / "share" / name for d in dict.fromkeys(site_dirs) if d]
    candidates.append(Path(sys.prefix) / "share" / name)
    for env, sub in (("AMENT_PREFIX_PATH", ("share", name)), ("ROS_PACKAGE_PATH", (name,))):
        candidates += [Path(p, *sub) for p in os.environ.get(env, "").split(os.pathsep) if p]
    for cand in candidates:
        if cand.is_dir():
            return cand.resolve()
    module = name.replace("-", "_")
    if module.isidentifier():
        try:
            found = importlib.util.find_spec(module)
        except (ImportError, ValueError):
            found = None
        if found is not None and found.submodule_search_locations:
            return Path(next(iter(found.submodule_search_locations))).resolve()
    searched = "\n  ".join(str(c) for c in candidates)
    raise FileNotFoundError(
        f"package {name!r} not found; searched package_dirs and:\n  {searched}\n"
        f"Install the package that provides it or pass "
        f"package_dirs={{{name!r}: '/path/to/{name}'}} (the folder package://{name}/ refers to)."
    )


def load_urdf(
    path: str | os.PathLike[str],
    *,
    ee_link: str,
    package_dirs: Mapping[str, str | os.PathLike[str]] | None = None,
    actuation: Actuation = "velocity",
    kv: float | Mapping[str, float] | None = None,
    armature: float | Mapping[str, float] = 0.0,
    ee_pos: Sequence[float] = (0.0, 0.0, 0.0),
    ee_quat: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
    gravity_compensation: bool = True,
    timestep: float = TIMESTEP,
) -> mujoco.MjSpec:
    """Load a robot from a URDF file as an uncompiled spec with actuators and an ``ee`` site.

    ``package://pkg/rest`` and relative mesh paths are rewritten to absolute ones (see
    `find_package`); ``<visual>`` elements are dropped, since the planner needs only collision
    geometry and MuJoCo cannot read the COLLADA (.dae) meshes visuals often use. MuJoCo's URDF
    importer then builds the model (``<limit effort>`` becomes the joint's actuator force range,
    a ``<mimic>`` joint a joint equality), with static links kept as bodies so that any link can
    carry ``ee``. Each hinge and slide joint that no equality drives gets one actuator, named
    after the joint:

    - ``"velocity"``: a velocity servo, ctrlrange +-``<limit velocity>``, forcerange
      +-``<limit effort>``. Its default gain follows the Panda MJCF's rules (see
      ``assets/panda/panda_arm.xml``): at most effort / (2 velocity), so that commands within the
      limits never reach the force clamp (where MuJoCo C and MJX would integrate differently),
      and at most the joint's smallest diagonal inertia M_ii over sampled configurations divided
      by ``timestep``, so that the servo does not overshoot.
    - ``"torque"``: a motor, ctrlrange +-effort.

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

    Raises:
        FileNotFoundError: ``path`` or a mesh does not exist, or a ``package://`` path does not
            resolve (the message names it and the ``package_dirs`` entry to pass).
        ValueError: malformed XML or not a URDF, MuJoCo cannot compile it (its message and the
            file), or ``ee_link``, a ``kv`` or an ``armature`` key names no such link or joint.
    """
    check_actuation(actuation)
    urdf = Path(path).expanduser()
    if not urdf.is_file():
        raise FileNotFoundError(f"URDF file not found: {str(urdf)!r}")
    try:
        tree = ET.parse(urdf)
    except ET.ParseError as err:
        raise ValueError(f"malformed URDF {str(urdf)!r}: {err}") from err
    robot = tree.getroot()
    if robot.tag != "robot":
        raise ValueError(
            f"{str(urdf)!r} is not a URDF: root element <{robot.tag}>, expected <robot>"
        )

    for link in robot.iter("link"):
        for visual in link.findall("visual"):
            link.remove(visual)
    resolved: dict[str, Path] = {}
    for element in robot.iter():
        filename = element.get("filename")
        if filename is not None:
            element.set("filename", str(_resolve_uri(filename, urdf, package_dirs, resolved)))
    # strippath would cut the absolute paths back to bare names; fusestatic would merge fixed
    # links (a tool-centre-point link, say) into their parents, so `ee_link` might not exist.
    ext = robot.find("mujoco")
    if ext is None:
        ext = ET.SubElement(robot, "mujoco")
    compiler = ext.find("compiler")
    if compiler is None:
        compiler = ET.SubElement(ext, "compiler")
    compiler.set("strippath", "false")
    compiler.set("fusestatic", "false")

    velocity_limits = {
        joint.get("name", ""): _urdf_velocity_limit(joint, urdf) for joint in robot.iter("joint")
    }
    try:
        spec = mujoco.MjSpec.from_string(ET.tostring(robot, encoding="unicode"))
        spec.compile()
    except ValueError as err:
        raise ValueError(f"MuJoCo could not compile URDF {str(urdf)!r}: {err}") from err

    spec.option.timestep = timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    if gravity_compensation:
        for body in spec.bodies:
            if body.name != "world":
                body.gravcomp = 1.0
    link_names = [b.name for b in spec.bodies if b.name != "world"]
    if ee_link not in link_names:
        raise ValueError(f"ee_link {ee_link!r} is not a link of {str(urdf)!r}; links: {link_names}")
    spec.body(ee_link).add_site(name="ee", pos=list(ee_pos), quat=list(ee_quat))

    followers = {eq.name1 for eq in spec.equalities if eq.type == mujoco.mjtEq.mjEQ_JOINT}
    driven = [
        joint
        for joint in spec.joints
        if joint.type in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE)
        and joint.name not in followers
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
                velocity, effort = velocity_limits.get(joint.name), _effort(joint)
                if velocity is not None and effort is not None:
                    gain = min(gain, effort / (2 * velocity))
                gains[joint.name] = gain
    for joint in driven:
        _add_joint_actuator(spec, joint, actuation, velocity_limits.get(joint.name), gains, urdf)
    return spec


def _urdf_velocity_limit(joint: ET.Element, urdf: Path) -> float | None:
    """``<limit velocity>`` of a URDF ``<joint>``; None where absent or not positive."""
    limit = joint.find("limit")
    raw = limit.get("velocity") if limit is not None else None
    if raw is None:
        return None
    try:
        value = float(raw)
    except ValueError:
        raise ValueError(
            f"malformed URDF {str(urdf)!r}: joint {joint.get('name')!r} has "
            f"<limit velocity={raw!r}>, not a number"
        ) from None
    return value if value > 0 else None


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
    joint: mujoco.MjsJoint,
    actuation: str,
    velocity: float | None,
    gains: Mapping[str, float],
    urdf: Path,
) -> None:
    """Add a velocity servo or motor on ``joint``, bounded by its URDF limits."""
    act = spec.add_actuator(name=joint.name, target=joint.name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
    effort = _effort(joint)
    if actuation == "torque":
        act.set_to_motor()
        _bound_ctrl(act, effort, f"joint {joint.name!r} of {str(urdf)!r} has no <limit effort>: "
                    "its motor is unbounded")
        return
    act.set_to_velocity(kv=gains[joint.name])
    _bound_ctrl(act, velocity, f"joint {joint.name!r} of {str(urdf)!r} has no <limit "
                "velocity>: its command is unbounded")
    if effort is not None:
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-effort, effort]


def _bound_ctrl(act: mujoco.MjsActuator, bound: float | None, missing: str) -> None:
    """Limit ``act``'s control to +-``bound``; without a bound, warn with ``missing``."""
    if bound is None:
        warnings.warn(missing, stacklevel=4)
        return
    act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    act.ctrlrange = [-bound, bound]


def _effort(joint: mujoco.MjsJoint) -> float | None:
    """The joint's ``<limit effort>``, which MuJoCo's URDF importer makes its actuator force
    range; None where the URDF gives none."""
    lo, hi = (float(v) for v in joint.actfrcrange)
    limited = joint.actfrclimited != mujoco.mjtLimited.mjLIMITED_FALSE
    return hi if limited and lo < hi else None


def _resolve_uri(
    uri: str,
    urdf: Path,
    package_dirs: Mapping[str, str | os.PathLike[str]] | None,
    cache: dict[str, Path],
) -> Path:
    """Absolute path of a URDF ``filename``: ``package://``, ``file://``, absolute or relative.

    ``cache`` maps package names already found to their folders.
    """
    hint = ""
    if uri.startswith("package://"):
        name, _, rest = uri[len("package://") :].partition("/")
        if name not in cache:
            try:
                cache[name] = find_package(name, package_dirs)
            except FileNotFoundError as err:
                raise FileNotFoundError(f"{str(urdf)!r}: cannot resolve {uri!r}: {err}") from None
        target = cache[name] / rest
        hint = f" (package {name!r} is {str(cache[name])!r}; package_dirs can point elsewhere)"
    elif uri.startswith("file://"):
        target = Path(uri[len("file://") :])
    else:
        target = Path(uri) if Path(uri).is_absolute() else urdf.parent / uri
    if not target.is_file():
        raise FileNotFoundError(f"{str(urdf)!r}: mesh {uri!r} not found at {str(target)!r}{hint}")
    return target.resolve()
