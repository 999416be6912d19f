"""OmniPushSphere: an omnidirectional base rolls a ball to a goal between two walls.

## Description
The paper's "Omnidirectional push of a sphere" (section IV-C): OmniPushBox's robot and cost
with a ball for the box (24 cm across, 1 kg, rolling resistance as damping on its free joint),
rolled to the goal (1.2, 0) between two walls (0.6 m long, at y = +-0.45). The ball has mass
and friction +-30 % and size sigma 5 mm in every rollout and in the world. Start poses
(``start=``) "A" and "B".

## Observation (22,)
qpos (10: ball free joint 7 + robot x, y, yaw), qvel (9: 6 + 3), goal (3: x, y, yaw; the yaw
is unused).

## Action (3,)
As OmniPushBox's: (vx, vy) in [-1, 1] m/s in the world frame, wz in [-1.5, 1.5] rad/s;
dt = 0.04 s.

## Cost (:class:`SphereWeights`, the paper's for the ball)
The mobile push cost of :mod:`mppi_gym.tasks.mobile_push` with w_t = 0.2, w_Op = 0.1, w_Or = 0,
w_a = 0.1, w_c = 0.001 (touching the walls is allowed, the ball may roll along them); no
clearance or goal term. MPPI: K = 300, T = 8.

## Reward for RL
The mobile push reward of :mod:`mppi_gym.tasks.mobile_push` (``reward="shaped"``) without its
contact and yaw terms (the walls may be touched; a ball has no yaw); RL feature map
``mobile_push``.

## Success
The ball at rest (slower than 0.05 m/s) between the walls: its centre within the walls' length
(x within 0.3 m of the goal) and far enough from both that the whole ball lies between them
(|y - y_goal| <= 0.30 - 0.12 m). The cost still pulls the ball to the goal point; success is
"at the goal between the walls", not a radius (for the default goal; a goal given elsewhere
keeps a rectangle of that size around it). Success ends the episode (400 control steps at
most).

## Options (``gym.make(id, ...)``, :class:`~mppi_gym.tasks.mobile_push.MobilePushTask`)
``start`` ("A" or "B"; default "A"), ``goal`` ((x, y, yaw); default (1.2, 0, 0)); ``weights``,
``mppi``, ``randomization``, ``planner``.

## Version history
- v0: the paper's task in MuJoCo, success between the walls.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar

from mppi_gym.robots.mobile import OMNI_BASE, omni_base_spec
from mppi_gym.settings import MPPIConfig
from mppi_gym.tasks.mobile_push import (
    MOBILE_PUSH_REWARD,
    MobilePushTask,
    MobilePushWeights,
    Obstacle,
    Pose,
    place_planar,
)

WALLS = (Obstacle("wall0", (1.2, 0.45), (0.3, 0.15, 0.2)),
         Obstacle("wall1", (1.2, -0.45), (0.3, 0.15, 0.2)))
GOAL: Pose = (1.2, 0.0, 0.0)
BALL_RADIUS = 0.12  # [m]
STARTS: dict[str, tuple[Pose, Pose]] = {
    "A": ((-1.2, 0.6, 0.0), (-0.4, 0.4, 0.0)),
    "B": ((-0.6, -1.4, 0.0), (0.2, -0.9, 0.0)),
}


@dataclasses.dataclass(frozen=True)
class SphereWeights(MobilePushWeights):
    """The paper's weights for the ball (figure non_prehensile_heijn_sphere)."""

    robot_to_object: float = 0.2
    object_to_goal: float = 0.1
    object_yaw: float = 0.0
    push_align: float = 0.1
    collision: float = 0.001


class OmniPushSphereTask(MobilePushTask):
    """OmniPushSphere's scene, cost, randomization, MPPI defaults and metrics (see the module)."""

    Weights: ClassVar[type] = SphereWeights
    obstacles = WALLS
    starts: ClassVar = STARTS
    default_goal = GOAL
    obj = "ball"
    obj_size = (BALL_RADIUS,)
    obj_mass = 1.0
    obj_damping = 0.5
    symmetry = 0
    # (x, y) half extents: the walls' length, the gap between them less the ball.
    goal_region = (WALLS[0].half[0], WALLS[0].pos[1] - WALLS[0].half[1] - GOAL[1] - BALL_RADIUS)
    yaw_tol = None
    max_speed = 0.05
    no_contact = False
    robot = staticmethod(omni_base_spec)
    robot_radius = math.hypot(OMNI_BASE.half_length, OMNI_BASE.half_width)
    default_mppi = MPPIConfig(
        num_samples=300, horizon=8, sigma=(0.6, 0.6, 0.6), gamma=1.0, beta=1.0, eta_min=5.0,
        eta_max=10.0, noise="halton", knots=3, num_variants=8,
    )
    place_robot = staticmethod(place_planar)
    default_reward_weights: ClassVar[Any] = dataclasses.replace(MOBILE_PUSH_REWARD, yaw=0.0,
                                                                contact=0.0)
