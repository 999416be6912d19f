"""Read a URDF as the tree it is, check it, and write the part MuJoCo's URDF importer should see.

Only the top-level ``<robot><link>`` and ``<robot><joint>`` elements describe the robot. What else
a URDF carries (``<gazebo>`` with its plugins, ``<transmission>`` with its name-only ``<joint>``
tags, ``<ros2_control>``, ``<sensor>``, ``<material>``) is for other programs and is dropped, so
neither its ``filename`` attributes nor its ``<joint>`` tags are taken for the robot's.
"""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from mppi_gym.robots.urdf_paths import PackageDirs, resolve_mesh

__all__ = ["ParsedUrdf", "UrdfJoint", "read_urdf"]

_MOVING = ("revolute", "continuous", "prismatic")
_JOINT_TYPES = (*_MOVING, "fixed")
_TINY = 1e-15  # MuJoCo's mjMINVAL: smaller principal moments count as zero


@dataclasses.dataclass(frozen=True)
class UrdfJoint:
    """A top-level URDF joint: its ``type``, ``<limit velocity>`` and ``<limit effort>`` (None
    where absent or zero: no bound), and the joint its ``<mimic>`` follows (None if none)."""

    name: str
    type: str
    velocity: float | None
    effort: float | None
    mimic: str | None


@dataclasses.dataclass(frozen=True)
class ParsedUrdf:
    """A checked URDF: ``xml`` for MuJoCo (links with their inertials and collision geometry
    only, mesh paths absolute), its links and joints in file order, each link's collision meshes
    (file, scale) in order, the COLLADA ones with the links that use them, and ``notes``:
    warnings for the caller to issue."""

    xml: str
    links: list[str]
    joints: dict[str, UrdfJoint]
    meshes: dict[str, list[tuple[Path, tuple[float, ...]]]]
    collada: dict[Path, list[str]]
    notes: list[str]


def read_urdf(urdf: Path, package_dirs: PackageDirs | None, fix_inertia: bool) -> ParsedUrdf:
    """Parse, check and clean the URDF file ``urdf`` (see `mppi_gym.robots.load_urdf`).

    Raises:
        FileNotFoundError: the file, a mesh or a ``package://`` package does not exist.
        ValueError: malformed XML, not a ``<robot>``, no links, links that are not one tree,
            a floating or planar joint, a bad ``<limit>`` or ``<mimic>``, a link with
            ``<collision>`` but no ``<inertial>`` (unless the URDF's ``<mujoco><compiler>``
            sets ``inertiafromgeom``), an inertia MuJoCo rejects (unless ``fix_inertia``).
    """
    where = repr(str(urdf))
    if not urdf.is_file():
        raise FileNotFoundError(f"URDF file not found: {where}")
    try:
        robot = ET.parse(urdf).getroot()
    except ET.ParseError as err:
        raise ValueError(f"malformed URDF {where}: {err}") from err
    if robot.tag != "robot":
        raise ValueError(f"{where} is not a URDF: root element <{robot.tag}>, expected <robot>")
    links = _names(robot.findall("link"), "link", where)
    if not links:
        raise ValueError(
            f"URDF {where} has no <link> (an unexpanded xacro file, or a wrapper that includes "
            "others?): load the URDF that lists the robot's links and joints"
        )
    joint_elements = robot.findall("joint")
    names = _names(joint_elements, "joint", where)
    notes: list[str] = []
    joints = {
        name: _joint(el, names, where, notes)
        for name, el in zip(names, joint_elements, strict=True)
    }
    for follower in joints.values():
        if follower.mimic is not None and joints[follower.mimic].type not in _MOVING:
            raise ValueError(
                f"URDF {where}: joint {follower.name!r} mimics {follower.mimic!r}, a "
                f"{joints[follower.mimic].type} joint; a mimic follows a moving joint"
            )
    _check_tree(links, joint_elements, where)
    notes = _group_notes(notes, where)

    clean = ET.Element("robot", {"name": robot.get("name", "robot")})
    collada: dict[Path, list[str]] = {}
    meshes: dict[str, list[tuple[Path, tuple[float, ...]]]] = {}
    packages: dict[str, Path] = {}
    bad_inertia: list[str] = []
    no_inertial: list[str] = []
    for link in robot.findall("link"):
        out = ET.SubElement(clean, "link", {"name": link.get("name", "")})
        inertial = link.find("inertial")
        if inertial is None and link.find("collision") is not None:
            no_inertial.append(link.get("name", ""))
        if inertial is not None:
            out.append(inertial)
            if (problem := _inertia_problem(inertial, fix_inertia)) is not None:
                bad_inertia.append(f"link {link.get('name')!r}: {problem}")
        for collision in link.findall("collision"):
            out.append(collision)
            for mesh in collision.findall("geometry/mesh"):
                uri = mesh.get("filename")
                if not uri:
                    raise ValueError(
                        f"URDF {where}: a <collision><mesh> of link {link.get('name')!r} has no "
                        "filename"
                    )
                path = resolve_mesh(uri, urdf, package_dirs, packages)
                mesh.set("filename", str(path))
                raw_scale = mesh.get("scale", "1 1 1")
                try:
                    scale = tuple(float(v) for v in raw_scale.split())
                except ValueError:
                    scale = ()
                if len(scale) != 3:
                    raise ValueError(
                        f"malformed URDF {where}: <mesh filename={uri!r} scale={raw_scale!r}> "
                        f"of link {link.get('name')!r}: scale must be three numbers"
                    )
                meshes.setdefault(link.get("name", ""), []).append((path, scale))
                if path.suffix.lower() == ".dae":
                    collada.setdefault(path, []).append(link.get("name", ""))
    for joint in joint_elements:
        clean.append(joint)
    if (extension := robot.find("mujoco")) is not None:
        clean.append(extension)
    extension = robot.find("mujoco/compiler")
    chosen = extension is not None and extension.get("inertiafromgeom") is not None
    if no_inertial and not chosen:
        # MuJoCo's importer would give such a link the mass of its collision geometry at
        # 1000 kg/m^3 (3 kg for a 0.1 x 0.1 x 0.3 m box) without a word; URDF says the link
        # is massless. Neither is what the file's author measured, so ask.
        raise ValueError(
            f"URDF {where}: links {no_inertial} have <collision> geometry but no <inertial>; "
            "MuJoCo would make up their mass from that geometry (water's density: 3 kg for a "
            "0.1 x 0.1 x 0.3 m box). Give each an <inertial> with its mass and inertia, or "
            'add <mujoco><compiler inertiafromgeom="auto"/></mujoco> to the URDF to take the '
            "mass from the geometry on purpose."
        )
    if bad_inertia and not fix_inertia:
        raise ValueError(
            f"URDF {where}: MuJoCo rejects these inertias (each principal moment must be "
            "positive and at most the sum of the other two):\n  " + "\n  ".join(bad_inertia)
            + "\nCorrect them in the URDF, or pass fix_inertia=True to raise the small moments "
            "to the least valid values (with a warning)."
        )
    if bad_inertia:
        notes.append(f"{where}: fix_inertia changed " + "; ".join(bad_inertia))
    if not clean.findall("link/collision"):
        notes.append(
            f"{where} has no <collision> geometry (its <visual> geometry is dropped): the robot "
            "makes no contacts"
        )
    # strippath would cut the absolute paths back to bare names; fusestatic would merge fixed
    # links (a tool-centre-point link, say) into their parents, so `ee_link` might not exist.
    ext = clean.find("mujoco")
    if ext is None:
        ext = ET.SubElement(clean, "mujoco")
    compiler = ext.find("compiler")
    if compiler is None:
        compiler = ET.SubElement(ext, "compiler")
    compiler.set("strippath", "false")
    compiler.set("fusestatic", "false")
    xml = ET.tostring(clean, encoding="unicode")
    return ParsedUrdf(xml, links, joints, meshes, collada, notes)


