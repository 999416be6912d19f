"""The ``warp`` engine against the ``mujoco`` reference, on Warp's CPU device.

Scene: a box pusher on two slide joints (velocity actuators) pushes a free sphere across a floor
into a wall; sensors read the sphere's and the pusher tip's positions and the sphere-wall contact
("found force", reduce "maxforce"). Four worlds: two control sequences x two variants (the sphere's
mass and the wall's position differ), so each world must follow its own controls and variant.

Tolerance: MuJoCo Warp computes in float32 and MuJoCo C in float64; over 40 physics steps with
contacts their trajectories agree to about 1e-6 m / 1e-4 m/s here, so the test allows
``QPOS_TOL`` / ``QVEL_TOL`` and a relative ``FORCE_RTOL`` for contact forces.

The first Warp CPU kernel build takes ~30 s; all tests share one engine built once per session.
"""

from __future__ import annotations

import importlib
import sys

import mujoco
import numpy as np
import pytest

pytest.importorskip("warp")
pytest.importorskip("mujoco_warp")

from mppi_gym.engines import State, make_engine
from mppi_gym.engines.warp import WarpEngine, WarpOverflowError

QPOS_TOL = 1e-4  # m or rad
QVEL_TOL = 2e-3  # m/s or rad/s
SENSOR_TOL = 1e-4  # framepos (m) and the contact sensor's "found" flag
FORCE_RTOL = 1e-3  # contact force, relative to the largest force in the batch

K, T, SUBSTEPS = 4, 20, 2

XML = """
<mujoco model="push_sphere">
  <option timestep="0.01"/>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1"/>
    <geom name="wall" type="box" pos="0.3 0 0.1" size="0.05 0.3 0.1"/>
    <body name="pusher" pos="-0.1 0 0.06">
      <joint name="px" type="slide" axis="1 0 0" damping="1"/>
      <joint name="py" type="slide" axis="0 1 0" damping="1"/>
      <geom name="pusher" type="box" size="0.05 0.05 0.05" mass="1"/>
      <site name="tip" pos="0.05 0 0"/>
    </body>
    <body name="ball" pos="0.1 0 0.05">
      <freejoint/>
      <geom name="ball" type="sphere" size="0.05" mass="0.2"/>
    </body>
  </worldbody>
  <actuator>
    <velocity name="vx" joint="px" kv="20" ctrlrange="-1 1"/>
    <velocity name="vy" joint="py" kv="20" ctrlrange="-1 1"/>
  </actuator>
  <sensor>
    <framepos name="ball_pos" objtype="body" objname="ball"/>
    <framepos name="tip_pos" objtype="site" objname="tip"/>
    <contact name="ball_wall" geom1="ball" geom2="wall" data="found force" reduce="maxforce"
             num="1"/>
  </sensor>
</mujoco>
"""


def _variants() -> list[mujoco.MjModel]:
    spec = mujoco.MjSpec.from_string(XML)
    light = spec.compile()
    spec.body("ball").geoms[0].mass = 1.0
    spec.geom("wall").pos = [0.33, 0.0, 0.1]
    heavy = spec.compile()
    return [light, heavy]


def _controls() -> np.ndarray:
    """(K, T, nu): worlds 0 and 1 share a straight push, worlds 2 and 3 a slanted one."""
    straight = np.tile([1.0, 0.0], (T, 1))
    slanted = np.tile([0.7, 0.3], (T, 1))
    return np.stack([straight, straight, slanted, slanted])


def _start(model: mujoco.MjModel) -> State:
    return State(qpos=model.qpos0.copy(), qvel=np.zeros(model.nv))


@pytest.fixture(scope="session")
def engines():
    variants = _variants()
    warp_engine = make_engine("warp", variants, K, T, SUBSTEPS, device="cpu")
    reference = make_engine("mujoco", variants, K, T, SUBSTEPS, nthread=1)
    yield warp_engine, reference, variants
    warp_engine.close()
    reference.close()


