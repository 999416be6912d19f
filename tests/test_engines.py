"""Engines: the MuJoCo C reference, MJX equivalence, variants per rollout, bad input."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from conftest import pusher_controls, pusher_state

from mppi_gym.bench.equivalence import check_engine, compare
from mppi_gym.engines import State, make_engine, resolve_engine
from mppi_gym.randomization import Randomization, make_variants
from mppi_gym.settings import MjxSettings, MujocoSettings

K, T, SUBSTEPS = 4, 12, 2


def step_by_hand(model: mujoco.MjModel, controls: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(T, nq) qpos and (T, nsensordata) sensors from plain mj_step, the ground truth: the
    sensors of step t are read by mj_forward at the state control t reached, with the control
    that comes next applied (the last one held)."""
    data = mujoco.MjData(model)
    qpos, sens = [], []
    for t, u in enumerate(controls):
        data.ctrl[:] = u
        for _ in range(SUBSTEPS):
            mujoco.mj_step(model, data)
        qpos.append(data.qpos.copy())
        data.ctrl[:] = controls[min(t + 1, len(controls) - 1)]
        mujoco.mj_forward(model, data)
        sens.append(data.sensordata.copy())
    return np.array(qpos), np.array(sens)


def test_mujoco_engine_matches_mj_step(pusher_model):
    engine = make_engine("mujoco", [pusher_model], K, T, SUBSTEPS)
    controls = pusher_controls(K, T)
    traj = engine.rollout(pusher_state(pusher_model), controls)
    assert traj.qpos.shape == (K, T, pusher_model.nq)
    assert traj.qvel.shape == (K, T, pusher_model.nv)
    assert traj.sensordata.shape == (K, T, pusher_model.nsensordata)
    for k in range(K):
        qpos, sens = step_by_hand(pusher_model, controls[k])
        np.testing.assert_allclose(traj.qpos[k], qpos, atol=1e-12)
        np.testing.assert_allclose(traj.sensordata[k], sens, atol=1e-9)
    # Sample 0 drives into the box and must see the contact.
    assert traj.sensor("box_contact")[0, :, 0].max() == 1.0
    engine.close()


def test_each_rollout_uses_its_variant(pusher_spec):
    variants = make_variants(pusher_spec, Randomization(body_mass={"box": 0.6}), 2, seed=3)
    assert variants[0].body_mass[2] != variants[1].body_mass[2]
    engine = make_engine("mujoco", variants, 4, T, SUBSTEPS, MujocoSettings(nthread=2))
    push = np.tile(pusher_controls(1, T), (4, 1, 1))  # the same push in every rollout
    traj = engine.rollout(pusher_state(variants[0]), push)
    box_x = traj.sensor("box_pos")[:, -1, 0]
    # Rollouts 0 and 2 share variant 0, 1 and 3 share variant 1: same box, same motion.
    assert box_x[0] == pytest.approx(box_x[2], abs=1e-12)
    assert box_x[1] == pytest.approx(box_x[3], abs=1e-12)
    assert abs(box_x[0] - box_x[1]) > 1e-4
    for k in (0, 1):
        qpos, _ = step_by_hand(variants[k], push[k])
        np.testing.assert_allclose(traj.qpos[k], qpos, atol=1e-12)


def test_a_rollout_budget_rolls_out_slices_while_they_fit(pusher_model):
    controls = pusher_controls(8, T)
    state = pusher_state(pusher_model)
    plain = make_engine("mujoco", [pusher_model], 8, T, SUBSTEPS)
    expected = np.array(plain.rollout(state, controls).qpos)
    assert plain.rollout(state, controls).rolled is None
    ample = make_engine("mujoco", [pusher_model], 8, T, SUBSTEPS,
                        MujocoSettings(budget_ms=1e6, chunks=4))
    traj = ample.rollout(state, controls)
    assert traj.rolled.all()
    np.testing.assert_array_equal(traj.qpos, expected)
    # No thread's second slice fits a budget its first has used up: each of the two threads
    # rolls out one slice of two samples.
    short = make_engine("mujoco", [pusher_model], 8, T, SUBSTEPS,
                        MujocoSettings(budget_ms=1e-6, chunks=4, nthread=2))
    # Fresh buffers hold zeros (time 0 where a step's time is due): no divergence either.
    assert not short.rollout(state, controls[::-1]).diverged.any()
    traj = short.rollout(state, controls)  # rows 2-7 now hold the reversed controls' states
    np.testing.assert_array_equal(traj.rolled, [True] * 4 + [False] * 4)
    np.testing.assert_array_equal(traj.qpos[:4], expected[:4])
    assert not traj.diverged.any()  # the stale rows are not reported as diverged
    for engine in (plain, ample, short):
        engine.close()


