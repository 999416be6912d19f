"""DiffDrivePushBox: a differential-drive robot pushes the OmniPushBox box past its obstacles.

## Description
The paper's "Differential drive non-prehensile pushing" (section IV-C): the box task of
:mod:`mppi_gym.tasks.omni_push_box` (scene, start poses "A" and "B", success) with the robot of
:func:`~mppi_gym.robots.mobile.diff_drive_spec`: ctrl (v, omega) drives two wheels that move the
robot only through their friction on the floor (casters free), so the robot cannot move
sideways because its wheels grip. Box mass and friction +-30 %, size sigma 5 mm.

## Observation (33,)
qpos (16: box 7 + chassis free joint 7 + wheels 2), qvel (14: 6 + 6 + 2), goal (3: x, y, yaw).

## Action (2,)
Forward speed v in [-1, 1] m/s and turn rate omega in [-2, 2] rad/s; dt = 0.04 s (the world:
two 0.02 s physics steps).

## Cost (:class:`DiffDriveWeights`)
The mobile push cost of :mod:`mppi_gym.tasks.mobile_push` with the paper's weights w_Or = 3,
w_a = 0.6, w_c = 100 (per N of obstacle contact force) but w_t = 1 and w_Op = 5 (the paper:
0.1 and 2), the box's clearance term (w_cl = 5 within 0.1 m) and the approach zone (0.3 m), as
OmniPushBox has them. MPPI: K = 400, T = 36 control steps (1.44 s; the paper: 12, 0.48 s) of
one 0.04 s physics step each in the planner's copies (``PlannerSettings(substeps=1)``), so a
plan costs 1.5 times the paper's physics steps: backing off and coming round to push again
takes a differential drive longer than the paper's horizon sees. The runs behind these
choices: benchmarks/NOTES.md, "Task tuning history".

## Reward for RL
The mobile push reward of :mod:`mppi_gym.tasks.mobile_push` (``reward="shaped"``); RL feature
map ``mobile_push``.

## Success
As OmniPushBox's: the box within 0.05 m and 0.17 rad (modulo a quarter turn) of the goal
without either obstacle ever touched (750 control steps at most).

## Options (``gym.make(id, ...)``, :class:`~mppi_gym.tasks.mobile_push.MobilePushTask`)
``start`` ("A" or "B"; default "A"), ``goal`` ((x, y, yaw); default (1.2, 0, 0)); ``weights``,
``mppi``, ``randomization``, ``planner``.

## Version history
- v0: the paper's task in MuJoCo, with OmniPushBox's clearance term and approach zone, T = 36
  on a coarser planner copy and w_t, w_Op re-tuned.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

from mppi_gym.robots.mobile import DIFF_DRIVE, diff_drive_spec
from mppi_gym.settings import MPPIConfig, PlannerSettings
from mppi_gym.tasks.mobile_push import MobilePushTask, MobilePushWeights, place_free
from mppi_gym.tasks.omni_push_box import GOAL, OBSTACLES, STARTS


@dataclasses.dataclass(frozen=True)
class DiffDriveWeights(MobilePushWeights):
    """The paper's weights for the differential-drive push (figure non_prehensile_boxer) with
    three changed, each for a kind of episode that failed without it (the runs:
    benchmarks/NOTES.md, "Task tuning history"):

    - w_t = 1 (paper 0.1): a robot stopped behind the box in the gap comes on to it, as the
      omnidirectional box needed the same change.
    - w_Op = 5 (paper 2): a box aligned just short of the goal is pushed the last centimetres,
      as OmniPushBox needed for the same stall.
    - w_cl = 5 (new, as OmniPushBox's): the box is not pinned against an obstacle.
    """

    robot_to_object: float = 1.0
    object_to_goal: float = 5.0
    object_yaw: float = 3.0
    push_align: float = 0.6
    collision: float = 100.0
    clearance: float = 5.0


class DiffDrivePushBoxTask(MobilePushTask):
    """DiffDrivePushBox's scene, cost, randomization, MPPI defaults and metrics."""

    Weights: ClassVar[type] = DiffDriveWeights
    obstacles = OBSTACLES
    starts: ClassVar = STARTS
    default_goal = GOAL
    robot = staticmethod(diff_drive_spec)
    robot_radius = math.hypot(DIFF_DRIVE.half_length, DIFF_DRIVE.half_width)
    default_mppi = MPPIConfig(
        num_samples=400, horizon=36, sigma=(0.6, 1.0), gamma=1.0, beta=1.0, eta_min=5.0,
        eta_max=10.0, noise="halton", knots=6, num_variants=8,
    )
    default_planner = PlannerSettings(substeps=1)
    approach_radius = 0.3
    place_robot = staticmethod(place_free)
