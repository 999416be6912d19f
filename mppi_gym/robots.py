"""Robot models as `mujoco.MjSpec`s that a task attaches into its scene.

Two sources:

- `panda_spec`: the Franka Emika Panda written in MJCF here (``assets/panda/``) from Franka's
  published kinematics and limits and Gaz et al.'s identified inertial parameters, with a choice of
  end effector (pushing stick, parallel gripper, bare flange) and of actuation (joint velocity or
  joint torque).
- `load_urdf`: any robot from a URDF file, compiled by MuJoCo's own URDF importer once its
  ``package://`` mesh paths are resolved, with one actuator per driven joint and an ``ee`` site.

Both return a spec with ``option.timestep = 0.02`` and the ``implicitfast`` integrator, gravity
compensation on every moving body, and a site named ``ee`` whose frame is the tool point. The scene
(tables, objects, obstacles, the sensors a cost reads) belongs to the task::

    scene = mujoco.MjSpec.from_file("scene.xml")
    attach_robot(scene, panda_spec("stick"), prefix="panda/", pos=(0.0, 0.0, 0.0))
    model = scene.compile()        # sites "panda/ee", actuators "panda/actuator1".. etc.

``MjSpec.attach`` keeps the *parent's* ``<option>``, so a scene that sets no timestep would run at
MuJoCo's default 0.002 s with Euler; `attach_robot` fills the options a scene leaves at MuJoCo's
defaults (timestep, integrator, impratio) from the robot.
"""

from __future__ import annotations

import importlib.util
import os
import site
import sys
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Literal

import mujoco
import numpy as np

__all__ = [
    "PANDA_ASSETS",
    "PANDA_HOME",
    "PANDA_JOINTS",
    "TIMESTEP",
    "Actuation",
    "EndEffector",
    "attach_robot",
    "find_package",
    "load_urdf",
    "panda_spec",
]

EndEffector = Literal["stick", "gripper", "none"]
Actuation = Literal["velocity", "torque"]

PANDA_ASSETS = Path(__file__).resolve().parent / "assets" / "panda"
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
_ACTUATIONS = ("velocity", "torque")
TIMESTEP = 0.02
# Friction-to-normal impedance ratio that lets the gripper hold an object at a 0.02 s step.
_GRASP_IMPRATIO = 10.0
# Options attach_robot() takes from the robot where the scene leaves MuJoCo's default.
_INHERITED_OPTIONS = ("timestep", "integrator", "impratio")
# Configurations sampled to find each joint's smallest inertia for the URDF velocity gains.
_INERTIA_SAMPLES = 64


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
    _check_actuation(actuation)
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


def _check_actuation(actuation: str) -> None:
    if actuation not in _ACTUATIONS:
        raise ValueError(f"actuation must be 'velocity' or 'torque', got {actuation!r}")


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


def attach_robot(
    scene: mujoco.MjSpec,
    robot: mujoco.MjSpec,
    *,
    prefix: str = "robot/",
    pos: Sequence[float] = (0.0, 0.0, 0.0),
    quat: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
    inherit_options: bool = True,
) -> mujoco.MjsFrame:
    """Attach ``robot`` into ``scene`` at a new world frame; returns that frame.

    Args:
        scene: the task's spec; modified in place.
        robot: from `panda_spec` or `load_urdf`. It is attached by reference: compile the scene,
            not the robot, afterwards (MuJoCo refuses the latter).
        prefix: prepended to every name of the robot (non-empty: MuJoCo cannot save a model whose
            attached names are unprefixed).
        pos: (3,) robot base position in the world [m].
        quat: (4,) robot base orientation (w, x, y, z).
        inherit_options: where ``scene`` leaves ``timestep``, ``integrator`` or ``impratio`` at
            MuJoCo's default, take the robot's (the rest stay the scene's). ``attach`` itself
            keeps the parent's options, and the robot's servo gains assume its implicit
            integrator and step.
    """
    if not prefix:
        raise ValueError("prefix must be non-empty, e.g. 'panda/'")
    if inherit_options:
        default = mujoco.MjSpec().option
        for name in _INHERITED_OPTIONS:
            if getattr(scene.option, name) == getattr(default, name):
                setattr(scene.option, name, getattr(robot.option, name))
            else:
                # The scene's value wins either way; matching it spares MuJoCo's conflict warning.
                setattr(robot.option, name, getattr(scene.option, name))
    frame = scene.worldbody.add_frame(pos=list(pos), quat=list(quat))
    scene.attach(robot, prefix=prefix, frame=frame)
    return frame


# ---------------------------------------------------------------------------------------------
# URDF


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
    _check_actuation(actuation)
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
