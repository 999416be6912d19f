"""The fused tree passes (one kernel per backward pass) against MuJoCo Warp's per-level passes.

Scene: a branching tree (hinge -> hinge -> {ball, slide}) beside a free box, so the passes must
add children into a parent with two children, skip nothing that MuJoCo Warp adds and add nothing
that it skips (the composite inertias stop below the world body, the other two sums do not). An
accelerometer makes the step run ``rne_postconstraint``, the pass's second caller.
"""

from __future__ import annotations

import contextlib

import mujoco
import numpy as np
import pytest

pytest.importorskip("warp")
pytest.importorskip("mujoco_warp")

import mujoco_warp as mjw
import warp as wp
from mujoco_warp._src import smooth

from mppi_gym.engines import State, make_engine, warp_tree

XML = """
<mujoco model="branching_tree">
  <option timestep="0.005"/>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1"/>
    <body name="upper" pos="0 0 0.5">
      <joint type="hinge" axis="0 1 0" damping="0.1"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03"/>
      <body name="fore" pos="0.3 0 0">
        <joint type="hinge" axis="0 0 1" damping="0.1"/>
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
    <body name="box" pos="0.5 0.5 0.2">
      <freejoint/>
      <geom type="box" size="0.05 0.05 0.05"/>
    </body>
  </worldbody>
  <sensor>
    <accelerometer name="imu_acc" site="imu"/>
    <framepos name="hand_pos" objtype="xbody" objname="hand"/>
  </sensor>
</mujoco>
"""

NWORLD = 3
FIELDS = ("subtree_com", "cinert", "crb", "M", "cfrc_int", "qfrc_bias", "qacc", "sensordata")


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(XML)


def _forward(mjm: mujoco.MjModel, fused: bool) -> dict[str, np.ndarray]:
    """One forward pass of NWORLD random states, with either set of tree passes."""
    rng = np.random.default_rng(0)
    qpos = np.tile(mjm.qpos0, (NWORLD, 1)) + 0.3 * rng.standard_normal((NWORLD, mjm.nq))
    qvel = rng.standard_normal((NWORLD, mjm.nv))
    with wp.ScopedDevice("cpu"):
        m = mjw.put_model(mjm)
        d = mjw.make_data(mjm, nworld=NWORLD)
        d.qpos.assign(qpos.astype(np.float32))
        d.qvel.assign(qvel.astype(np.float32))
        with warp_tree.fused_tree_passes() if fused else contextlib.nullcontext():
            mjw.forward(m, d)
        return {name: getattr(d, name).numpy().copy() for name in FIELDS}


def test_fused_passes_match_mujoco_warps_own(model):
    ours, theirs = _forward(model, True), _forward(model, False)
    for name in FIELDS:
        scale = max(1.0, float(np.abs(theirs[name]).max()))
        np.testing.assert_allclose(ours[name], theirs[name], rtol=0, atol=1e-5 * scale,
                                   err_msg=name)
    # Non-trivial sums: the root of the arm carries its whole subtree, the sensor is live.
    assert np.abs(theirs["cfrc_int"][:, 1]).max() > 1.0
    assert np.abs(theirs["sensordata"]).max() > 1.0


def test_passes_are_restored_after_the_block_even_on_error():
    before = (smooth.com_pos, smooth.crb, smooth._rne_cfrc_backward)
    with pytest.raises(KeyError), warp_tree.fused_tree_passes():
        assert smooth.com_pos is warp_tree.com_pos
        raise KeyError("inside")
    assert (smooth.com_pos, smooth.crb, smooth._rne_cfrc_backward) == before


def test_missing_internals_are_named(monkeypatch):
    monkeypatch.delattr(smooth, "_cdof")
    with pytest.raises(RuntimeError, match=r"_cdof.*fused_tree=False"):
        warp_tree.check_supported()


def test_engine_rollout_matches_mujoco_with_fused_passes(model):
    """The whole rollout with the fused passes against MuJoCo C."""
    k, t = 2, 30
    engine = make_engine("warp", [model], k, t, 2, device="cpu", fused_tree=True)
    reference = make_engine("mujoco", [model], k, t, 2, nthread=1)
    assert engine.fused_tree
    state = State(qpos=model.qpos0.copy(), qvel=np.zeros(model.nv))
    controls = np.zeros((k, t, 0))
    try:
        traj, ref = engine.rollout(state, controls), reference.rollout(state, controls)
        np.testing.assert_allclose(np.asarray(traj.qpos), ref.qpos, rtol=0, atol=1e-3)
        np.testing.assert_allclose(np.asarray(traj.qvel), ref.qvel, rtol=0, atol=2e-2)
        # The arm must really swing and the box fall for the comparison to mean anything.
        assert np.abs(ref.qpos[0, -1] - model.qpos0).max() > 0.05
    finally:
        engine.close()
        reference.close()


def test_fused_tree_must_be_a_bool(model):
    with pytest.raises(ValueError, match="fused_tree must be True or False, got 'yes'"):
        make_engine("warp", [model], 1, 1, 1, device="cpu", fused_tree="yes")
