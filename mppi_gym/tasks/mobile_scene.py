"""The mobile pushing tasks' scene: the floor, fixed box obstacles, the free object, the goal
marker and the sensors the push cost reads, written as MJCF (see
:mod:`mppi_gym.tasks.mobile_push`)."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

from mppi_gym.robots.mobile import COLLISION

ARENA = 2.5  # the floor spans [-ARENA, ARENA]^2 [m]


@dataclasses.dataclass(frozen=True)
class Obstacle:
    """A fixed box in the world body: centre (x, y) and half extents (x, y, z) [m]."""

    name: str
    pos: tuple[float, float]
    half: tuple[float, float, float]


def scene_xml(obstacles: Sequence[Obstacle], obj: str, obj_size: Sequence[float],
              obj_mass: float, obj_friction: float, obj_damping: float = 0.0) -> str:
    """MJCF of the floor, the obstacles, the free ``object`` (``"box"``: half extents;
    ``"ball"``: radius), the ``goal`` marker and the sensors (which name the robot's
    ``robot/center``: attach the robot under ``robot/`` before compiling)."""
    floor, body = COLLISION["floor"], COLLISION["body"]
    geoms = "\n".join(
        f'<geom name="{ob.name}" type="box" size="{ob.half[0]} {ob.half[1]} {ob.half[2]}" '
        f'pos="{ob.pos[0]} {ob.pos[1]} {ob.half[2]}" rgba="0.8 0.3 0.3 1" '
        f'contype="{body[0]}" conaffinity="{body[1]}"/>' for ob in obstacles)
    contacts = "\n".join(
        # found + force of the strongest contact, with any partner (robot or object).
        f'<contact name="contact_{ob.name}" geom1="{ob.name}" data="found force" '
        f'reduce="maxforce"/>' for ob in obstacles)
    r = obj_size[0]
    if obj == "box":
        z = obj_size[2]
        shape = f'type="box" size="{obj_size[0]} {obj_size[1]} {obj_size[2]}"'
        marker = f'type="box" size="{obj_size[0]} {obj_size[1]} 0.002"'
    else:
        z = r
        shape = f'type="sphere" size="{r}"'
        marker = f'type="cylinder" size="{r} 0.002"'
    return f"""
<mujoco model="mobile_push">
  <compiler angle="radian"/>
  <option timestep="0.02" integrator="implicitfast"/>
  <visual><global offwidth="640" offheight="480"/></visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.15 0.2 0.25"
             width="300" height="300"/>
    <material name="grid" texture="grid" texrepeat="10 10"/>
  </asset>
  <worldbody>
    <light pos="0 0 6" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="{ARENA} {ARENA} 0.1" material="grid"
          friction="0.5 0.005 0.0001" contype="{floor[0]}" conaffinity="{floor[1]}"/>
    {geoms}
    <body name="object" pos="0 0 {z}">
      <joint name="object" type="free" damping="{obj_damping}"/>
      <geom name="object" {shape} mass="{obj_mass}" friction="{obj_friction} 0.005 0.0001"
            rgba="0.2 0.5 0.8 1" contype="{body[0]}" conaffinity="{body[1]}"/>
      <geom name="object_mark" type="box" size="0.01 {0.3 * r} {0.3 * r}" pos="{r} 0 0"
            rgba="0.9 0.9 0.2 1" contype="0" conaffinity="0" mass="0"/>
    </body>
    <body name="goal" mocap="true" pos="0 0 0">
      <geom name="goal" {marker} rgba="0.2 0.9 0.2 0.35" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <sensor>
    <framepos name="robot_pos" objtype="site" objname="robot/center"/>
    <framepos name="object_pos" objtype="xbody" objname="object"/>
    <framexaxis name="object_xaxis" objtype="xbody" objname="object"/>
    {contacts}
  </sensor>
</mujoco>"""
