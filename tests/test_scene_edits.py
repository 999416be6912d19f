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
from mppi_gym.engines.model_edits import apply_edits, primitive_geom_edits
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


# ----------------------------------------------------------------------------------------------
# Every kind of edit, and the engines agree with the world about its contacts (issue 31). Each
# obstacle starts where the robot, driving along +x at y = 0, never touches it; one edit kind
# puts it in the way. A geom_size edit alone left MuJoCo C with the compiled bounding radius and
# box (the broadphase skipped the grown sphere) while MJX, which reads the size, collided it.

KINDS_XML = """
<mujoco>
  <option timestep="0.02" integrator="implicitfast"/>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1" contype="0" conaffinity="0"/>
    <geom name="moved" type="sphere" size="0.1" pos="20 0 0.15"/>
    <geom name="grown" type="sphere" size="0.01" pos="0.5 0.3 0.15"/>
    <geom name="placed" type="sphere" size="0.01" pos="21 0.3 0.15"/>
    <geom name="turned" type="box" size="0.25 0.02 0.1" pos="0.6 0.3 0.15"/>
    <body name="robot" pos="0 0 0.15">
      <joint name="x" type="slide" axis="1 0 0"/>
      <geom name="robot" type="sphere" size="0.15" mass="1"/>
    </body>
  </worldbody>
  <actuator><velocity name="vx" joint="x" kv="20" ctrlrange="-1 1"/></actuator>
  <sensor>
    <contact name="moved" geom1="moved" data="found" reduce="maxforce" num="1"/>
    <contact name="grown" geom1="grown" data="found" reduce="maxforce" num="1"/>
    <contact name="placed" geom1="placed" data="found" reduce="maxforce" num="1"/>
    <contact name="turned" geom1="turned" data="found" reduce="maxforce" num="1"/>
  </sensor>
</mujoco>
"""
KINDS_T = 30
QUARTER_TURN = [np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)]  # 90 deg about z


def kind_edits(model: mujoco.MjModel, kind: str) -> tuple[str, dict]:
    """The obstacle that ``kind`` of edit puts in the robot's way, and the raw edits (no
    bounds: apply_edits must derive what the broadphase needs)."""
    gid = {name: np.array([model.geom(name).id]) for name in ("moved", "grown", "placed",
                                                              "turned")}
    return {
        "geom_pos": ("moved", {"geom_pos": (gid["moved"], [[0.5, 0.0, 0.15]])}),
        "geom_size": ("grown", {"geom_size": (gid["grown"], [[0.25, 0.0, 0.0]])}),
        "geom_pos+geom_size": ("placed", {"geom_pos": (gid["placed"], [[0.5, 0.3, 0.15]]),
                                          "geom_size": (gid["placed"], [[0.25, 0.0, 0.0]])}),
        "geom_quat": ("turned", {"geom_quat": (gid["turned"], [QUARTER_TURN])}),
    }[kind]


EDIT_KINDS = ["geom_pos", "geom_size", "geom_pos+geom_size", "geom_quat"]


def world_run(edits: dict | None) -> tuple[np.ndarray, np.ndarray]:
    """(T,) robot x and (T, 4) contact sensors of the world (MuJoCo C, as TaskEnv steps it)
    driving at full speed for KINDS_T control steps."""
    model = mujoco.MjModel.from_xml_string(KINDS_XML)
    if edits is not None:
        apply_edits(model, edits)
    data = mujoco.MjData(model)
    data.ctrl[0] = 1.0
    xs, found = [], []
    for _ in range(KINDS_T):
        mujoco.mj_step(model, data)
        xs.append(data.qpos[0])
        found.append(data.sensordata.copy())
    return np.array(xs), np.array(found)


@pytest.fixture(scope="module", params=ENGINES, ids=[e for e, _ in ENGINES])
def kinds_engine(request):
    """One engine for every edit kind (MJX and Warp compile once); each test puts the compiled
    fields back first."""
    name, settings = request.param
    engine = make_engine(name, [mujoco.MjModel.from_xml_string(KINDS_XML)], 2, KINDS_T, 1,
                         settings)
    yield engine
    engine.close()


@pytest.mark.parametrize("kind", EDIT_KINDS)
def test_engines_agree_with_the_world_after_every_kind_of_edit(kinds_engine, kind):
    compiled = mujoco.MjModel.from_xml_string(KINDS_XML)
    obstacle, edits = kind_edits(compiled, kind)
    ids = np.arange(compiled.ngeom)
    kinds_engine.set_fields({f: (ids, getattr(compiled, f).copy()) for f in
                             ("geom_pos", "geom_quat", "geom_size", "geom_rbound", "geom_aabb")})
    kinds_engine.set_fields(edits)
    free_x, _ = world_run(None)
    world_x, world_found = world_run(edits)
    column = compiled.sensor(obstacle).adr[0]
    # The edit matters: the world touches the obstacle and is held back by it.
    assert world_found[:, column].max() == 1.0
    assert world_x[-1] < free_x[-1] - 0.1
    traj = kinds_engine.rollout(State(np.zeros(1), np.zeros(1)), np.ones((2, KINDS_T, 1)))
    found = np.asarray(traj.sensordata)[..., column]
    np.testing.assert_array_equal(found.max(axis=1), 1.0)
    np.testing.assert_allclose(np.asarray(traj.qpos)[:, :, 0],
                               np.broadcast_to(world_x, (2, KINDS_T)), atol=2e-2)


def test_apply_edits_undo_and_refusals_leave_the_model_as_compiled():
    model = mujoco.MjModel.from_xml_string(KINDS_XML)
    before = {f: getattr(model, f).copy() for f in ("geom_pos", "geom_size", "geom_rbound",
                                                    "geom_aabb", "geom_sameframe")}
    flags = model.opt.disableflags
    _, edits = kind_edits(model, "geom_pos+geom_size")
    undo = apply_edits(model, edits)
    grown = model.geom("placed").id
    assert model.geom_rbound[grown] == pytest.approx(0.25)  # derived from the new size
    np.testing.assert_allclose(model.geom_aabb[grown], [0, 0, 0, 0.25, 0.25, 0.25])
    undo()
    for field, values in before.items():
        np.testing.assert_array_equal(getattr(model, field), values, err_msg=field)
    assert model.opt.disableflags == flags
    # Refused edits name the problem and write nothing.
    with pytest.raises(ValueError, match=r"edit of geom_size: cannot write values of shape"):
        apply_edits(model, {"geom_pos": ([grown], [[1.0, 2.0, 3.0]]),
                            "geom_size": ([grown], [[1.0, 2.0]])})
    with pytest.raises(ValueError, match=r"geom 'robot' \(mjGEOM_SPHERE\): sizes must be > 0"):
        apply_edits(model, {"geom_size": ([model.geom("robot").id], [[0.0, 0.0, 0.0]])})
    for field, values in before.items():
        np.testing.assert_array_equal(getattr(model, field), values, err_msg=field)
    assert model.opt.disableflags == flags
    unnamed = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><geom type="sphere" size="0.1"/></worldbody></mujoco>')
    with pytest.raises(ValueError, match=r"geom_size edit of unnamed geoms \[0\]"):
        apply_edits(unnamed, {"geom_size": ([0], [[0.2, 0, 0]])})
