"""The ``warp`` engine against the ``mujoco`` reference, on Warp's CPU device.

Scene: a box pusher on two slide joints (velocity actuators) pushes a free sphere across a floor
into a wall; sensors read the sphere's and the pusher tip's positions and the sphere-wall contact
("found force", reduce "maxforce"). Four worlds: two control sequences x two variants (the sphere's
mass and the wall's position differ), so each world must follow its own controls and variant.

Tolerance: MuJoCo Warp computes in float32 and MuJoCo C in float64; over 40 physics steps with
contacts their trajectories agree to about 1e-6 m / 1e-4 m/s here, so the test allows
``QPOS_TOL`` / ``QVEL_TOL`` and a relative ``FORCE_RTOL`` for contact forces.

The first Warp CPU kernel build takes ~30 s; all tests share one engine built once per session.
The engine is used through its public API only (the staged rollout, its read-only properties).
"""

from __future__ import annotations

import importlib
import re
import sys
import types
from pathlib import Path

import mujoco
import numpy as np
import pytest

pytest.importorskip("warp")
pytest.importorskip("mujoco_warp")

import mppi_gym
from mppi_gym.engines import State, Trajectory, make_engine
from mppi_gym.engines.mujoco import MujocoEngine
from mppi_gym.engines.warp import (
    BufferUsage,
    WarpEngine,
    WarpOverflowError,
    _mjw,
    contact_buffer_sizes,
)
from mppi_gym.settings import MujocoSettings, WarpSettings, replace_from_strings

CPU = WarpSettings(device="cpu")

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
    warp_engine = make_engine("warp", variants, K, T, SUBSTEPS, settings=CPU)
    reference = make_engine("mujoco", variants, K, T, SUBSTEPS,
                            settings=MujocoSettings(nthread=1))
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
    warp_engine = WarpEngine(pair, K, T, SUBSTEPS, CPU)
    reference = make_engine("mujoco", pair, K, T, SUBSTEPS, settings=MujocoSettings(nthread=1))
    try:
        traj = warp_engine.rollout(state, controls)
        _assert_matches(traj, reference.rollout(state, controls), warp_engine.layout)
        height = np.asarray(traj.sensor("ball_pos"))[:, :, 2]
        assert height[1, 5] - height[0, 5] > 1e-2, "the low-gravity world fell as fast"
    finally:
        warp_engine.close()
        reference.close()


def test_outputs_are_zero_copy_views(engines):
    jnp = pytest.importorskip("jax.numpy")
    warp_engine, _, variants = engines
    traj = warp_engine.rollout(_start(variants[0]), _controls())
    assert warp_engine.shares_output_buffers(traj)
    copied = Trajectory(qpos=jnp.array(traj.qpos), qvel=traj.qvel, sensordata=traj.sensordata,
                        layout=traj.layout)
    assert not warp_engine.shares_output_buffers(copied)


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
    warp_engine = WarpEngine([model], K, T, SUBSTEPS, CPU)
    # MujocoEngine.set_fields edits the models it is given: hand it a copy.
    reference = make_engine("mujoco", [model.__copy__()], K, T, SUBSTEPS,
                            settings=MujocoSettings(nthread=1))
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