@pytest.mark.parametrize(("field", "value"), [("budget_ms", 0.0), ("budget_ms", float("nan")),
                                              ("chunks", 0)])
def test_bad_rollout_budgets_are_named(field, value):
    with pytest.raises(ValueError, match=f"MujocoSettings.{field} must be a positive"):
        MujocoSettings(**{field: value})


@pytest.fixture(scope="module")
def mjx_pair():
    from conftest import PUSHER_XML

    model = mujoco.MjModel.from_xml_string(PUSHER_XML)
    reference = make_engine("mujoco", [model], K, T, SUBSTEPS)
    mjx = make_engine("mjx", [model], K, T, SUBSTEPS)
    return model, reference, mjx


def test_mjx_matches_mujoco(mjx_pair):
    """Same state and controls -> the same trajectories, within float32 tolerances.

    Tolerances: positions 1e-4 m and velocities 1e-3 m/s over 0.24 s with a pushing contact
    (MJX runs in float32; measured 3e-7 m and 1e-5 m/s on this model), contact flags exact.
    """
    model, reference, mjx = mjx_pair
    controls = pusher_controls(K, T, seed=1)
    state = pusher_state(model)
    a = reference.rollout(state, controls)
    b = mjx.rollout(state, controls)
    result = compare(b, a, {"qpos": 1e-4, "qvel": 1e-3}, relative=())
    assert result["worlds_within_tol"] == 1.0, result
    np.testing.assert_allclose(np.asarray(b.sensor("tip_pos")), a.sensor("tip_pos"), atol=1e-4)
    np.testing.assert_array_equal(np.asarray(b.sensor("box_contact"))[..., 0],
                                  a.sensor("box_contact")[..., 0])
    # The box really was pushed in sample 0 in both engines.
    assert a.sensor("box_pos")[0, -1, 0] > 0.3


def test_mjx_passes_the_bench_equivalence_check(mjx_pair):
    """What ``mppi-gym bench`` checks on a GPU: distinct worlds, and a second call with new
    controls that still matches (and differs from the first).

    The check lets 5 % of the worlds diverge (chaotic contacts part float32 from float64); with
    K = 4 one such world is 25 %. Seed 0's controls have none; seed 4's tumble the box in one
    world, where the engines end 2 cm apart.
    """
    model, reference, mjx = mjx_pair
    result = check_engine(mjx, reference, pusher_state(model), seed=0)
    assert result["passed"], result["failures"]
    assert result["first"]["worlds_within_tol"] == result["second"]["worlds_within_tol"] == 1.0


def test_mjx_samples_follow_their_own_controls(mjx_pair):
    model, _, mjx = mjx_pair
    controls = pusher_controls(K, T, seed=2)
    traj = mjx.rollout(pusher_state(model), controls)
    finals = np.asarray(traj.qpos)[:, -1, :2]
    assert len({tuple(np.round(f, 4)) for f in finals}) == K


def _first_contact(flags: np.ndarray) -> int:
    return int(np.argmax(flags > 0)) if np.any(flags > 0) else len(flags)


def test_scene_edits_reach_every_engine(mjx_pair):
    """Thinning the box (a scene edit) delays the push's first contact in both engines."""
    model, reference, mjx = mjx_pair
    box = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "box")
    controls = pusher_controls(K, T)
    before = _first_contact(reference.rollout(pusher_state(model), controls)
                            .sensor("box_contact")[0, :, 0])

    def thickness(half_x: float):
        size = np.array([[half_x, 0.1, 0.1]])
        aabb = np.array([[0.0, 0.0, 0.0, half_x, 0.1, 0.1]])
        return {"geom_size": (np.array([box]), size),
                "geom_rbound": (np.array([box]), np.linalg.norm(size, axis=1)),
                "geom_aabb": (np.array([box]), aabb)}

    try:
        for engine in (reference, mjx):
            engine.set_fields(thickness(0.04))
        a = reference.rollout(pusher_state(model), controls)
        b = mjx.rollout(pusher_state(model), controls)
        assert _first_contact(a.sensor("box_contact")[0, :, 0]) > before
        np.testing.assert_array_equal(np.asarray(b.sensor("box_contact"))[..., 0],
                                      a.sensor("box_contact")[..., 0])
        np.testing.assert_allclose(np.asarray(b.qpos), a.qpos, atol=1e-4)
    finally:
        for engine in (reference, mjx):
            engine.set_fields(thickness(0.1))
    with pytest.raises(ValueError, match="no field"):
        mjx.set_fields({"geom_nonsense": (np.array([0]), np.array([0.0]))})


