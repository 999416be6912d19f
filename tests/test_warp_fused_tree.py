"""The fused step (``mppi_gym.engines.warp.tree.FusedTreeStep``) against ``mujoco_warp.step``.

Two models, on Warp's CPU device:

- a branched tree: an arm (hinge -> hinge -> {ball, slide}), a free "torso" with two two-link
  arms coupled by a tendon with armature, and a free box resting on the floor. So the passes must
  add children into a parent with two children, sum through a free root, skip nothing that MuJoCo
  Warp adds and add nothing that it skips (the composite inertias stop below the world body, the
  other two sums do not). An accelerometer makes the step run ``rne_postconstraint``, the energy
  flag the energy stages, the tendon and actuators the velocity kernels the step launches itself.
- the Panda push planner model (``mppi_gym/assets/panda_push/scene.xml`` with the stick Panda,
  joint-less bodies fused as the task's planner does), the engine's main model.

Both run the same float32 sums in another order, so they agree to round-off, not bit for bit.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

pytest.importorskip("warp")
pytest.importorskip("mujoco_warp")

import mujoco_warp as mjw
import warp as wp

import mppi_gym
from mppi_gym.engines import State, make_engine
from mppi_gym.engines.warp import WarpEngine, _mjw
from mppi_gym.engines.warp.tree import FusedTreeStep
from mppi_gym.robots import PANDA_HOME, attach_robot, panda_spec
from mppi_gym.settings import MujocoSettings, WarpSettings

BRANCHED_XML = """
<mujoco model="branched_tree">
  <option timestep="0.005">
    <flag energy="enable"/>
  </option>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1"/>
    <body name="upper" pos="0 0 0.5">
      <joint type="hinge" axis="0 1 0" damping="0.1"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03"/>
      <body name="fore" pos="0.3 0 0">
        <joint name="elbow" type="hinge" axis="0 0 1" damping="0.1"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03"/>
        <body name="hand" pos="0.3 0 0">
          <joint type="ball" damping="0.05"/>
          <geom type="box" size="0.05 0.02 0.03"/>
          <site name="imu"/>
        </body>
        <body name="slider" pos="0 0.1 0">
          <joint type="slide" axis="0 1 0" damping="0.5"/>
          <geom type="sphere" size="0.04"/>
        </body>
      </body>
    </body>
    <body name="torso" pos="0.6 0.5 0.3">
      <freejoint/>
      <geom type="box" size="0.1 0.05 0.05"/>
      <body name="left" pos="0 0.07 0">
        <joint name="left_shoulder" type="hinge" axis="1 0 0" damping="0.05"/>
        <geom type="capsule" fromto="0 0 0 0 0.2 0" size="0.02"/>
        <body name="left_fore" pos="0 0.2 0">
          <joint type="hinge" axis="0 0 1" damping="0.05"/>
          <geom type="capsule" fromto="0 0 0 0 0.15 0" size="0.02"/>
        </body>
      </body>
      <body name="right" pos="0 -0.07 0">
        <joint name="right_shoulder" type="hinge" axis="1 0 0" damping="0.05"/>
        <geom type="capsule" fromto="0 0 0 0 -0.2 0" size="0.02"/>
        <body name="right_fore" pos="0 -0.2 0">
          <joint type="hinge" axis="0 0 1" damping="0.05"/>
          <geom type="capsule" fromto="0 0 0 0 -0.15 0" size="0.02"/>
        </body>
      </body>
    </body>
    <body name="box" pos="-0.5 0.5 0.049">
      <freejoint/>
      <geom type="box" size="0.05 0.05 0.05"/>
    </body>
  </worldbody>
  <tendon>
    <fixed name="arms" armature="0.01">
      <joint joint="left_shoulder" coef="1"/>
      <joint joint="right_shoulder" coef="-1"/>
    </fixed>
  </tendon>
  <actuator>
    <velocity name="elbow" joint="elbow" kv="2"/>
    <motor name="arms" tendon="arms"/>
  </actuator>
  <sensor>
    <accelerometer name="imu_acc" site="imu"/>
    <framepos name="hand_pos" objtype="xbody" objname="hand"/>
    <subtreecom name="torso_com" body="torso"/>
  </sensor>
