"""PandaPushObjects: the Panda's stick pushes one of five objects (A-E) to one of three poses.

## Description
The paper's experiment 5 (after Cong et al. 2020): PandaPush's robot and cost with one of five
objects, all 5 cm tall (``object=`` "A".."E"):

=====  ===========================================  ==========  ========
name   shape                                        mass [kg]   symmetry
=====  ===========================================  ==========  ========
A      square box 10 x 10 cm                        0.5         4
B      rectangular box 16 x 8 cm                    0.6         2
C      round: 12-sided prism, 11 cm across          0.4         round
D      triangular prism, 12 cm sides                0.35        3
E      T shape: 14 x 4 cm bar on a 4 x 8 cm stem    0.4         1
=====  ===========================================  ==========  ========

Object mass and friction +-30 %, table friction +-90 %, object size with 2 mm Gaussian noise,
in every rollout and in the world. The goal poses (x, y, yaw in the robot's base frame): 0:
(0.45, 0.15, 0), 1: (0.55, 0.10, 45 deg), 2: (0.38, 0.12, -45 deg).

## Observation (30,)
As PandaPush's: qpos (14: object free joint 7 + arm 7), qvel (13: 6 + 7), goal (3: x, y, yaw).

## Action (7,)
As PandaPush's: joint-velocity commands of the 7 arm joints [rad/s]; dt = 0.04 s.

## Cost (:class:`PushObjectsWeights`)
PandaPush's push cost with the yaw error taken modulo the object's symmetry, and PandaPush's
weights but w_Or 6 (3x heavier: the long B bar is turned on rotated goals too);
``weights=PaperPushObjectsWeights()`` gives the paper's re-tuned set. MPPI: K = 256, T = 12
(the T shape's 45 deg turn needs the longer look-ahead). No shaped reward for RL and no
feature map: ``reward="cost"`` only.

## Success
The object settled (slower than 0.02 m/s) within ``position_tolerance`` (0.05 m) and
``yaw_tolerance`` (0.17 rad) of the goal pose, the yaw error modulo the object's symmetry (a
square looks the same every 90 deg); success ends the episode (200 control steps at most).

## Options (``gym.make(id, ...)``, :class:`PandaPushObjectsTask`)
``object`` ("A".."E"; default "A"), ``goal`` (0, 1, 2, or None: drawn from the three by the
episode's seed), ``position_tolerance``, ``yaw_tolerance`` (PandaPush's ``goal_pose`` and
``success_cost`` are accepted, and replaced by these); ``weights``, ``mppi``, ``randomization``,
``planner``.

## Version history
- v0: the paper's experiment in MuJoCo.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mppi_gym.engines.base import Trajectory
from mppi_gym.randomization import Randomization
from mppi_gym.robots import attach_robot, panda_spec
from mppi_gym.settings import MjxSettings, WarpSettings
from mppi_gym.tasks.base import asset_path
from mppi_gym.tasks.checks import positive
from mppi_gym.tasks.panda_push import OBJECT_START, PandaPushTask, PushWeights

HALF_HEIGHT = 0.025  # every object is 5 cm tall, like PandaPush's block
GOALS: tuple[tuple[float, float, float], ...] = (
    (0.45, 0.15, 0.0),
    (0.55, 0.10, np.pi / 4),
    (0.38, 0.12, -np.pi / 4),
)


@dataclasses.dataclass(frozen=True)
class PushObject:
    """An object to push: its geoms (type, size, pos) or a prism mesh, mass and yaw symmetry.

    ``symmetry`` n means the object looks the same after a 2 pi / n turn; 0 means round.
    """

    description: str
    mass: float
    symmetry: int
    boxes: tuple[tuple[tuple[float, float], tuple[float, float]], ...] = ()  # (half xy), (pos xy)
    prism_sides: int = 0
    prism_radius: float = 0.0


OBJECTS: dict[str, PushObject] = {
    "A": PushObject("square box 10 x 10 cm", 0.5, 4, boxes=(((0.05, 0.05), (0.0, 0.0)),)),
    "B": PushObject("rectangular box 16 x 8 cm", 0.6, 2, boxes=(((0.08, 0.04), (0.0, 0.0)),)),
    "C": PushObject("12-sided prism, 11 cm across", 0.4, 0, prism_sides=12, prism_radius=0.055),
    "D": PushObject("triangular prism, 12 cm sides", 0.35, 3, prism_sides=3,
                    prism_radius=0.12 / np.sqrt(3)),
    # The bar's centre sits 2 cm ahead of the body origin so the T's centroid is near it.
    "E": PushObject("T shape: 14 x 4 cm bar on a 4 x 8 cm stem", 0.4, 1,
                    boxes=(((0.02, 0.07), (0.03, 0.0)), ((0.04, 0.02), (-0.03, 0.0)))),
}


def add_object(spec: mujoco.MjSpec, obj: PushObject, pos: tuple[float, float]) -> None:
    """Add ``obj`` as the free body ``object`` (geoms ``object``, ``object1``..) to ``spec``."""
    body = spec.worldbody.add_body(name="object", pos=[pos[0], pos[1], HALF_HEIGHT])
    body.add_freejoint(name="object")
    rgba = [0.2, 0.5, 0.8, 1.0]
    common = dict(friction=[0.5, 0.005, 0.0001], contype=1, conaffinity=1, rgba=rgba)
    if obj.boxes:
        volumes = [4 * hx * hy * HALF_HEIGHT * 2 for (hx, hy), _ in obj.boxes]
        for i, ((hx, hy), (x, y)) in enumerate(obj.boxes):
            body.add_geom(name="object" if i == 0 else f"object{i}",
                          type=mujoco.mjtGeom.mjGEOM_BOX, size=[hx, hy, HALF_HEIGHT],
                          pos=[x, y, 0.0], mass=obj.mass * volumes[i] / sum(volumes), **common)
    else:
        angles = 2 * np.pi * np.arange(obj.prism_sides) / obj.prism_sides
        ring = np.column_stack([obj.prism_radius * np.cos(angles),
                                obj.prism_radius * np.sin(angles)])
        vertices = np.concatenate([np.column_stack([ring, np.full(len(ring), z)])
                                   for z in (-HALF_HEIGHT, HALF_HEIGHT)])
        spec.add_mesh(name="object_prism", uservert=vertices.ravel().tolist())
        body.add_geom(name="object", type=mujoco.mjtGeom.mjGEOM_MESH, meshname="object_prism",
                      mass=obj.mass, **common)
    # A marker on the +x face, so the object's yaw is visible.
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.008, 0, 0],
                  pos=[0.03, 0.0, HALF_HEIGHT], rgba=[0.9, 0.9, 0.2, 1.0], contype=0,
                  conaffinity=0, mass=0.0)


def symmetric_yaw_error(error: Any, symmetry: int) -> Any:
    """Yaw error (rad) modulo the object's symmetry: wrapped to [-pi/n, pi/n); 0 when round."""
    if symmetry == 0:
        return 0.0 * error
    period = 2 * np.pi / symmetry
    return (error + period / 2) % period - period / 2