def test_geom_offset_edits_clear_the_sameframe_shortcut(pusher_model):
    from mppi_gym.engines.model_edits import apply_edits

    box = mujoco.mj_name2id(pusher_model, mujoco.mjtObj.mjOBJ_GEOM, "box")
    assert pusher_model.geom_sameframe[box] != 0  # compiled: geom frame == body frame
    apply_edits(pusher_model, {"geom_pos": (np.array([box]), np.array([[0.0, 0.3, 0.0]]))})
    data = mujoco.MjData(pusher_model)
    mujoco.mj_forward(pusher_model, data)
    np.testing.assert_allclose(data.geom_xpos[box], data.xpos[2] + [0.0, 0.3, 0.0], atol=1e-12)


def test_bad_engine_inputs(pusher_model):
    with pytest.raises(ValueError, match="unknown engine 'bullet'"):
        resolve_engine("bullet")
    with pytest.raises(ValueError, match="num_samples must be >= 1"):
        make_engine("mujoco", [pusher_model], 0, T)
    with pytest.raises(ValueError, match="horizon must be >= 1"):
        make_engine("mujoco", [pusher_model], K, 0)
    with pytest.raises(ValueError, match="at least one model variant"):
        make_engine("mujoco", [], K, T)
    engine = make_engine("mujoco", [pusher_model], K, T)
    with pytest.raises(ValueError, match=r"controls must have shape \(K, T, nu\)"):
        engine.rollout(pusher_state(pusher_model), np.zeros((K, T, 3)))
    with pytest.raises(ValueError, match="state must have qpos"):
        engine.rollout(State(np.zeros(3), np.zeros(8)), np.zeros((K, T, 2)))
    other = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
    with pytest.raises(ValueError, match="size signature"):
        make_engine("mujoco", [pusher_model, other], K, T)


def test_auto_engine_is_mujoco_without_gpu():
    from mppi_gym.engines import cuda_available

    assert resolve_engine("auto") == ("warp" if cuda_available() else "mujoco")


def test_primitive_geom_edits_match_the_compiler():
    """A resized geom gets the bounding radius and box MuJoCo would have compiled for it."""
    from mppi_gym.engines.model_edits import primitive_geom_edits

    def scene(sizes):
        geoms = "".join(
            f'<geom name="{kind}" type="{kind}" size="{s}" pos="{i} 0 1"/>'
            for i, (kind, s) in enumerate(sizes.items()))
        return mujoco.MjModel.from_xml_string(f"<mujoco><worldbody>{geoms}</worldbody></mujoco>")

    small = {"sphere": "0.1", "capsule": "0.1 0.2", "cylinder": "0.1 0.2",
             "box": "0.1 0.2 0.3", "ellipsoid": "0.1 0.2 0.3"}
    large = {"sphere": "0.4", "capsule": "0.3 0.5", "cylinder": "0.2 0.6",
             "box": "0.5 0.1 0.2", "ellipsoid": "0.3 0.2 0.4"}
    model, target = scene(small), scene(large)
    names = list(large)
    sizes = np.array([np.pad(np.array(large[n].split(), float), (0, 3 - len(large[n].split())))
                      for n in names])
    edits = primitive_geom_edits(model, names, target.geom_pos, sizes)
    from mppi_gym.engines.model_edits import apply_edits

    apply_edits(model, edits)
    np.testing.assert_allclose(model.geom_rbound, target.geom_rbound, rtol=1e-9)
    np.testing.assert_allclose(model.geom_aabb, target.geom_aabb, atol=1e-9)
    np.testing.assert_allclose(model.geom_size, target.geom_size, atol=1e-12)
    with pytest.raises(ValueError, match="no geom named"):
        primitive_geom_edits(model, ["nope"], np.zeros((1, 3)), np.ones((1, 3)))
    with pytest.raises(ValueError, match="sizes must be > 0"):
        primitive_geom_edits(model, ["sphere"], np.zeros((1, 3)), np.zeros((1, 3)))


def test_mjx_solver_overrides_reach_the_engine_copies_only(pusher_model):
    from mppi_gym.engines.mjx import MjxEngine

    engine = MjxEngine([pusher_model], 2, 3, settings=MjxSettings(iterations=4, ls_iterations=6))
    assert (engine.mjx_model.opt.iterations, engine.mjx_model.opt.ls_iterations) == (4, 6)
    assert pusher_model.opt.iterations == 100  # the given model is left alone
    with pytest.raises(ValueError, match="iterations must be a positive int or None, got 0"):
        MjxEngine([pusher_model], 2, 3, settings=MjxSettings(iterations=0))
    with pytest.raises(TypeError, match="the 'mjx' engine takes MjxSettings, got MujocoSettings"):
        MjxEngine([pusher_model], 2, 3, settings=MujocoSettings())


# A mobile model: the differential-drive robot (wheels on the floor through friction, casters
# frictionless, condim 1) drives into a free ball (a ball: MJX's box-box contacts between the
# chassis and a box part from MuJoCo C's at the first touch). MJX: pyramidal cones (it has no
# condim 1 with elliptic ones); Warp: elliptic cones (its pyramids take other tangent frames
# than MuJoCo C's, see DESIGN.md).
MOBILE_T = 15