def _group_notes(notes: list[str], where: str) -> list[str]:
    """One warning per kind of joint note `_joint` made, naming all its joints."""
    unranged = [n.partition(":")[2] for n in notes if n.startswith("unranged:")]
    mimics = [n.partition(":")[2] for n in notes if n.startswith("fixed_mimic:")]
    out = []
    if unranged:
        out.append(
            f"{where}: joints {unranged} have <limit lower> = upper; MuJoCo reads that as no "
            "range (as for a continuous joint), not as a locked joint"
        )
    if mimics:
        out.append(f"{where}: the <mimic> of fixed joints {mimics} is ignored (they do not move)")
    return out


def _names(elements: list[ET.Element], what: str, where: str) -> list[str]:
    """The ``name`` of each element; raise on a missing or repeated one."""
    names = [el.get("name") or "" for el in elements]
    if "" in names:
        raise ValueError(f"URDF {where}: a <{what}> has no name (number {names.index('') + 1})")
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ValueError(f"URDF {where}: {what} names {repeated} are used more than once")
    return names


def _joint(el: ET.Element, names: list[str], where: str, notes: list[str]) -> UrdfJoint:
    """Check one top-level ``<joint>`` and read its limits; edits ``el`` for MuJoCo."""
    name, kind = el.get("name", ""), el.get("type")
    if kind in ("floating", "planar"):
        raise ValueError(
            f"URDF {where}: joint {name!r} is {kind}; load_urdf builds fixed-base robots. Make "
            "it fixed (or remove it with its parent link) and give the base its freedom in the "
            "scene instead, e.g. a free joint on the body the robot is attached to"
        )
    if kind not in _JOINT_TYPES:
        raise ValueError(
            f"URDF {where}: joint {name!r} has type {kind!r}, not one of {list(_JOINT_TYPES)}"
        )
    limit = el.find("limit")
    if kind in ("revolute", "prismatic") and limit is None:
        raise ValueError(
            f"URDF {where}: {kind} joint {name!r} has no <limit> (URDF requires lower, upper, "
            "effort and velocity there); add one, or make a revolute joint without a range "
            "continuous"
        )
    values = {}
    for attr in ("lower", "upper", "effort", "velocity"):
        raw = limit.get(attr, "0") if limit is not None else "0"
        try:
            values[attr] = float(raw)
        except ValueError:
            raise ValueError(
                f"malformed URDF {where}: joint {name!r} has <limit {attr}={raw!r}>, not a number"
            ) from None
    if values["effort"] < 0 or values["velocity"] < 0:
        raise ValueError(
            f"URDF {where}: joint {name!r} has a negative <limit effort> or velocity: {values}"
        )
    if kind in ("revolute", "prismatic") and values["lower"] > values["upper"]:
        raise ValueError(
            f"URDF {where}: joint {name!r} has <limit lower={values['lower']}> above "
            f"upper={values['upper']}"
        )
    if kind in ("revolute", "prismatic") and values["lower"] == values["upper"]:
        notes.append(f"unranged:{name}")
    if kind == "continuous" and limit is not None:  # URDF: continuous joints have no range
        limit.attrib.pop("lower", None)
        limit.attrib.pop("upper", None)
    mimic = el.find("mimic")
    if mimic is not None and kind not in _MOVING:
        notes.append(f"fixed_mimic:{name}")
        el.remove(mimic)
        mimic = None
    followed = mimic.get("joint") if mimic is not None else None
    if mimic is not None and followed not in names:
        raise ValueError(
            f"URDF {where}: joint {name!r} has <mimic joint={followed!r}>, which is not a joint"
        )
    return UrdfJoint(
        name, kind, values["velocity"] or None, values["effort"] or None, followed
    )