@dataclasses.dataclass(frozen=True)
class PaperPushObjectsWeights(PushWeights):
    """The paper's re-tuned weights for the five objects (footnote of section IV-C)."""

    robot_to_object: float = 5.0  # w_t
    object_to_goal: float = 25.0  # w_Op
    object_yaw: float = 21.0  # w_Or
    ee_height: float = 30.0  # w_eeh
    ee_tilt: float = 0.3  # w_eer
    push_align: float = 45.0  # w_a


@dataclasses.dataclass(frozen=True)
class PushObjectsWeights(PushWeights):
    """The default: PandaPush's weights (the paper's experiment 4) with a 3x heavier yaw term.

    In this MuJoCo scene the paper's re-tuned set (:class:`PaperPushObjectsWeights`) rarely
    pushed object A home; PandaPush's own weights push every object into place but leave the
    long B bar turned on rotated goals, which the heavier yaw term corrects
    (benchmarks/NOTES.md).
    """

    object_yaw: float = 6.0


class PandaPushObjectsTask(PandaPushTask):
    """PandaPush with object A-E: the push cost with symmetric yaw error, per-object
    randomization, success within a position and yaw tolerance.

    Weights default to :class:`PushObjectsWeights`; ``weights=PaperPushObjectsWeights()`` gives
    the paper's re-tuned set, any :class:`PushWeights` is accepted.

    Args:
        object: "A".."E" (see the module docstring).
        goal: 0, 1 or 2; None draws it from the episode's seed.
        position_tolerance, yaw_tolerance: success thresholds [m, rad].
        **kwargs: ``weights``, ``mppi``, ``randomization``, ``planner`` (see the base class).
    """

    model_file = "panda_push_objects/scene.xml"
    # A 0.48 s horizon (T = 12) instead of PandaPush's 0.32 s: the T shape's 45 deg turn needs
    # the longer look-ahead; K = 256: with 192 the triangle and the T shape end some pushes just
    # outside the tolerance (benchmarks/NOTES.md).
    default_mppi = dataclasses.replace(PandaPushTask.default_mppi, horizon=12, num_samples=256)
    # PandaPush's solver loop, but buffers sized for every contact the model can make: the T
    # shape is two boxes, up to 16 contacts with the table alone.
    default_planner = dataclasses.replace(
        PandaPushTask.default_planner,
        warp=WarpSettings(iterations=5, graph_conditional=False), mjx=MjxSettings(iterations=5))
    # PandaPush's shaped reward reads its block's half height; these objects' differ, and
    # no RL run has tried them: cost only until one does.
    default_reward_weights: ClassVar[Any] = None
    feature_maps: ClassVar[tuple[str, ...]] = ()  # PandaPush's map reads its block alone

    def __init__(self, object: str = "A", goal: int | None = None,
                 position_tolerance: float = 0.05, yaw_tolerance: float = 0.17,
                 **kwargs: Any) -> None:
        if object not in OBJECTS:
            raise ValueError(f"object must be one of {', '.join(OBJECTS)}, got {object!r}")
        if goal is not None and goal not in range(len(GOALS)):
            raise ValueError(f"goal must be 0, 1, 2 or None, got {goal!r}")
        self.object_name = object
        self.object = OBJECTS[object]
        self.goal_index = goal
        self.position_tolerance = positive("position_tolerance", position_tolerance)
        self.yaw_tolerance = positive("yaw_tolerance", yaw_tolerance)
        kwargs.setdefault("weights", PushObjectsWeights())
        geoms = ["object"] + [f"object{i}" for i in range(1, len(self.object.boxes))]
        kwargs.setdefault("randomization", Randomization(
            body_mass={"object": 0.3},
            geom_friction={**{g: 0.3 for g in geoms}, "table": 0.9},
            geom_size={g: 0.002 for g in geoms},
        ))
        super().__init__(**kwargs)

    def spec(self) -> mujoco.MjSpec:
        scene = mujoco.MjSpec.from_file(asset_path(self.model_file))
        add_object(scene, self.object, OBJECT_START[:2])
        attach_robot(scene, panda_spec("stick", "velocity"), prefix="panda/")
        return scene

    def cost_terms(self, traj: Trajectory, controls: jax.Array,
                   goal: jax.Array) -> Mapping[str, jax.Array]:
        terms = dict(super().cost_terms(traj, controls, goal))
        xaxis = traj.sensor("object_xaxis")
        yaw = jnp.arctan2(xaxis[..., 1], xaxis[..., 0])
        error = symmetric_yaw_error(yaw - goal[2], self.object.symmetry)
        terms["object_yaw"] = self.weights.object_yaw * jnp.abs(error)
        return terms

    def draw_goal(self, rng: np.random.Generator) -> np.ndarray:
        index = self.goal_index if self.goal_index is not None else int(rng.integers(len(GOALS)))
        return np.array(GOALS[index], dtype=float)

    def yaw_error(self, yaw: float, goal: np.ndarray) -> float:
        return float(symmetric_yaw_error(yaw - goal[2], self.object.symmetry))

    def is_done(self, dx: float, dy: float, dpsi: float) -> bool:
        return bool(np.hypot(dx, dy) <= self.position_tolerance
                    and abs(dpsi) <= self.yaw_tolerance)