def _assert_matches(traj, ref, layout) -> None:
    qpos, qvel, sens = (np.asarray(x) for x in (traj.qpos, traj.qvel, traj.sensordata))
    np.testing.assert_allclose(qpos, ref.qpos, rtol=0, atol=QPOS_TOL)
    np.testing.assert_allclose(qvel, ref.qvel, rtol=0, atol=QVEL_TOL)
    contact = layout.slice("ball_wall")  # [found, force (3)]
    force = np.arange(contact.start + 1, contact.stop)
    other = np.setdiff1d(np.arange(sens.shape[-1]), force)
    np.testing.assert_allclose(sens[..., other], ref.sensordata[..., other], rtol=0,
                               atol=SENSOR_TOL)
    scale = max(1.0, float(np.abs(ref.sensordata[..., force]).max()))
    np.testing.assert_allclose(sens[..., force], ref.sensordata[..., force], rtol=0,
                               atol=FORCE_RTOL * scale)


def test_matches_mujoco_per_world(engines):
    warp_engine, reference, variants = engines
    state, controls = _start(variants[0]), _controls()
    traj = warp_engine.rollout(state, controls)
    ref = reference.rollout(state, controls)
    assert traj.qpos.shape == (K, T, variants[0].nq)
    assert traj.sensordata.shape == (K, T, variants[0].nsensordata)
    assert str(traj.qpos.dtype) == "float32"
    _assert_matches(traj, ref, warp_engine.layout)
    # The scene must really exercise contacts, else the comparison proves little.
    found = np.asarray(traj.sensor("ball_wall"))[..., 0]
    assert found[0].any(), "the straight push should drive the sphere into the wall"
    assert warp_engine.usage is not None and warp_engine.usage.contacts > 0


def test_worlds_follow_their_own_controls_and_variant(engines):
    warp_engine, _, variants = engines
    traj = warp_engine.rollout(_start(variants[0]), _controls())
    ball = np.asarray(traj.sensor("ball_pos"))  # (K, T, 3)
    # Same variant, other controls: the slanted push moves the sphere sideways.
    assert np.abs(ball[0, -1] - ball[2, -1]).max() > 1e-2
    # Same controls, other variant (heavier sphere, farther wall).
    assert np.abs(ball[0, -1] - ball[1, -1]).max() > 1e-2


def test_option_fields_vary_per_world(engines):
    # Option fields (here gravity) live in mujoco_warp's Model.opt, batched by another path.
    _, _, variants = engines
    low_gravity = variants[0].__copy__()
    low_gravity.opt.gravity[:] = [0.0, 0.0, -3.0]
    pair = [variants[0], low_gravity]
    state = _start(variants[0])
    state.qpos[4] = 0.3  # drop the sphere from 30 cm
    controls = _controls()
    warp_engine = WarpEngine(pair, K, T, SUBSTEPS, device="cpu")
    reference = make_engine("mujoco", pair, K, T, SUBSTEPS, nthread=1)
    try:
        traj = warp_engine.rollout(state, controls)
        _assert_matches(traj, reference.rollout(state, controls), warp_engine.layout)
        height = np.asarray(traj.sensor("ball_pos"))[:, :, 2]
        assert height[1, 5] - height[0, 5] > 1e-2, "the low-gravity world fell as fast"
    finally:
        warp_engine.close()
        reference.close()


def test_outputs_are_zero_copy_views(engines):
    warp_engine, _, variants = engines
    traj = warp_engine.rollout(_start(variants[0]), _controls())
    assert traj.qpos.unsafe_buffer_pointer() == warp_engine._qpos_out.ptr


def test_each_rollout_returns_new_arrays(engines):
    """The same buffers, but new jax.Arrays: JAX caches an array's host copy (np.asarray on a
    GPU array copies once and keeps it), so a reused array would show the first rollout's
    values forever after."""
    warp_engine, _, variants = engines
    state, controls = _start(variants[0]), _controls()
    first = warp_engine.rollout(state, controls)
    first_qpos = np.array(first.qpos)
    second = warp_engine.rollout(state, controls[::-1].copy())
    for name in ("qpos", "qvel", "sensordata"):
        assert getattr(second, name) is not getattr(first, name), name
    assert np.abs(np.asarray(second.qpos) - first_qpos).max() > 1e-3