def test_groups_roll_out_their_own_states_variants_and_scenes():
    """Two groups (episodes planned together) of K worlds each: every group rolls out of its own
    state on its own copies of the two variants, group 1 with its wall moved, and matches the
    mujoco engine's groups (which equal lone engines exactly, tests/test_batch_episodes.py)."""
    variants = _variants()
    wall = mujoco.mj_name2id(variants[0], mujoco.mjtObj.mjOBJ_GEOM, "wall")
    moved = {"geom_pos": (np.array([wall]), np.array([[0.36, 0.0, 0.1]]))}
    starts = [_start(variants[0]), _start(variants[0])]
    starts[1].qpos[0] = 0.05  # group 1's pusher starts 5 cm ahead
    state = State(np.stack([s.qpos for s in starts]), np.stack([s.qvel for s in starts]))
    controls = np.concatenate([_controls(), _controls()[::-1]])  # (2 K, T, nu)
    warp_engine = WarpEngine(variants, 2 * K, T, SUBSTEPS, CPU, groups=2)
    reference = MujocoEngine([m.__copy__() for m in variants], 2 * K, T, SUBSTEPS,
                             MujocoSettings(nthread=1), groups=2)
    try:
        shared = warp_engine.rollout(state, controls)
        shared_qpos = np.asarray(shared.qpos).copy()
        _assert_matches(shared, reference.rollout(state, controls), warp_engine.layout)
        warp_engine.set_group_fields(1, moved)  # a static geom: its pose is per world
        reference.set_group_fields(1, moved)
        traj = warp_engine.rollout(state, controls)
        _assert_matches(traj, reference.rollout(state, controls), warp_engine.layout)
        qpos = np.asarray(traj.qpos)
        np.testing.assert_array_equal(qpos[:K], shared_qpos[:K])  # group 0 kept its wall
        assert np.abs(qpos[K:] - shared_qpos[K:]).max() > 1e-2, "group 1's wall did not move"
        # Within a group, world k still uses variant k mod V (rows 0 and 1: same controls).
        ball = np.asarray(traj.sensor("ball_pos"))
        assert np.abs(ball[K] - ball[K + 1]).max() > 1e-2
        assert variants[0].geom_pos[wall][0] == pytest.approx(0.3), "the caller's model moved"
        with pytest.raises(ValueError, match=r"group must be an int in 0..1, got 2"):
            warp_engine.set_group_fields(2, moved)
        with pytest.raises(ValueError, match=r"or, one per group, \(2, "):
            warp_engine.rollout(State(np.zeros((3, variants[0].nq)),
                                      np.zeros((3, variants[0].nv))), controls)
        # Contact filtering is baked into the kernels, one for all worlds: no group's own.
        filtered = {"geom_contype": (np.array([wall]), np.array([0])),
                    "geom_conaffinity": (np.array([wall]), np.array([0]))}
        with pytest.raises(ValueError, match="the edit of group 1 changes a setting MuJoCo Warp"):
            warp_engine.set_group_fields(1, filtered)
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
    with pytest.raises(ValueError, match="state must have qpos"):
        warp_engine.rollout(State(qpos=np.zeros(1), qvel=np.zeros(variants[0].nv)), _controls())
    with pytest.raises(ValueError, match="nconmax"):
        WarpEngine(variants, K, T, settings=WarpSettings(device="cpu", nconmax=0))
    with pytest.raises(TypeError, match="takes WarpSettings"):
        WarpEngine(variants, K, T, settings=MujocoSettings())  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="Warp has no device 'cuda:99'"):
        WarpEngine(variants, K, T, settings=WarpSettings(device="cuda:99"))


@pytest.mark.parametrize(
    ("sizes", "named"), [({"nconmax": 1}, "nconmax"), ({"njmax": 2}, "njmax")]
)
def test_undersized_buffers_raise(engines, sizes, named):
    _, _, variants = engines
    engine = WarpEngine(variants, K, T, SUBSTEPS, WarpSettings(device="cpu", **sizes))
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
    engine = WarpEngine(variants, K, T, SUBSTEPS,
                        WarpSettings(device="cpu", iterations=1, ls_iterations=2,
                                     graph_conditional=False))
    try:
        opt = engine.warp_model.opt
        assert opt.iterations == 1 and opt.ls_iterations == 2
        assert opt.graph_conditional is False
        assert all(m.opt.iterations == 100 for m in variants)
        engine.rollout(state, controls)
        assert engine.usage is not None and engine.usage.solver_iterations_max == 1
    finally:
        engine.close()
    # Type and range checks are WarpSettings' own now.
    with pytest.raises(ValueError, match="iterations must be a positive int"):
        WarpSettings(device="cpu", iterations=0)
    with pytest.raises(TypeError, match=re.escape("graph_conditional must be bool | None")):
        WarpSettings(device="cpu", graph_conditional="no")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="skip_unrecorded_sensors must be bool, got 'yes'"):
        WarpSettings(device="cpu", skip_unrecorded_sensors="yes")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="fused_tree"):  # retired: MuJoCo Warp fuses them itself
        replace_from_strings(WarpSettings(), ["fused_tree=0"])


def test_mesh_size_variants_are_refused_with_a_reason():
    xml = """<mujoco><asset><mesh name="tet" vertex="0 0 0 1 0 0 0 1 0 0 0 1"
               scale="{s} {s} {s}"/></asset>
             <worldbody><body><freejoint/><geom type="mesh" mesh="tet"/></body></worldbody>
             </mujoco>"""
    variants = [mujoco.MjModel.from_xml_string(xml.format(s=s)) for s in (0.1, 0.12)]
    with pytest.raises(ValueError, match="mesh sizes cannot be randomized per rollout"):
        WarpEngine(variants, 2, 2, settings=CPU)


