"""The scene of MobilePickPlace (:mod:`.mobile_pick_place`): the floor, the two tables with the
robot's invisible guards, the cube and the goal marker, as MJCF, and the goals a cube can be put
at (:func:`check_goal`). The robot is attached by the task."""

from __future__ import annotations

from typing import Any

import numpy as np

from mppi_gym.robots.mobile import COLLISION

ARENA = 3.0  # the floor spans [-ARENA, ARENA]^2 [m]
TABLE_HEIGHT = 0.4  # [m]
CUBE_HALF, CUBE_MASS, CUBE_FRICTION = 0.025, 0.15, 0.8  # [m], [kg], sliding friction
# Tables: name -> (centre x, y), half extents x, y [m].
TABLES: dict[str, tuple[tuple[float, float], tuple[float, float]]] = {
    "table0": ((1.0, 0.0), (0.25, 0.35)),
    "table1": ((0.0, 1.25), (0.35, 0.25)),
}
CUBE_START = (0.85, 0.0)
GOAL = (0.0, 1.1, TABLE_HEIGHT + CUBE_HALF)
# How far over a table from its edge the hand reaches [m] (the arm's 0.855 m less the base's
# half length and a margin), and how far off a rest height a goal may be [m].
TABLE_REACH, GOAL_Z_TOL = 0.45, 0.01
# Collision bits (contype, conaffinity): the cube meets the floor, the robot's arm and base and
# the visible tables; the tables' invisible guards meet the robot only (see mobile_pick_place).
CUBE_BITS, TABLE_BITS, GUARD_BITS = (8, 7), (0, 8), (0, 6)
HAND_GEOMS = ("panda/gripper/left_pad", "panda/gripper/right_pad",
              "panda/gripper/left_finger", "panda/gripper/right_finger",
              "panda/gripper/hand_base", "panda/gripper/hand_top")


def scene_xml() -> str:
    """MJCF of the floor, the tables (a visible one for the cube, an invisible guard for the
    robot), the ``cube``, the ``goal`` marker and the sensors (of the robot under ``robot/``)."""
    floor = COLLISION["floor"]
    h = TABLE_HEIGHT / 2
    tables, guards = [], []
    for name, ((x, y), (hx, hy)) in TABLES.items():
        tables.append(
            f'<geom name="{name}" type="box" size="{hx} {hy} {h}" pos="{x} {y} {h}" '
            f'rgba="0.6 0.45 0.3 1" contype="{TABLE_BITS[0]}" conaffinity="{TABLE_BITS[1]}"/>'
            f'<geom name="{name}_guard" type="box" size="{hx} {hy} {h}" pos="{x} {y} {h}" '
            f'rgba="0 0 0 0" group="3" contype="{GUARD_BITS[0]}" '
            f'conaffinity="{GUARD_BITS[1]}"/>')
        guards.append(f'<contact name="contact_{name}" geom1="{name}_guard" data="found force" '
                      f'reduce="maxforce"/>')
    c = CUBE_HALF
    return f"""
<mujoco model="mobile_pick_place">
  <compiler angle="radian"/>
  <option timestep="0.02" integrator="implicitfast" impratio="10" cone="elliptic"/>
  <visual><global offwidth="640" offheight="480"/></visual>
  <asset><texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.15 0.2 0.25"
    width="300" height="300"/><material name="grid" texture="grid" texrepeat="12 12"/></asset>
  <worldbody>
    <light pos="0 0 6" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="{ARENA} {ARENA} 0.1" material="grid"
          friction="0.8 0.005 0.0001" contype="{floor[0]}" conaffinity="{floor[1]}"/>
    {"".join(tables)}
    <body name="cube" pos="{CUBE_START[0]} {CUBE_START[1]} {TABLE_HEIGHT + c}">
      <joint name="cube" type="free"/>
      <geom name="cube" type="box" size="{c} {c} {c}" mass="{CUBE_MASS}"
            friction="{CUBE_FRICTION} 0.005 0.0001" rgba="0.85 0.2 0.2 1"
            contype="{CUBE_BITS[0]}" conaffinity="{CUBE_BITS[1]}"/>
    </body>
    <body name="goal" mocap="true" pos="{GOAL[0]} {GOAL[1]} {GOAL[2]}">
      <geom name="goal" type="box" size="{c} {c} {c}" rgba="0.2 0.9 0.2 0.3"
            contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <sensor>
    <framepos name="ee_pos" objtype="site" objname="robot/panda/ee"/>
    <framexaxis name="ee_xaxis" objtype="site" objname="robot/panda/ee"/>
    <framezaxis name="ee_zaxis" objtype="site" objname="robot/panda/ee"/>
    <framepos name="object_pos" objtype="xbody" objname="cube"/>
    <framexaxis name="object_xaxis" objtype="xbody" objname="cube"/>
    <tendonpos name="gripper_width" tendon="robot/panda/gripper/width"/>
    {"".join(guards)}
  </sensor>
</mujoco>"""


def check_goal(goal: Any) -> np.ndarray:
    """``goal`` as a (3,) array [x, y, z]; a ValueError says why a cube cannot rest there or the
    robot cannot reach it."""
    try:
        arr = np.asarray(goal, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"goal must be [x, y, z] numbers, got {goal!r}") from None
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"goal must be 3 finite numbers [x, y, z], got {goal!r}")
    x, y, z = arr
    limit = ARENA - 0.6  # room for the base beside the goal
    if max(abs(x), abs(y)) > limit:
        raise ValueError(f"goal {arr.tolist()} is unreachable: it must lie within |x|, |y| <= "
                         f"{limit:.2f} m (the floor spans +-{ARENA} m, the base needs room)")
    for name, ((cx, cy), (hx, hy)) in TABLES.items():
        gap_x, gap_y = abs(x - cx) - hx, abs(y - cy) - hy
        over = gap_x < -CUBE_HALF and gap_y < -CUBE_HALF  # the whole cube over the top
        if over:
            if abs(z - (TABLE_HEIGHT + CUBE_HALF)) > GOAL_Z_TOL:
                raise ValueError(
                    f"goal {arr.tolist()} is over {name}, whose top is at {TABLE_HEIGHT} m: a "
                    f"cube rests there at z = {TABLE_HEIGHT + CUBE_HALF} (a goal in the air or "
                    "inside the table cannot be released at rest)")
            if min(-gap_x, -gap_y) > TABLE_REACH:
                raise ValueError(f"goal {arr.tolist()} is unreachable: {-max(gap_x, gap_y):.2f}"
                                 f" m from the edge of {name}, beyond the arm's {TABLE_REACH} m")
            return arr
        if gap_x < CUBE_HALF and gap_y < CUBE_HALF:
            raise ValueError(f"goal {arr.tolist()} is unreachable: a cube there would overlap "
                             f"the edge of {name} (centre {[cx, cy]}, half extents {[hx, hy]})")
    if abs(z - CUBE_HALF) > GOAL_Z_TOL:
        raise ValueError(f"goal {arr.tolist()} is off every table: a cube rests on the floor at "
                         f"z = {CUBE_HALF} (a goal in the air cannot be released at rest)")
    return arr