</mujoco>
"""

NWORLD, NSTEP = 3, 3
# The state, and the fields the fused passes write or that follow from them.
FIELDS = ("qpos", "qvel", "sensordata", "subtree_com", "cinert", "crb", "M", "cfrc_int",
          "cfrc_ext", "qfrc_bias", "qacc", "energy", "actuator_velocity", "ten_velocity")
REL_TOL = 1e-5  # of each field's largest magnitude (at least 1)
# qacc comes out of solving with M, which magnifies the round-off of its sums.
REL_TOL_QACC = 1e-4


def branched_model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(BRANCHED_XML)


def panda_push_model() -> mujoco.MjModel:
    """The Panda push planner model, built from its scene file like the task builds it."""
    scene_file = Path(mppi_gym.__file__).parent / "assets" / "panda_push" / "scene.xml"
    scene = mujoco.MjSpec.from_file(str(scene_file))
    attach_robot(scene, panda_spec("stick", "velocity"), prefix="panda/")
    scene.compiler.fusestatic = True  # the planner's copies fuse joint-less bodies
    return scene.compile()


@pytest.fixture(scope="module", params=["branched", "panda_push"])
def model(request) -> mujoco.MjModel:
    return branched_model() if request.param == "branched" else panda_push_model()


def _arm_qpos(mjm: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
    """``qpos`` (..., nq) with the Panda's joints, if the model has them, at PANDA_HOME."""
    if mujoco.mj_name2id(mjm, mujoco.mjtObj.mjOBJ_JOINT, "panda/joint1") >= 0:
        adr = [mjm.joint(f"panda/joint{i}").qposadr[0] for i in range(1, 8)]
        qpos[..., adr] = PANDA_HOME
    return qpos


