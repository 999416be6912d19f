"""The live viewer (issue 15 item 3): what it draws of the world and of a plan, the page's
controls reaching the planner (a goal through ``TaskEnv.set_goal``, cost weights through
``apply_weights``), the ``view`` command and ``run --realtime --viewer``, and the web page in a
real headless Chromium driven by Playwright: the scene and K traces drawn, a goal typed into
the page planned for."""

from __future__ import annotations

import importlib.util
import os
import shutil
import socket
import sys
import threading
import time

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import mppi_gym
from mppi_gym.cli import main
from mppi_gym.viewer import (
    Controls,
    PoseReader,
    TraceSource,
    ViewSession,
    apply_weights,
    scene_shapes,
)
from mppi_gym.viewer.desktop import check_display, draw_traces
from mppi_gym.viewer.scene import geometry_signature

ID = "mppi_gym/PointNav-v0"
K = 32


@pytest.fixture(scope="module")
def world():
    env = gym.make(ID)
    env.reset(seed=0)
    yield env
    env.close()


@pytest.fixture(scope="module")
def agent(world):
    agent = mppi_gym.make_agent(world, engine="mujoco", num_samples=K)
    yield agent
    agent.close()


def test_the_world_is_drawn_from_its_geoms_and_sites_at_their_poses(world):
    obs, _ = world.reset(seed=0)
    model, data = world.unwrapped.model, world.unwrapped.data
    shapes = {s.name: s for s in scene_shapes(model)}
    obstacles = world.unwrapped.task.split_obs(obs).scene.reshape(5, 3)
    assert {f"geom/obstacle{i}" for i in range(5)} | {"geom/floor", "site/goal"} <= set(shapes)
    assert shapes["geom/floor"].kind == "plane" and shapes["geom/obstacle0"].static
    assert shapes["geom/obstacle3"].kind == "cylinder"
    assert shapes["geom/obstacle3"].size[0] == pytest.approx(obstacles[3, 2])  # its radius
    world.step(np.array([1.0, 0.5, 0.2]))
    listed = list(shapes.values())
    pos, quat = PoseReader(model).world_poses(listed, data)
    mujoco.mj_forward(model, data)  # the poses of the state after the step (mj_step's lag)
    for j, shape in enumerate(listed):
        xpos = data.geom_xpos if shape.source == "geom" else data.site_xpos
        xmat = data.geom_xmat if shape.source == "geom" else data.site_xmat
        expected = np.zeros(9)
        mujoco.mju_quat2Mat(expected, quat[j])
        assert np.allclose(pos[j], xpos[shape.index]) and np.allclose(expected, xmat[shape.index])


def test_hidden_and_transparent_shapes_are_left_out_and_edits_are_seen():
    model = mujoco.MjModel.from_xml_string("""
    <mujoco><asset><mesh name="tet" vertex="0 0 0 1 0 0 0 1 0 0 0 1"/></asset><worldbody>
      <geom name="shown" type="capsule" size="0.1 0.2"/>
      <geom name="collision" type="box" size="0.1 0.1 0.1" group="3"/>
      <geom name="clear" type="sphere" size="0.1" rgba="1 1 1 0"/>
      <geom name="tet" type="mesh" mesh="tet"/>
      <site name="marker" type="ellipsoid" size="0.1 0.2 0.3" pos="0 0 0.5"/>
    </worldbody></mujoco>""")
    shapes = {s.name: s for s in scene_shapes(model)}
    assert set(shapes) == {"geom/shown", "geom/tet", "site/marker"}
    assert shapes["geom/tet"].vertices.shape == (4, 3) and shapes["geom/tet"].faces.shape[1] == 3
    before = geometry_signature(model)
    model.site_pos[0] = (1.0, 2.0, 0.0)  # a moved marker is only posed again
    assert geometry_signature(model) == before
    pos, _ = PoseReader(model).poses([shapes["site/marker"]], np.zeros(model.nq))
    assert np.allclose(pos, [[1.0, 2.0, 0.0]])
    model.geom_size[0, 0] = 0.3  # a scene edit between episodes: the shapes are made again
    assert geometry_signature(model) != before


