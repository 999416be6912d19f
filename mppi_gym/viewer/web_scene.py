"""The 3D part of the web viewer: the world's shapes and a plan's traces as viser scene nodes.

Node names: ``/world/geom/NAME`` and ``/world/site/NAME`` (one per :class:`Shape`),
``/plan/rollouts`` (all K traces in one line-segments node: K T segments, one draw call),
``/plan/mean`` (the weighted mean, orange) and ``/plan/best`` (the cheapest rollout, magenta).
"""

from __future__ import annotations

import threading
from typing import Any

import mujoco
import numpy as np

from mppi_gym.viewer.scene import PoseReader, Shape, geometry_signature, scene_shapes
from mppi_gym.viewer.traces import PlanTraces, path_segments

__all__ = ["BEST_COLOR", "MEAN_COLOR", "SceneDrawer"]

MEAN_COLOR = (255, 140, 0)
BEST_COLOR = (230, 0, 200)


def _rgb(rgba: np.ndarray) -> tuple[int, int, int]:
    r, g, b = (round(255 * float(c)) for c in np.clip(rgba[:3], 0, 1))
    return r, g, b


def add_shape(scene: Any, name: str, shape: Shape) -> Any:
    """One viser node for ``shape`` (its pose is set afterwards)."""
    color = _rgb(shape.rgba)
    opacity = float(shape.rgba[3]) if shape.rgba[3] < 1 else None
    size = shape.size
    if shape.kind == "box":
        return scene.add_box(name, color=color, dimensions=tuple(2 * size), opacity=opacity)
    if shape.kind == "sphere":
        return scene.add_icosphere(name, radius=float(size[0]), color=color, opacity=opacity)
    if shape.kind == "ellipsoid":
        return scene.add_icosphere(name, radius=1.0, color=color, opacity=opacity,
                                   scale=(float(size[0]), float(size[1]), float(size[2])))
    if shape.kind == "cylinder":
        return scene.add_cylinder(name, radius=float(size[0]), height=float(2 * size[1]),
                                  color=color, opacity=opacity, radial_segments=32)
    if shape.kind == "capsule":
        import trimesh  # a dependency of viser

        mesh = trimesh.creation.capsule(height=float(2 * size[1]), radius=float(size[0]),
                                        count=[12, 12])
        return scene.add_mesh_simple(name, np.asarray(mesh.vertices, np.float32),
                                     np.asarray(mesh.faces, np.uint32), color=color,
                                     opacity=opacity)
    if shape.kind == "plane":
        width = float(2 * size[0]) if size[0] > 0 else 20.0
        height = float(2 * size[1]) if size[1] > 0 else 20.0
        return scene.add_grid(name, width=width, height=height, plane="xy",
                              plane_color=color, plane_opacity=0.6)
    assert shape.kind == "mesh" and shape.vertices is not None and shape.faces is not None
    return scene.add_mesh_simple(name, shape.vertices, shape.faces, color=color,
                                 opacity=opacity)


class SceneDrawer:
    """Keeps a viser scene in step with a MuJoCo world and the newest plan.

    Args:
        server: a ``viser.ViserServer``.
    """

    def __init__(self, server: Any) -> None:
        self.server = server
        self.shapes: list[Shape] = []
        self.nodes: list[Any] = []
        self._signature: tuple[int, bytes] | None = None
        self._reader: PoseReader | None = None
        self._sent: tuple[np.ndarray, np.ndarray] | None = None
        self._plan_nodes: dict[str, Any] = {}
        self._lock = threading.Lock()  # the world and the planner draw from their threads
        self.world_updates = 0
        self.plan_updates = 0

    def show_world(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Draw the world at ``data``'s state; the shapes are rebuilt when the model or its
        geometry changed (a new episode's scene)."""
        signature = geometry_signature(model)
        with self._lock:
            if signature != self._signature:
                self._rebuild(model)
                self._signature = signature
            assert self._reader is not None
            pos, quat = self._reader.world_poses(self.shapes, data)
            sent = self._sent
            with self.server.atomic():
                for j, node in enumerate(self.nodes):
                    if sent is not None and np.allclose(pos[j], sent[0][j], atol=1e-6) \
                            and np.allclose(quat[j], sent[1][j], atol=1e-6):
                        continue
                    node.position = pos[j]
                    node.wxyz = quat[j]
            self._sent = (pos, quat)
            self.world_updates += 1

    def _rebuild(self, model: mujoco.MjModel) -> None:
        for node in self.nodes:
            node.remove()
        self.shapes = scene_shapes(model)
        self.nodes = [add_shape(self.server.scene, f"/world/{s.name}", s) for s in self.shapes]
        self._reader = PoseReader(model)
        self._sent = None

    def show_plan(self, traces: PlanTraces) -> None:
        """Draw a plan's K traces, its weighted mean and its best rollout."""
        with self._lock, self.server.atomic():
            self._lines("rollouts", traces.segments(), traces.segment_colors(), 1.5)
            for name, path, color in (
                    ("mean", traces.mean, MEAN_COLOR),
                    ("best", None if traces.best is None else traces.points[traces.best],
                     BEST_COLOR)):
                if path is None:
                    node = self._plan_nodes.get(name)
                    if node is not None:
                        node.visible = False
                    continue
                segments = path_segments(path)
                self._lines(name, segments, np.broadcast_to(
                    np.asarray(color, np.uint8), segments.shape).copy(), 4.0)
            self.plan_updates += 1

    def _lines(self, name: str, segments: np.ndarray, colors: np.ndarray,
               thickness: float) -> None:
        node = self._plan_nodes.get(name)
        points = segments.astype(np.float32)
        if node is not None and node.points.shape == points.shape:
            node.points = points
            node.colors = colors
            node.visible = True
            return
        if node is not None:
            node.remove()
        self._plan_nodes[name] = self.server.scene.add_line_segments(
            f"/plan/{name}", points, colors, thickness=thickness, thickness_units="screen")

    def plan_node(self, name: str) -> Any:
        """The viser handle of ``/plan/NAME`` (rollouts, mean, best), or None before the
        first plan."""
        return self._plan_nodes.get(name)