# --- the staged rollout -------------------------------------------------------------------------


def test_staged_pipeline_equals_rollout(engines):
    warp_engine, _, variants = engines
    state, controls = _start(variants[0]), _controls()
    whole = warp_engine.rollout(state, controls)
    expected = {name: np.array(getattr(whole, name)) for name in ("qpos", "qvel", "sensordata")}
    expected_usage = warp_engine.usage
    warp_engine.rollout(state, controls[::-1].copy())  # other outputs in the buffers meanwhile
    warp_engine.write_state(state)
    warp_engine.load_controls(controls)
    warp_engine.launch()
    warp_engine.synchronize()
    usage = warp_engine.check_overflow()
    staged = warp_engine.outputs()
    assert isinstance(usage, BufferUsage) and usage == expected_usage == warp_engine.usage
    for name, value in expected.items():
        np.testing.assert_array_equal(np.asarray(getattr(staged, name)), value, err_msg=name)
    assert warp_engine.shares_output_buffers(staged)


def test_stage_timer_sees_every_stage_once(engines):
    warp_engine, _, variants = engines
    calls: list[tuple[str, float]] = []
    warp_engine.stage_timer = lambda name, seconds: calls.append((name, seconds))
    try:
        traj = warp_engine.rollout(_start(variants[0]), _controls())
    finally:
        warp_engine.stage_timer = None
    assert [name for name, _ in calls] == list(WarpEngine.STAGES) == [
        "write_state", "load_controls", "launch", "synchronize", "check_overflow", "outputs"]
    assert all(seconds >= 0 for _, seconds in calls)
    assert traj.qpos.shape == (K, T, variants[0].nq)
    warp_engine.rollout(_start(variants[0]), _controls())
    assert len(calls) == len(WarpEngine.STAGES), "an unset timer was called"


def test_reading_before_synchronize_raises(engines):
    warp_engine, _, variants = engines
    warp_engine.write_state(_start(variants[0]))
    warp_engine.load_controls(_controls())
    warp_engine.launch()
    try:
        for stage in (warp_engine.outputs, warp_engine.check_overflow,
                      lambda: warp_engine.write_state(_start(variants[0]))):
            with pytest.raises(RuntimeError, match=r"needs synchronize\(\) first"):
                stage()
    finally:
        warp_engine.synchronize()
    warp_engine.check_overflow()


def test_public_properties_and_step(engines):
    warp_engine, _, variants = engines
    model = variants[0]
    assert str(warp_engine.device) == "cpu" and not warp_engine.uses_cuda_graph
    assert warp_engine.naconmax == warp_engine.nconmax * K
    assert warp_engine.warp_data.nworld == K and warp_engine.warp_model.nq == model.nq
    assert warp_engine.skips_unrecorded_sensors
    warp_engine.rollout(_start(model), _controls())
    time0 = warp_engine.warp_data.time.numpy().copy()
    qpos0 = warp_engine.warp_data.qpos.numpy().copy()
    warp_engine.step()
    warp_engine.synchronize()
    np.testing.assert_allclose(warp_engine.warp_data.time.numpy(), time0 + model.opt.timestep,
                               rtol=1e-6)
    assert np.abs(warp_engine.warp_data.qpos.numpy() - qpos0).max() > 0


def test_recording_every_substeps_sensors_changes_nothing(engines):
    warp_engine, _, variants = engines
    state, controls = _start(variants[0]), _controls()
    skipping = np.array(warp_engine.rollout(state, controls).sensordata)
    engine = WarpEngine(variants, K, T, SUBSTEPS,
                        WarpSettings(device="cpu", skip_unrecorded_sensors=False))
    try:
        assert not engine.skips_unrecorded_sensors
        np.testing.assert_allclose(np.asarray(engine.rollout(state, controls).sensordata),
                                   skipping, rtol=0, atol=1e-6)
    finally:
        engine.close()


def test_closed_engine_refuses_work():
    model = _variants()[0]
    engine = WarpEngine([model], 1, 1, 1, CPU)
    engine.close()
    with pytest.raises(RuntimeError, match="closed"):
        engine.rollout(_start(model), np.zeros((1, 1, model.nu)))