def _start(mjm: mujoco.MjModel, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    """(NWORLD, ...) qpos, qvel, ctrl: hinge/slide/ball joints moved, free bodies as compiled."""
    qpos = _arm_qpos(mjm, np.tile(mjm.qpos0, (NWORLD, 1)))
    for j in range(mjm.njnt):
        if mjm.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
            continue
        adr = mjm.jnt_qposadr[j]
        width = 4 if mjm.jnt_type[j] == mujoco.mjtJoint.mjJNT_BALL else 1
        qpos[:, adr:adr + width] += 0.3 * rng.standard_normal((NWORLD, width))
    qvel = rng.standard_normal((NWORLD, mjm.nv))
    low, high = mjm.actuator_ctrlrange.T
    limited = mjm.actuator_ctrllimited.astype(bool)
    ctrl = rng.uniform(np.where(limited, low, -1.0), np.where(limited, high, 1.0),
                       (NWORLD, mjm.nu))
    return qpos, qvel, ctrl


def _run(mjm: mujoco.MjModel, fused: bool, sensors: bool = True) -> list[dict[str, np.ndarray]]:
    """NSTEP steps of NWORLD worlds; the fields after each step."""
    qpos, qvel, ctrl = _start(mjm, np.random.default_rng(0))
    with wp.ScopedDevice("cpu"):
        m = mjw.put_model(mjm)
        d = mjw.make_data(mjm, nworld=NWORLD)
        if not sensors:  # how the engine steps substeps whose sensors it does not record
            m.opt.disableflags |= int(mjw.DisableBit.SENSOR)
        d.qpos.assign(qpos.astype(np.float32))
        d.qvel.assign(qvel.astype(np.float32))
        d.ctrl.assign(ctrl.astype(np.float32))
        step = FusedTreeStep(m, d) if fused else mjw.step
        out = []
        for _ in range(NSTEP):
            step(m, d)
            out.append({name: getattr(d, name).numpy().copy() for name in FIELDS})
        return out


def _assert_close(ours: list[dict[str, np.ndarray]], theirs: list[dict[str, np.ndarray]]) -> None:
    for i, (a, b) in enumerate(zip(ours, theirs, strict=True)):
        for name in FIELDS:
            scale = max(1.0, float(np.abs(b[name]).max(initial=0.0)))
            tol = REL_TOL_QACC if name == "qacc" else REL_TOL
            np.testing.assert_allclose(a[name], b[name], rtol=0, atol=tol * scale,
                                       err_msg=f"{name} after step {i + 1}")


def test_fused_step_matches_mujoco_warp_step(model):
    ours, theirs = _run(model, True), _run(model, False)
    _assert_close(ours, theirs)
    # Non-trivial sums: the trees carry forces, the sensors are live.
    assert np.abs(theirs[0]["cfrc_int"][:, 1:]).max() > 0.5
    assert np.abs(theirs[0]["sensordata"]).max() > 0.1


def test_fused_step_without_sensors_matches(model):
    """The substeps whose sensors are not recorded: the sensor stages and their
    rne_postconstraint are skipped by both steps alike."""
    _assert_close(_run(model, True, sensors=False), _run(model, False, sensors=False))


def test_which_models_run_rne_postconstraint():
    """rne_postconstraint stays MuJoCo Warp's own per-level pass (tree.py says why): the
    branched model runs it (accelerometer), the Panda push planner never does."""
    with wp.ScopedDevice("cpu"):
        branched, push = mjw.put_model(branched_model()), mjw.put_model(panda_push_model())
    assert branched.sensor_rne_postconstraint
    assert not push.sensor_rne_postconstraint and not push.opt.run_rne_postconstraint


def test_engine_rollout_matches_mujoco_and_leaves_mujoco_warp_untouched():
    """The whole rollout with the fused step against MuJoCo C; MuJoCo Warp's own functions are
    the same objects afterwards (the step is composed, nothing is patched)."""
    mjm = branched_model()
    k, t = 2, 30
    before = _mjw.smooth_tree_functions()
    engine = make_engine("warp", [mjm], k, t, 2, settings=WarpSettings(device="cpu"))
    reference = make_engine("mujoco", [mjm], k, t, 2, settings=MujocoSettings(nthread=1))
    assert isinstance(engine, WarpEngine) and isinstance(engine.step_function, FusedTreeStep)
    state = State(qpos=mjm.qpos0.copy(), qvel=np.zeros(mjm.nv))
    controls = np.zeros((k, t, mjm.nu))
    try:
        traj, ref = engine.rollout(state, controls), reference.rollout(state, controls)
        np.testing.assert_allclose(np.asarray(traj.qpos), ref.qpos, rtol=0, atol=1e-3)
        np.testing.assert_allclose(np.asarray(traj.qvel), ref.qvel, rtol=0, atol=2e-2)
        # The arms must really swing and the bodies fall for the comparison to mean anything.
        assert np.abs(ref.qpos[0, -1] - mjm.qpos0).max() > 0.05
    finally:
        engine.close()
        reference.close()
    after = _mjw.smooth_tree_functions()
    assert all(after[name] is fn for name, fn in before.items())


def test_panda_push_rollout_fused_equals_mujoco_warps_step():
    """The planner model rolled out with each step function, substeps skipping sensors."""
    mjm = panda_push_model()
    k, t, substeps = 4, 4, 2
    rng = np.random.default_rng(1)
    state = State(qpos=_arm_qpos(mjm, mjm.qpos0.copy()), qvel=np.zeros(mjm.nv))
    controls = rng.uniform(-0.5, 0.5, (k, t, mjm.nu))
    trajs = []
    for fused in (True, False):
        engine = WarpEngine([mjm], k, t, substeps, WarpSettings(device="cpu", fused_tree=fused))
        try:
            assert engine.skips_unrecorded_sensors
            traj = engine.rollout(state, controls)
            trajs.append({name: np.array(getattr(traj, name))
                          for name in ("qpos", "qvel", "sensordata")})
        finally:
            engine.close()
    for name, value in trajs[0].items():
        np.testing.assert_allclose(value, trajs[1][name], rtol=0, atol=1e-4, err_msg=name)
    assert np.abs(trajs[1]["qpos"][:, -1] - state.qpos).max() > 1e-3  # the arm moved


def _rk4(spec: mujoco.MjSpec) -> None:
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_RK4


def _sleeping(spec: mujoco.MjSpec) -> None:
    spec.option.enableflags |= int(mujoco.mjtEnableBit.mjENBL_SLEEP)


@pytest.mark.parametrize(("edit", "reason"), [(_rk4, "RK4"), (_sleeping, "sleeping")])
def test_models_the_fused_step_does_not_cover_are_refused(edit, reason):
    spec = mujoco.MjSpec.from_string(BRANCHED_XML)
    edit(spec)
    mjm = spec.compile()
    with pytest.raises(ValueError, match=rf"{reason}.*WarpSettings\(fused_tree=False\)"):
        WarpEngine([mjm], 1, 1, 1, WarpSettings(device="cpu"))