def test_traces_follow_the_first_framepos_sensor_from_the_observed_state(world, agent):
    obs, _ = world.reset(seed=1)
    agent.reset()
    agent.act(obs)
    task = world.unwrapped.task
    source = TraceSource(task)
    assert source.sensor == "robot_pos"  # PointNav's only framepos sensor
    qpos = task.split_obs(obs).qpos
    traces = source.traces(qpos, agent.last)
    horizon = agent.config.horizon
    assert traces.points.shape == (K, horizon + 1, 3)
    robot = world.unwrapped.data.site("robot").xpos
    assert np.allclose(traces.points[:, 0], robot)  # every trace starts at the robot
    assert np.allclose(traces.points[:, 1:], np.asarray(agent.last.rollouts.sensor("robot_pos")))
    weights, costs = np.asarray(agent.last.weights), np.asarray(agent.last.costs)
    assert np.allclose(traces.mean, np.einsum("k,ktd->td", weights / weights.sum(),
                                              traces.points))
    assert traces.best == int(np.argmin(costs))
    segments = traces.segments()
    assert segments.shape == (K * horizon, 2, 3)
    assert np.allclose(segments[horizon], [traces.points[1, 0], traces.points[1, 1]])
    colors = traces.segment_colors().reshape(K, horizon, 2, 3)
    assert (colors[int(np.argmax(weights))] == (30, 90, 230)).all()  # the heaviest stands out


def test_the_traced_sensor_can_be_chosen_and_a_wrong_one_is_named():
    task = mppi_gym.make_task("mppi_gym/PandaPush-v0")
    assert TraceSource(task).sensor == "ee_pos"
    assert TraceSource(task, "object_pos").sensor == "object_pos"
    task.viewer_trace = "object_pos"  # a task may name its tracked point
    assert TraceSource(task).sensor == "object_pos"
    with pytest.raises(ValueError, match="its framepos sensors: ee_pos, object_pos"):
        TraceSource(task, "object_quat")


def test_set_goal_moves_the_goal_the_world_measures_and_the_planner_sees():
    env = gym.make(ID)
    with pytest.raises(gym.error.ResetNeeded):
        env.unwrapped.set_goal([1.0, 1.0])
    env.reset(seed=3)
    world, task = env.unwrapped, env.unwrapped.task
    obs = world.set_goal([1.0, -2.0])
    assert np.allclose(task.split_obs(obs).goal, [1.0, -2.0])
    assert np.allclose(world.model.site("goal").pos[:2], [1.0, -2.0])  # the marker moved
    obs, _, _, _, info = env.step(np.zeros(3))
    assert np.allclose(task.split_obs(obs).goal, [1.0, -2.0])
    assert info["goal_distance"] == pytest.approx(np.linalg.norm(obs[:2] - [1.0, -2.0]))
    for bad, error in (([1.0], ValueError), ([np.nan, 0.0], ValueError), ("up", TypeError)):
        with pytest.raises(error):
            world.set_goal(bad)
    obs, *_ = env.step(np.zeros(3))
    assert np.allclose(task.split_obs(obs).goal, [1.0, -2.0])  # unchanged
    env.close()


def test_new_weights_reach_the_jitted_planner_and_the_world():
    env = gym.make(ID)
    obs, _ = env.reset(seed=4)
    agent = mppi_gym.make_agent(env, engine="mujoco", num_samples=16)
    task = env.unwrapped.task
    agent.act(obs)
    before = np.asarray(agent.last.costs).copy()
    with pytest.raises(ValueError, match="no numeric weight 'speed'"):
        apply_weights([task], {"speed": 1.0})
    with pytest.raises(ValueError, match="finite"):
        apply_weights([task], {"goal": float("inf")})
    assert task.weights == task.Weights()  # nothing changed
    new = apply_weights([task, agent.task], {"goal": 2.0, "collision": 20.0})
    assert task.weights is new and new.goal == 2.0
    agent.reset()  # the same noise and warm start: only the weights differ
    agent.act(obs)
    assert np.allclose(np.asarray(agent.last.costs), 2 * before)  # every term is linear
    _, _, _, _, info = env.step(np.zeros(3))
    assert info["cost_goal"] == pytest.approx(2 * info["goal_distance"], rel=1e-5)
    agent.close()
    env.close()


