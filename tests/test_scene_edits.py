"""A world geom moved by a scene edit is touched and reported: in the world and on every engine.

MuJoCo's midphase prunes geom pairs with bounding-volume trees built when the model compiled;
a geom moved afterwards is not in them, so without the library's own handling (apply_edits
turns the midphase off) the robot would drive through the moved obstacle, unseen.
"""

from __future__ import annotations

import importlib.util

import mujoco
import numpy as np
import pytest

from mppi_gym.engines import State, make_engine
from mppi_gym.engines.base import apply_edits, primitive_geom_edits
from mppi_gym.settings import MujocoSettings, WarpSettings

# Obstacles parked far away in the world body; no <flag midphase="disable"/> here.
XML = """
<mujoco>
  <option timestep="0.02" integrator="implicitfast"/>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1" contype="0" conaffinity="0"/>
    <geom name="post0" type="sphere" size="0.2" pos="20 0 0.15"/>
    <geom name="post1" type="sphere" size="0.2" pos="21 0 0.15"/>
    <geom name="post2" type="sphere" size="0.2" pos="22 0 0.15"/>
    <body name="robot" pos="0 0 0.15">
      <joint name="x" type="slide" axis="1 0 0"/>
      <geom name="robot" type="sphere" size="0.15" mass="1"/>
    </body>
  </worldbody>
  <actuator><velocity name="vx" joint="x" kv="20" ctrlrange="-1 1"/></actuator>
  <sensor><contact name="post0_contact" geom1="post0" data="found force" reduce="maxforce"
                   num="1"/></sensor>
</mujoco>
"""
K, T = 4, 20


def move_post(model: mujoco.MjModel) -> dict:
    """post0 onto the robot's way, 0.6 m ahead."""
    return primitive_geom_edits(model, ["post0"], [[0.6, 0.0, 0.15]], [[0.2, 0.0, 0.0]])


def test_the_world_sees_a_moved_obstacle():
    model = mujoco.MjModel.from_xml_string(XML)
    data = mujoco.MjData(model)
    data.qpos[0] = 0.3  # overlapping the moved post
    # The MuJoCo behaviour this guards against: an edit alone is not seen.
    for field, (index, values) in move_post(model).items():
        getattr(model, field)[index] = values
    mujoco.mj_forward(model, data)
    assert data.ncon == 0
    apply_edits(model, move_post(model))
    assert model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_MIDPHASE
    mujoco.mj_forward(model, data)
    assert data.ncon == 1 and data.sensor("post0_contact").data[0] == 1.0


ENGINES = [("mujoco", MujocoSettings(nthread=1))]
if importlib.util.find_spec("mujoco_warp") is not None:
    ENGINES.append(("warp", WarpSettings(device="cpu")))
ENGINES.append(("mjx", None))


@pytest.mark.parametrize(("engine_name", "settings"), ENGINES, ids=[e for e, _ in ENGINES])
def test_every_engine_sees_a_moved_obstacle(engine_name, settings):
    model = mujoco.MjModel.from_xml_string(XML)
    engine = make_engine(engine_name, [model], K, T, 1, settings)
    try:
        engine.set_fields(move_post(engine.model))
        controls = np.ones((K, T, 1))  # full speed ahead, into the post
        traj = engine.rollout(State(np.zeros(1), np.zeros(1)), controls)
        found = np.asarray(traj.sensor("post0_contact"))[..., 0]
        assert np.all(found.max(axis=1) == 1.0), "every world must touch the moved post"
        # Stopped by it: the robot's centre never passes the post's surface.
        assert np.asarray(traj.qpos).max() < 0.6 - 0.2 - 0.15 + 0.05
    finally:
        engine.close()