def test_jax_controls_and_set_fields(engines):
    jnp = pytest.importorskip("jax.numpy")
    model = _variants()[0]
    wall = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "wall")
    moved = {"geom_pos": (np.array([wall]), np.array([[0.36, 0.0, 0.1]]))}
    state, controls = _start(model), _controls()
    # An engine of its own, since the edit would change the shared one.
    warp_engine = WarpEngine([model], K, T, SUBSTEPS, device="cpu")
    # MujocoEngine.set_fields edits the models it is given: hand it a copy.
    reference = make_engine("mujoco", [model.__copy__()], K, T, SUBSTEPS, nthread=1)
    try:
        before = np.asarray(warp_engine.rollout(state, controls).qpos).copy()
        warp_engine.set_fields(moved)
        reference.set_fields(moved)
        traj = warp_engine.rollout(state, jnp.asarray(controls, dtype=jnp.float32))
        _assert_matches(traj, reference.rollout(state, controls), warp_engine.layout)
        assert np.abs(np.asarray(traj.qpos) - before).max() > 1e-2, "moving the wall did nothing"
        assert model.geom_pos[wall][0] == pytest.approx(0.3), "the caller's model was edited"
    finally:
        warp_engine.close()
        reference.close()


def test_bad_inputs_raise(engines):
    warp_engine, _, variants = engines
    state = _start(variants[0])
    with pytest.raises(ValueError, match="controls must have shape"):
        warp_engine.rollout(state, np.zeros((K, T + 1, variants[0].nu)))
    bad = State(qpos=np.full(variants[0].nq, np.nan), qvel=np.zeros(variants[0].nv))
    with pytest.raises(ValueError, match="finite"):
        warp_engine.rollout(bad, _controls())
    with pytest.raises(ValueError, match="nconmax"):
        WarpEngine(variants, K, T, device="cpu", nconmax=0)


@pytest.mark.parametrize(
    ("sizes", "named"), [({"nconmax": 1}, "nconmax"), ({"njmax": 2}, "njmax")]
)
def test_undersized_buffers_raise(engines, sizes, named):
    _, _, variants = engines
    engine = WarpEngine(variants, K, T, SUBSTEPS, device="cpu", **sizes)
    try:
        with pytest.raises(WarpOverflowError, match=rf"larger {named}.*{named}=\d+"):
            engine.rollout(_start(variants[0]), _controls())
    finally:
        engine.close()


def test_missing_warp_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco_warp", None)  # makes `import mujoco_warp` fail
    monkeypatch.delitem(sys.modules, "mppi_gym.engines.warp")
    with pytest.raises(ImportError, match=r"pip install 'mppi_gym\[gpu\]'"):
        importlib.import_module("mppi_gym.engines.warp")


def test_solver_settings_reach_the_engine_copies_only(engines):
    """iterations / graph_conditional set the engine's copies, never the caller's models."""
    warp_engine, _, variants = engines
    state, controls = _start(variants[0]), _controls()
    warp_engine.rollout(state, controls)
    assert warp_engine.usage is not None and warp_engine.usage.solver_iterations_max > 1
    engine = WarpEngine(variants, K, T, SUBSTEPS, device="cpu", iterations=1,
                        ls_iterations=2, graph_conditional=False)
    try:
        assert engine._wmodel.opt.iterations == 1 and engine._wmodel.opt.ls_iterations == 2
        assert engine._wmodel.opt.graph_conditional is False
        assert all(m.opt.iterations == 100 for m in variants)
        engine.rollout(state, controls)
        assert engine.usage is not None and engine.usage.solver_iterations_max == 1
    finally:
        engine.close()
    with pytest.raises(ValueError, match="iterations must be a positive int"):
        WarpEngine(variants, K, T, device="cpu", iterations=0)
    with pytest.raises(ValueError, match="graph_conditional must be True, False or None"):
        WarpEngine(variants, K, T, device="cpu", graph_conditional="no")


def test_mesh_size_variants_are_refused_with_a_reason():
    xml = """<mujoco><asset><mesh name="tet" vertex="0 0 0 1 0 0 0 1 0 0 0 1"
               scale="{s} {s} {s}"/></asset>
             <worldbody><body><freejoint/><geom type="mesh" mesh="tet"/></body></worldbody>
             </mujoco>"""
    variants = [mujoco.MjModel.from_xml_string(xml.format(s=s)) for s in (0.1, 0.12)]
    with pytest.raises(ValueError, match="mesh sizes cannot be randomized per rollout"):
        WarpEngine(variants, 2, 2, device="cpu")