def _mobile_model(cone: str) -> mujoco.MjModel:
    from mppi_gym.robots import attach_robot
    from mppi_gym.robots.mobile import COLLISION, diff_drive_spec

    scene = mujoco.MjSpec.from_string(f"""
<mujoco model="mobile">
  <option timestep="0.02" integrator="implicitfast" cone="{cone}"/>
  <worldbody>
    <geom name="floor" type="plane" size="3 3 0.1" contype="{COLLISION['floor'][0]}"
          conaffinity="{COLLISION['floor'][1]}"/>
    <body name="box" pos="0.45 0 0.12">
      <freejoint/>
      <geom name="box" type="sphere" size="0.12" mass="1"
            contype="{COLLISION['body'][0]}" conaffinity="{COLLISION['body'][1]}"/>
    </body>
  </worldbody>
  <sensor>
    <framepos name="ball_pos" objtype="xbody" objname="box"/>
    <framepos name="robot_pos" objtype="site" objname="robot/center"/>
  </sensor>
</mujoco>""")
    attach_robot(scene, diff_drive_spec(), prefix="robot/")
    return scene.compile()


def _mobile_start(model: mujoco.MjModel) -> State:
    """At rest on its wheels and casters (settled for 0.5 s), so both engines start alike."""
    data = mujoco.MjData(model)
    mujoco.mj_step(model, data, 25)
    return State(data.qpos.copy(), np.zeros(model.nv))


def _mobile_controls(model: mujoco.MjModel, k: int) -> np.ndarray:
    """(k, T, 2): world 0 pushes the ball straight ahead, slowly (a steady contact), the others
    drive and turn at random."""
    rng = np.random.default_rng(0)
    controls = np.stack([rng.uniform(0.3, 1.0, (k, MOBILE_T)),
                         rng.uniform(-1.0, 1.0, (k, MOBILE_T))], axis=-1)
    controls[0] = (0.6, 0.0)
    return controls


def _assert_mobile_matches(traj, ref, pos_tol: float, qpos_tol: float,
                           qvel_tol: float) -> None:
    """Robot and ball positions within ``pos_tol`` [m]; every qpos (wheel angles, the ball's
    spin) within ``qpos_tol`` and qvel within ``qvel_tol``, in every world."""
    result = compare(traj, ref, {"qpos": qpos_tol, "qvel": qvel_tol}, relative=())
    assert result["worlds_within_tol"] == 1.0, result
    # The robot drove (its wheels gripped) and pushed the ball in every world.
    assert ref.sensor("robot_pos")[:, -1, 0].min() > 0.08
    assert ref.sensor("ball_pos")[:, -1, 0].min() > 0.5
    for name in ("robot_pos", "ball_pos"):
        np.testing.assert_allclose(np.asarray(traj.sensor(name)), ref.sensor(name),
                                   atol=pos_tol, err_msg=name)


def test_mjx_matches_mujoco_on_a_mobile_robot():
    """Wheels on the floor and a free ball: MJX (float32) follows MuJoCo C.

    Over 0.6 s of driving and pushing, measured: robot and ball within 7e-3 m, wheel angles
    within 0.06 rad, velocities within 0.9 (the ball's spin): where the wheels slip
    (pyramidal friction) float32 parts from float64 more than on the pusher above."""
    model = _mobile_model("pyramidal")
    k = 4
    reference = make_engine("mujoco", [model], k, MOBILE_T, SUBSTEPS)
    mjx = make_engine("mjx", [model], k, MOBILE_T, SUBSTEPS)
    state, controls = _mobile_start(model), _mobile_controls(model, k)
    _assert_mobile_matches(mjx.rollout(state, controls), reference.rollout(state, controls),
                           pos_tol=2e-2, qpos_tol=0.15, qvel_tol=2.0)


def test_warp_matches_mujoco_on_a_mobile_robot():
    """The same on MuJoCo Warp's CPU device (skipped without warp)."""
    pytest.importorskip("warp")
    pytest.importorskip("mujoco_warp")
    from mppi_gym.settings import WarpSettings

    model = _mobile_model("elliptic")
    k = 4
    reference = make_engine("mujoco", [model], k, MOBILE_T, SUBSTEPS)
    warp = make_engine("warp", [model], k, MOBILE_T, SUBSTEPS, WarpSettings(device="cpu"))
    try:
        state, controls = _mobile_start(model), _mobile_controls(model, k)
        _assert_mobile_matches(warp.rollout(state, controls),
                               reference.rollout(state, controls),
                               pos_tol=1e-3, qpos_tol=1e-2, qvel_tol=1e-1)
    finally:
        warp.close()