def _check_tree(links: list[str], joints: list[ET.Element], where: str) -> None:
    """Raise unless the joints connect the links into one tree."""
    parent_of: dict[str, str] = {}
    children: dict[str, list[str]] = {link: [] for link in links}
    for joint in joints:
        ends = {}
        for end in ("parent", "child"):
            tag = joint.find(end)
            link = tag.get("link") if tag is not None else None
            if link not in children:
                # the wording tests/test_panda_model.py expects of a URDF MuJoCo cannot compile
                raise ValueError(
                    f"MuJoCo could not compile URDF {where}: joint {joint.get('name')!r} has "
                    f"<{end} link={link!r}>, which is not a <link> of it"
                )
            ends[end] = link
        child = ends["child"]
        if child in parent_of:
            raise ValueError(
                f"URDF {where}: link {child!r} is the child of two joints (of links "
                f"{parent_of[child]!r} and {ends['parent']!r}); a URDF is a tree"
            )
        parent_of[child] = ends["parent"]
        children[ends["parent"]].append(child)
    roots = [link for link in links if link not in parent_of]
    if len(roots) != 1:
        raise ValueError(
            f"URDF {where}: links {roots} have no parent joint; a URDF is one tree with one root "
            "link: join them with joints" if roots else
            f"URDF {where}: its joints form a loop (no link is without a parent); a URDF is a tree"
        )
    reached, stack = set(), [roots[0]]
    while stack:
        link = stack.pop()
        reached.add(link)
        stack += children[link]
    if len(reached) != len(links):
        loop = sorted(set(links) - reached)
        raise ValueError(f"URDF {where}: joints between links {loop} form a loop; a URDF is a tree")


def _inertia_problem(inertial: ET.Element, fix: bool) -> str | None:
    """Why MuJoCo would reject ``inertial``'s ``<inertia>`` (None if it would not); with ``fix``,
    raise its principal moments to the least valid ones in place."""
    el = inertial.find("inertia")
    if el is None:
        return None
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    try:
        xx, xy, xz, yy, yz, zz = (float(el.get(k, "0")) for k in keys)
    except ValueError:
        return f"<inertia> {el.attrib} has a value that is not a number"
    tensor = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    if not tensor.any():
        return None  # a point mass (or a massless frame): MuJoCo takes it
    moments, axes = np.linalg.eigh(tensor)
    a, b, c = moments
    if a > _TINY and a + b >= c * (1 - 1e-9):
        return None
    if not fix:
        return f"principal moments {_fmt(moments)}"
    floor = max(1e-3 * c, 1e-12)
    new = np.maximum(moments, floor)
    deficit = new[2] * (1 + 1e-6) - new[0] - new[1]
    if deficit > 0:
        new[:2] += deficit / 2
    fixed = axes @ np.diag(new) @ axes.T
    for key, value in zip(keys, fixed[np.triu_indices(3)], strict=True):
        el.set(key, repr(float(value)))
    return f"principal moments {_fmt(moments)} -> {_fmt(new)}"


def _fmt(values: np.ndarray) -> str:
    return "[" + ", ".join(f"{v:.3g}" for v in values) + "]"