def test_controls_hand_requests_to_the_loop_once():
    controls = Controls(paused=True)
    assert not controls.may_step(timeout=0.0)
    controls.request_step()
    assert controls.may_step(timeout=0.0) and not controls.may_step(timeout=0.0)
    controls.request_weights({"goal": 2})
    controls.request_weights({"collision": 3})
    assert controls.take_weights() == {"goal": 2.0, "collision": 3.0}
    assert controls.take_weights() is None
    controls.request_goal([1, 2])
    assert np.array_equal(controls.take_goal(), [1.0, 2.0]) and controls.take_goal() is None
    controls.set_paused(False)
    assert controls.may_step(timeout=0.0)
    controls.stop()
    assert not controls.may_step(timeout=0.0)


def test_the_desktop_viewer_draws_what_fits_and_wants_a_display(world, agent, monkeypatch):
    obs, _ = world.reset(seed=0)
    agent.act(obs)
    traces = TraceSource(world.unwrapped.task).traces(obs[:3], agent.last)
    horizon = agent.config.horizon
    scene = mujoco.MjvScene(world.unwrapped.model, maxgeom=5 * horizon)
    assert draw_traces(scene, traces) == 3  # mean and best first, then whole rollouts
    assert scene.ngeom == 5 * horizon
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    with pytest.raises(RuntimeError, match="no display"):
        check_display()


@pytest.fixture
def busy_port():
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        sock.listen()
        yield sock.getsockname()[1]


def test_view_and_run_viewer_refuse_bad_input_before_any_work(capsys, busy_port, monkeypatch):
    cases = [
        (["view", "mppi_gym/Nope-v0"], "Nope"),
        (["view", ID, "--port", str(busy_port)], f"127.0.0.1:{busy_port}"),
        (["view", ID, "--desktop"], "no display"),
        (["run", ID, "--viewer"], "--viewer applies with --realtime"),
        (["run", ID, "--realtime", "--viewer-port", "0"], "--viewer-port only applies"),
        (["run", ID, "--realtime", "--viewer", "--viewer-port", str(busy_port)], "cannot serve"),
    ]
    if importlib.util.find_spec("viser") is None:  # .[dev] alone: the viewer extra is named
        cases = [(a, "pip install -e '.[viewer]'") if str(busy_port) in a else (a, m)
                 for a, m in cases]
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    for argv, message in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.startswith("error: ") and message in err and len(err.splitlines()) == 1
    for port in ("70000", "-1", "http"):
        with pytest.raises(SystemExit) as stop:
            main(["view", ID, "--port", port])
        assert stop.value.code == 2 and "--port" in capsys.readouterr().err
    monkeypatch.setitem(sys.modules, "viser", None)  # not installed
    assert main(["view", ID, "--port", "0"]) == 2
    assert "pip install -e '.[viewer]'" in capsys.readouterr().err


def test_view_serves_a_page_and_steps(capsys):
    pytest.importorskip("viser")
    code = main(["view", ID, "--engine", "mujoco", "--samples", "16", "--port", "0",
                 "--steps", "3"])
    assert code == 0
    assert capsys.readouterr().out.strip().startswith("http://127.0.0.1:")


def test_the_live_plots_count_plans_on_their_x_axis_not_dates(world, agent):
    """uPlot takes an x scale for UNIX time unless told otherwise (plan numbers read as
    12:10am 1/1/70): every plot's x scale is plain numbers, its x axis labelled with plans,
    and the x values the page gets are the plan numbers."""
    pytest.importorskip("viser")
    from mppi_gym.viewer.web import PLOTS, WebViewer

    viewer = WebViewer(agent.task, port=0)
    try:
        assert set(viewer.plots) == {key for key, _ in PLOTS}
        for key, plot in viewer.plots.items():
            assert plot.scales is not None and plot.scales["x"]["time"] is False, key
            assert plot.axes is not None and "plan" in plot.axes[0]["label"], key
        obs, _ = world.reset(seed=0)
        qpos = agent.task.split_obs(obs).qpos
        for _ in range(3):
            agent.act(obs)
            viewer.show_plan(qpos, agent.last, force=True)
        for plot in viewer.plots.values():
            np.testing.assert_array_equal(plot.data[0], [1.0, 2.0, 3.0])
    finally:
        viewer.close()


