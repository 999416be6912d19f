"""What a viewer draws of a MuJoCo world: its shapes (from the MjModel) and their poses (MjData).

Nothing here needs a viewer library: :func:`scene_shapes` lists the geoms and sites MuJoCo's own
viewer shows by default (groups 0-2, not fully transparent) with their type, size and colour,
and :class:`PoseReader` gives their world poses for a state, from its own MjData so that a
viewer never writes into the world's.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import mujoco
import numpy as np

__all__ = ["SHAPE_KINDS", "PoseReader", "Shape", "geometry_signature", "scene_shapes"]

# MuJoCo geom types a viewer draws, by name; heightfields, SDFs and flexes are left out.
SHAPE_KINDS = {
    int(mujoco.mjtGeom.mjGEOM_PLANE): "plane",
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoid",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
    int(mujoco.mjtGeom.mjGEOM_BOX): "box",
    int(mujoco.mjtGeom.mjGEOM_MESH): "mesh",
}
VISIBLE_GROUPS = (0, 1, 2)  # what MuJoCo's viewer shows by default


@dataclasses.dataclass(frozen=True)
class Shape:
    """One drawable geom or site.

    Attributes:
        name: a unique scene-node name, e.g. ``"geom/obstacle0"`` or ``"site/goal"``.
        kind: one of :data:`SHAPE_KINDS`' values.
        size: (3,) MuJoCo's size (half extents for a box, radius and half length for a
            capsule or cylinder, the half sizes of a plane, 0 meaning infinite).
        rgba: (4,) colour in [0, 1] (the material's where the geom has one).
        source: ``"geom"`` or ``"site"``; index: its id in the model.
        static: it belongs to the world body (its pose changes only with the model).
        vertices, faces: (V, 3) and (F, 3) for a mesh, in the geom's frame; else None.
    """

    name: str
    kind: str
    size: np.ndarray
    rgba: np.ndarray
    source: str
    index: int
    static: bool
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None


def _name(model: mujoco.MjModel, obj: mujoco.mjtObj, index: int, prefix: str) -> str:
    return f"{prefix}/{mujoco.mj_id2name(model, obj, index) or index}"


def scene_shapes(model: mujoco.MjModel, groups: Sequence[int] = VISIBLE_GROUPS) -> list[Shape]:
    """The geoms and sites of ``model`` in ``groups`` that are not fully transparent, with
    types a viewer can draw (:data:`SHAPE_KINDS`)."""
    shapes: list[Shape] = []
    wanted = set(int(g) for g in groups)
    for i in range(model.ngeom):
        kind = SHAPE_KINDS.get(int(model.geom_type[i]))
        matid = int(model.geom_matid[i])
        rgba = np.array(model.mat_rgba[matid] if matid >= 0 else model.geom_rgba[i], float)
        if kind is None or int(model.geom_group[i]) not in wanted or rgba[3] <= 0:
            continue
        vertices = faces = None
        if kind == "mesh":
            mesh = int(model.geom_dataid[i])
            v0, nv = int(model.mesh_vertadr[mesh]), int(model.mesh_vertnum[mesh])
            f0, nf = int(model.mesh_faceadr[mesh]), int(model.mesh_facenum[mesh])
            vertices = np.array(model.mesh_vert[v0:v0 + nv], dtype=np.float32)
            faces = np.array(model.mesh_face[f0:f0 + nf], dtype=np.uint32)
        shapes.append(Shape(_name(model, mujoco.mjtObj.mjOBJ_GEOM, i, "geom"), kind,
                            np.array(model.geom_size[i], float), rgba, "geom", i,
                            int(model.geom_bodyid[i]) == 0, vertices, faces))
    for i in range(model.nsite):
        kind = SHAPE_KINDS.get(int(model.site_type[i]))
        matid = int(model.site_matid[i])
        rgba = np.array(model.mat_rgba[matid] if matid >= 0 else model.site_rgba[i], float)
        if kind in (None, "mesh", "plane") or int(model.site_group[i]) not in wanted \
                or rgba[3] <= 0:
            continue
        assert kind is not None
        shapes.append(Shape(_name(model, mujoco.mjtObj.mjOBJ_SITE, i, "site"), kind,
                            np.array(model.site_size[i], float), rgba, "site", i,
                            int(model.site_bodyid[i]) == 0))
    return shapes


def geometry_signature(model: mujoco.MjModel) -> tuple[int, bytes]:
    """Changes when the shapes :func:`scene_shapes` lists change: another model, or sizes or
    colours written into it (a task's per-episode scene edits). Moved shapes (an edited
    position, a goal marker) keep their signature: :class:`PoseReader` poses them."""
    parts = (model.geom_size, model.geom_rgba, model.geom_group, model.site_size,
             model.site_rgba, model.site_group, model.mat_rgba)
    return id(model), b"".join(np.ascontiguousarray(p).tobytes() for p in parts)


class PoseReader:
    """World poses of shapes for a state, computed in an MjData of its own.

    Args:
        model: the model the shapes came from.
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.data = mujoco.MjData(model)

    def poses(self, shapes: Sequence[Shape], qpos: np.ndarray,
              mocap_pos: np.ndarray | None = None, mocap_quat: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
        """(n, 3) positions and (n, 4) quaternions (w, x, y, z) of ``shapes`` at ``qpos``
        (nq,) with the mocap bodies at ``mocap_pos`` (nmocap, 3) / ``mocap_quat``."""
        data = self.data
        data.qpos[:] = qpos
        if mocap_pos is not None and self.model.nmocap:
            data.mocap_pos[:] = mocap_pos
        if mocap_quat is not None and self.model.nmocap:
            data.mocap_quat[:] = mocap_quat
        mujoco.mj_kinematics(self.model, data)
        pos = np.zeros((len(shapes), 3))
        quat = np.zeros((len(shapes), 4))
        for j, shape in enumerate(shapes):
            if shape.source == "geom":
                pos[j], mat = data.geom_xpos[shape.index], data.geom_xmat[shape.index]
            else:
                pos[j], mat = data.site_xpos[shape.index], data.site_xmat[shape.index]
            mujoco.mju_mat2Quat(quat[j], np.ascontiguousarray(mat))
        return pos, quat

    def world_poses(self, shapes: Sequence[Shape], data: mujoco.MjData
                    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`poses` at the state of a world's ``data`` (read, never written)."""
        return self.poses(shapes, np.array(data.qpos), np.array(data.mocap_pos),
                          np.array(data.mocap_quat))