def test_horizon_replays_as_a_captured_graph():
    """What a CUDA capture records, replayed: Warp's CPU device can capture graphs too (Warp
    1.20), so the rollout sequence is captured there and replayed with another start state and
    other controls, against the same sequence run kernel by kernel. The engine itself captures
    only on CUDA, where the host buffers are also pinned."""
    wp = pytest.importorskip("warp")
    mjw = pytest.importorskip("mujoco_warp")
    from mppi_gym.engines.warp.horizon import Horizon

    model = _variants()[0]
    cpu = wp.get_device("cpu")
    with wp.ScopedDevice(cpu):
        m = mjw.put_model(model)
        nconmax, njmax = contact_buffer_sizes(model, m)  # the engines' sizes: kernels cached
        d = mjw.make_data(model, nworld=K, nconmax=nconmax, njmax=njmax)
        horizon = Horizon(m, d, mjw.step, T, SUBSTEPS, True, cpu)

    def rollout(state: State, controls: np.ndarray, graph=None) -> np.ndarray:
        horizon.state_host_np[:] = np.concatenate([state.qpos, state.qvel])
        horizon.load_controls(controls)
        with wp.ScopedDevice(cpu):
            if graph is None:
                horizon.run()
            else:
                wp.capture_launch(graph)
        return np.concatenate([horizon.qpos.numpy(), horizon.sensordata.numpy()], axis=-1)

    start = _start(model)
    other = State(qpos=start.qpos + 0.01, qvel=start.qvel + 0.1)
    eager = rollout(other, _controls()[::-1].copy())
    try:
        with wp.ScopedDevice(cpu), wp.ScopedCapture(device=cpu) as capture:
            horizon.run()
    except Exception as err:  # a Warp without CPU graphs
        pytest.skip(f"Warp cannot capture on its CPU device: {err}")
    rollout(start, _controls(), capture.graph)
    np.testing.assert_array_equal(rollout(other, _controls()[::-1].copy(), capture.graph), eager)


# --- the MuJoCo Warp adapter --------------------------------------------------------------------


def _fake_modules(drop: str | None = None) -> dict[str, types.SimpleNamespace]:
    """Stand-ins for the mujoco_warp._src modules with every name used, ``drop`` left out."""
    fakes = {short: types.SimpleNamespace(**dict.fromkeys(names))
             for short, names in _mjw.PRIVATE_NAMES.items()}
    if drop is not None:
        module, name = drop.split(".")
        delattr(fakes[module], name)
    return fakes


def test_adapter_accepts_any_42_patch_release():
    _mjw.check_mujoco_warp("4.2.0", _fake_modules())
    _mjw.check_mujoco_warp("4.2.3", _fake_modules())


def test_adapter_names_the_version_it_found():
    with pytest.raises(_mjw.MujocoWarpVersionError) as info:
        _mjw.check_mujoco_warp("3.17.0", _fake_modules())
    message = str(info.value)
    assert "found mujoco-warp 3.17.0" in message
    assert "pip install 'mujoco-warp>=4.2,<4.3'" in message


def test_adapter_names_exactly_the_missing_internals():
    with pytest.raises(_mjw.MujocoWarpVersionError) as info:
        _mjw.check_mujoco_warp("4.2.0", _fake_modules(drop="warp_util.mark_batched"))
    message = str(info.value)
    assert "lacks 1 of them: mujoco_warp._src.warp_util.mark_batched." in message
    assert "mujoco-warp>=4.2,<4.3" in message
    # A module that could not be imported at all: every name of it is missing.
    modules = _fake_modules()
    del modules["warp_util"]
    assert _mjw.missing_names(modules) == ["mujoco_warp._src.warp_util.mark_batched"]


def test_only_the_adapter_imports_mujoco_warp_internals():
    root = Path(mppi_gym.__file__).resolve().parent.parent
    adapter = Path(_mjw.__file__).resolve()
    pattern = re.compile(r"^\s*(from\s+mujoco_warp\._src\b|import\s+mujoco_warp\._src\b|"
                         r"from\s+mujoco_warp\s+import\s+.*\b_src\b)|"
                         r"import_module\(\s*f?[\"']mujoco_warp\._src", re.MULTILINE)
    offenders = [str(path.relative_to(root))
                 for folder in ("mppi_gym", "tests", "scripts") if (root / folder).is_dir()
                 for path in sorted((root / folder).rglob("*.py"))
                 if path.resolve() != adapter and pattern.search(path.read_text())]
    assert offenders == []
    assert pattern.search(adapter.read_text()), "the pattern no longer finds the adapter's import"
