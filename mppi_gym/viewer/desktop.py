"""The desktop option: MuJoCo's own viewer (``mujoco.viewer.launch_passive``) on the world.

The world is stepped here, by MPPI, at most as fast as its control step; each plan's traces
are drawn into the viewer's user scene as lines (the weighted mean orange, the best rollout
magenta, the rollouts grey, as many as fit). Keys: space pauses and resumes, the right arrow
steps once while paused, backspace starts the next episode. Needs a display.
"""

from __future__ import annotations

import os
import sys
import threading
import time
from collections.abc import Mapping
from typing import Any

import mujoco
import numpy as np

from mppi_gym.viewer.traces import PlanTraces, TraceSource
from mppi_gym.viewer.web_scene import BEST_COLOR, MEAN_COLOR

__all__ = ["check_display", "draw_traces", "run_desktop"]

KEY_SPACE, KEY_RIGHT, KEY_BACKSPACE = 32, 262, 259  # GLFW key codes


def check_display() -> None:
    """Raise RuntimeError where no window can open (Linux without DISPLAY or WAYLAND_DISPLAY)."""
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                 or os.environ.get("WAYLAND_DISPLAY")):
        raise RuntimeError("--desktop opens a window, and there is no display (DISPLAY is "
                           "unset); use the web viewer (without --desktop), or run under "
                           "a display such as xvfb-run")


def _rgba(rgb: tuple[int, int, int], alpha: float = 1.0) -> np.ndarray:
    return np.array([*(c / 255 for c in rgb), alpha], dtype=np.float32)


def draw_traces(scene: mujoco.MjvScene, traces: PlanTraces) -> int:
    """Replace ``scene``'s geoms (a viewer's ``user_scn``) with the plan's traces: the mean and
    best paths first, then whole rollouts while they fit in ``scene.maxgeom``. Returns how
    many rollouts were drawn."""
    scene.ngeom = 0
    identity = np.eye(3).ravel()

    def line(a: np.ndarray, b: np.ndarray, rgba: np.ndarray, width: float) -> None:
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3),
                            identity, rgba)
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, width, a, b)
        scene.ngeom += 1

    steps = traces.points.shape[1] - 1
    for path, color in ((traces.mean, MEAN_COLOR),
                        (None if traces.best is None else traces.points[traces.best],
                         BEST_COLOR)):
        if path is not None and scene.ngeom + steps <= scene.maxgeom:
            for t in range(steps):
                line(path[t], path[t + 1], _rgba(color), 4.0)
    grey = _rgba((150, 150, 150), 0.5)
    drawn = 0
    for rollout in traces.points:
        if scene.ngeom + steps > scene.maxgeom:
            break
        for t in range(steps):
            line(rollout[t], rollout[t + 1], grey, 1.0)
        drawn += 1
    return drawn


class _Window:
    """A passive viewer and its thread: closing joins the thread, since a viewer thread still
    tearing down when the interpreter exits crashes it (seen under Xvfb)."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, key: Any,
                 camera: Mapping[str, Any]) -> None:
        import mujoco.viewer

        before = set(threading.enumerate())
        self.handle = mujoco.viewer.launch_passive(model, data, key_callback=key)
        self.threads = [t for t in threading.enumerate() if t not in before]
        with self.handle.lock():  # the task's default camera (Task.camera), as the world's
            for name, value in camera.items():
                if name in ("distance", "elevation", "azimuth"):
                    setattr(self.handle.cam, name, float(value))
                elif name == "lookat":
                    self.handle.cam.lookat[:] = value

    def close(self) -> None:
        self.handle.close()
        for thread in self.threads:
            thread.join(timeout=5.0)


def run_desktop(env: Any, agent: Any, seed: int = 0, trace: str | None = None,
                max_steps: int | None = None) -> None:
    """MPPI on ``env`` in MuJoCo's passive viewer until its window is closed (or
    ``max_steps`` world steps). A world that swaps its model at reset (``randomize_world``)
    gets a new window."""
    check_display()
    world, task = env.unwrapped, env.unwrapped.task
    source = TraceSource(task, trace)
    state = {"paused": False, "steps": 0, "reset": False}
    lock = threading.Lock()

    def key(code: int) -> None:
        with lock:
            if code == KEY_SPACE:
                state["paused"] = not state["paused"]
            elif code == KEY_RIGHT:
                state["steps"] += 1
            elif code == KEY_BACKSPACE:
                state["reset"] = True

    episode, steps, planned = 0, 0, False
    obs, _ = env.reset(seed=seed)
    agent.reset()
    window = _Window(world.model, world.data, key, task.camera)
    handle = window.handle
    try:
        while handle.is_running() and (max_steps is None or steps < max_steps):
            start = time.perf_counter()
            if not planned:  # the plan of the current state, drawn with it
                action = agent.act(obs)
                with handle.lock():
                    draw_traces(handle.user_scn, source.traces(task.split_obs(obs).qpos,
                                                               agent.last))
                planned = True
            handle.sync()
            with lock:
                go = not state["paused"] or state["steps"] > 0
                state["steps"] = max(0, state["steps"] - 1) if go else state["steps"]
                reset, state["reset"] = state["reset"], False
            if not go and not reset:
                time.sleep(0.02)
                continue
            model, done = world.model, reset
            if not reset:
                obs, _, terminated, truncated, _ = env.step(action)
                steps += 1
                done = terminated or truncated
            if done:
                episode += 1
                obs, _ = env.reset(seed=seed + episode)
                agent.reset()
                if world.model is not model:  # a new model: a new window for it
                    window.close()
                    window = _Window(world.model, world.data, key, task.camera)
                    handle = window.handle
            planned = False
            time.sleep(max(0.0, task.control_dt - (time.perf_counter() - start)))
    finally:
        window.close()