def test_run_realtime_viewer_shows_the_plans_and_moves_the_goal(capsys):
    pytest.importorskip("viser")
    from mppi_gym.realtime import AgentPlanner, RealtimeLoop
    from mppi_gym.viewer.session import RealtimeViewer
    from mppi_gym.viewer.web import WebViewer

    env = gym.make(ID, max_episode_steps=40)
    agent = mppi_gym.make_agent(env, engine="mujoco", num_samples=K)
    viewer = WebViewer(agent.task, port=0, realtime=True)
    try:
        assert viewer.pause.disabled and viewer.step.disabled  # the clock runs on
        hooks = RealtimeViewer(env, agent, viewer)
        loop = RealtimeLoop(env, AgentPlanner(agent))
        hooks.attach(loop)
        viewer.controls.request_goal([-1.0, 0.5])  # applied after the first world step
        (record,) = loop.run(episodes=1, seed=0)
        assert np.allclose(hooks.plans.last.goal, [-1.0, 0.5])  # later plans planned for it
        rollouts = viewer.drawer.plan_node("rollouts")
        assert rollouts.points.shape == (K * agent.config.horizon, 2, 3)
        assert viewer.drawer.world_updates == record.steps  # drawn after every step
    finally:
        viewer.close()
        agent.close()
        env.close()
    # ... and the command: --viewer prints the page's URL and runs as usual
    assert main(["run", ID, "--realtime", "--viewer", "--viewer-port", "0", "--engine",
                 "mujoco", "--samples", "16", "--episodes", "1", "--env-kwarg",
                 "max_episode_steps=5"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("http://127.0.0.1:") and "in real time" in out


# --------------------------------------------------------------------------- the browser

# Counts what the page asks WebGL to draw: instanced draws by instance count (viser draws a
# line-segments node as one instanced draw of its segments), and, per frame (three.js clears
# before each), the plain draws by vertex count; ``most`` keeps each one's largest frame.
DRAW_COUNTER = """
(() => {
  const seen = {instances: {}, frame: {}, most: {}};
  window.__mppiDraws = seen;
  const count = (key) => {
    seen.frame[key] = (seen.frame[key] || 0) + 1;
    seen.most[key] = Math.max(seen.most[key] || 0, seen.frame[key]);
  };
  for (const ctx of [window.WebGL2RenderingContext, window.WebGLRenderingContext]) {
    if (!ctx) continue;
    const proto = ctx.prototype;
    for (const name of ["drawElementsInstanced", "drawArraysInstanced"]) {
      const orig = proto[name];
      if (!orig) continue;
      proto[name] = function (...args) {
        const n = args[args.length - 1];
        seen.instances[n] = (seen.instances[n] || 0) + 1;
        return orig.apply(this, args);
      };
    }
    const elements = proto.drawElements, arrays = proto.drawArrays, clear = proto.clear;
    proto.drawElements = function (...args) {
      count("all"); count(args[1]); return elements.apply(this, args);
    };
    proto.drawArrays = function (...args) {
      count("all"); count(args[2]); return arrays.apply(this, args);
    };
    proto.clear = function (...args) { seen.frame = {}; return clear.apply(this, args); };
  }
})();
"""
# Indices three.js draws for viser's shapes: a cylinder of 32 sides (32 x 6 on the side, 32 x 3
# on each cap) and a box (6 faces x 2 triangles).
CYLINDER_INDICES, BOX_INDICES = 384, 36


def field(label: str) -> str:
    """XPath of the page's input labelled ``label`` (the nearest one after its label)."""
    return f"//*[normalize-space(text())='{label}']/ancestor::div[.//input][1]//input"


def wait_until(condition, timeout: float = 60.0) -> bool:
    """Whether ``condition()`` came true within ``timeout`` seconds (polled)."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


def chromium() -> str:
    """A Chromium for Playwright to drive: Debian's (apt-get install chromium) or one that
    ``playwright install chromium`` fetched; else the test skips, saying so."""
    pytest.importorskip("playwright.sync_api",
                        reason="playwright is not installed (pip install -e '.[dev]')")
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        path = shutil.which(name)
        if path:
            return path
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        path = p.chromium.executable_path
    if path and os.path.exists(path):
        return path
    pytest.skip("no Chromium to drive: apt-get install chromium (Debian), or "
                "python -m playwright install chromium")


def test_the_page_draws_the_scene_and_traces_and_its_goal_and_weights_reach_the_planner(
        world, agent):
    pytest.importorskip("viser")
    executable = chromium()
    from playwright.sync_api import sync_playwright

    from mppi_gym.viewer.web import WebViewer

    viewer = WebViewer(agent.task, Controls(paused=True), port=0, shadows=False)
    session = ViewSession(world, agent, viewer, seed=0)
    errors: list[BaseException] = []

    def run() -> None:
        try:
            session.run()
        except BaseException as err:  # handed to the test below
            errors.append(err)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    horizon = agent.config.horizon
    try:
        first = session.plans.wait_for(1, timeout=120)
        assert first is not None, errors
        # Server side: one node per shape, the K traces (K T segments), mean and best.
        drawn = viewer.drawer
        assert len(drawn.nodes) == len(drawn.shapes) >= 10
        assert drawn.plan_node("rollouts").points.shape == (K * horizon, 2, 3)
        assert drawn.plan_node("mean").points.shape == (horizon, 2, 3)
        assert drawn.plan_node("best").points.shape == (horizon, 2, 3)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=executable, headless=True, args=[
                "--use-angle=swiftshader", "--enable-unsafe-swiftshader"])
            page = browser.new_page(viewport={"width": 900, "height": 700})
            page.set_default_timeout(120_000)  # a busy two-core machine renders slowly
            page.add_init_script(DRAW_COUNTER)
            page.goto(viewer.url)
            # The page drew the K traces (one instanced draw of K T segments) and, in one
            # frame, every cylinder and box of the world and a draw per shape.
            kinds = [shape.kind for shape in drawn.shapes]
            page.wait_for_function(
                f"(window.__mppiDraws.instances[{K * horizon}] || 0) > 0"
                f" && window.__mppiDraws.most.all >= {len(drawn.shapes)}"
                f" && window.__mppiDraws.most[{CYLINDER_INDICES}] >= {kinds.count('cylinder')}"
                f" && window.__mppiDraws.most[{BOX_INDICES}] >= {kinds.count('box')}")
            assert kinds.count("cylinder") >= 6  # PointNav: five obstacles and the goal
            assert page.evaluate(f"window.__mppiDraws.instances[{horizon}]") >= 1  # mean, best
            # A new goal typed into the page and set: the next plan is made for it.
            goal = np.round(first.goal + np.array([0.5, -0.25]), 3)
            for i, value in enumerate(goal):
                page.locator(f"xpath={field(f'goal[{i}]')}").fill(f"{value:.3f}")
            assert wait_until(lambda: np.allclose([h.value for h in viewer.goal_inputs], goal))
            page.get_by_role("button", name="Set goal").click(force=True)
            after = session.plans.wait_for(first.seq + 1, timeout=60)
            assert after is not None, errors
            assert np.allclose(after.goal, goal) and not np.allclose(after.goal, first.goal)
            assert np.allclose(world.unwrapped.model.site("goal").pos[:2], goal)
            marker = [s.name for s in drawn.shapes].index("site/goal")
            assert np.allclose(drawn.nodes[marker].position[:2], goal)  # moved in the scene
            assert after.step == first.step == 0  # paused: planned again, no step taken
            # Step (while paused) moves the world exactly one step and plans again.
            page.get_by_role("button", name="Step").click(force=True)
            stepped = session.plans.wait_for(after.seq + 1, timeout=60)
            assert stepped is not None and stepped.step == 1 and session.steps == 1
            assert np.allclose(stepped.goal, goal)
            # New cost weights from the page: the next plan is made (and compiled) with them.
            page.locator(f"xpath={field('goal')}").fill("2.5")
            assert wait_until(lambda: viewer.weight_inputs["goal"].value == 2.5)
            page.get_by_role("button", name="Apply weights").click(force=True)
            weighted = session.plans.wait_for(stepped.seq + 1, timeout=60)
            assert weighted is not None and agent.task.weights.goal == 2.5
            assert world.unwrapped.task.weights is agent.task.weights  # the world's too
            browser.close()
    finally:
        viewer.controls.stop()
        thread.join(timeout=30)
        viewer.close()
    assert not errors, errors
