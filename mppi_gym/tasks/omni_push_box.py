"""OmniPushBox: an omnidirectional base pushes a box to a goal pose between two obstacles.

## Description
The paper's omnidirectional box push (section IV-C, "Omnidirectional push of a box"): the
robot (:func:`~mppi_gym.robots.mobile.omni_base_spec`) pushes a box (30 cm cube, 2 kg) to the
goal (1.2, 0, 0) through the way between two fixed boxes (0.5 m cubes at (0.3, +-0.9)). The
box has its mass and friction drawn +-30 % and its size with 5 mm Gaussian noise in every
rollout and in the world. Start poses (``start=``): "A": box 1.8 m straight ahead of the goal,
robot behind it; "B": the box below obstacle 1, turned 0.5 rad, the robot beside it: it must be
brought round the obstacle, into the gap and turned.

## Observation (22,)
qpos (10: box free joint 7 + robot x, y, yaw), qvel (9: 6 + 3), goal (3: x, y, yaw).

## Action (3,)
Velocity commands (vx, vy, wz): vx, vy in [-1, 1] m/s in the world frame, wz in [-1.5, 1.5]
rad/s; dt = 0.04 s (two 0.02 s physics steps).

## Cost (:class:`OmniBoxWeights`)
The mobile push cost of :mod:`mppi_gym.tasks.mobile_push` with the paper's weights w_Or = 3,
w_a = 0.6, w_c = 10 (per N of obstacle contact force); w_t = 1 and w_Op = 5 (the paper: 0.2
and 2); the box's clearance term w_cl = 5 within 0.1 m (the robot's, w_clR, is 0); the goal
term w_g = 2; the approach zone r_a = 0.3 m. MPPI: K = 300, T = 20 (0.8 s; the paper: 8):
going round the box to push again takes longer than the paper's horizon sees. The runs behind
these choices: benchmarks/NOTES.md, "Task tuning history".

## Reward for RL
The mobile push reward of :mod:`mppi_gym.tasks.mobile_push` (``reward="shaped"``); RL feature
map ``mobile_push``.

## Success
The box within 0.05 m and 0.17 rad (modulo a quarter turn: a square) of the goal without
either obstacle ever touched (by the robot or the box); touching one fails the episode (500
control steps at most).

## Options (``gym.make(id, ...)``, :class:`~mppi_gym.tasks.mobile_push.MobilePushTask`)
``start`` ("A" or "B"; default "A"), ``goal`` ((x, y, yaw); default (1.2, 0, 0)); ``weights``,
``mppi``, ``randomization``, ``planner``.

## Version history
- v0: the paper's task in MuJoCo, with the clearance and goal terms and the approach zone of
  :mod:`mppi_gym.tasks.mobile_push`, T = 20 and w_t, w_Op re-tuned.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

from mppi_gym.robots.mobile import OMNI_BASE, omni_base_spec
from mppi_gym.settings import MPPIConfig
from mppi_gym.tasks.mobile_push import (
    MobilePushTask,
    MobilePushWeights,
    Obstacle,
    Pose,
    place_planar,
)

OBSTACLES = (Obstacle("obstacle0", (0.3, 0.9), (0.25, 0.25, 0.25)),
             Obstacle("obstacle1", (0.3, -0.9), (0.25, 0.25, 0.25)))
GOAL: Pose = (1.2, 0.0, 0.0)
# start -> (robot pose, box pose)
STARTS: dict[str, tuple[Pose, Pose]] = {
    "A": ((-1.3, 0.0, 0.0), (-0.6, 0.0, 0.0)),
    "B": ((-0.8, -1.2, 1.57), (-0.6, -0.3, 0.6)),
}


@dataclasses.dataclass(frozen=True)
class OmniBoxWeights(MobilePushWeights):
    """The paper's weights (figure non_prehensile_heijn_box) with four changed, each for a kind
    of episode that failed without it (the runs: benchmarks/NOTES.md, "Task tuning history"):

    - w_t = 1 (paper 0.2): a base that had lost the box beside an obstacle comes back to it.
    - w_Op = 5 (paper 2): the last centimetres to the goal outweigh the alignment term's noise.
    - w_cl = 5 (new): the box keeps off obstacle 1 while pushed through the gap; the robot's
      own term (w_clR) stays 0, as it kept robots from going round the box past an obstacle.
    - w_g = 2 (new): a box aligned just outside the position tolerance is pushed in.
    """

    robot_to_object: float = 1.0
    object_to_goal: float = 5.0
    clearance: float = 5.0
    outside_goal: float = 2.0


class OmniPushBoxTask(MobilePushTask):
    """OmniPushBox's scene, cost, randomization, MPPI defaults and metrics (see the module)."""

    Weights: ClassVar[type] = OmniBoxWeights
    obstacles = OBSTACLES
    starts: ClassVar = STARTS
    default_goal = GOAL
    robot = staticmethod(omni_base_spec)
    robot_radius = math.hypot(OMNI_BASE.half_length, OMNI_BASE.half_width)
    default_mppi = MPPIConfig(
        num_samples=300, horizon=20, sigma=(0.6, 0.6, 0.6), gamma=1.0, beta=1.0, eta_min=5.0,
        eta_max=10.0, noise="halton", knots=3, num_variants=8,
    )
    place_robot = staticmethod(place_planar)
    approach_radius = 0.3
