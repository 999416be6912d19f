"""The web viewer: a viser server with the world in 3D, the plan's traces, live plots and controls.

The page (any browser, ``http://HOST:PORT``) shows the world's shapes, the K rollouts of the
newest plan as traces (:mod:`mppi_gym.viewer.web_scene`), plots of the plans' lowest cost,
eta and act time, and the controls: pause, step, a new episode, the goal's coordinates and
the task's cost weights. The page's callbacks only record requests in
:class:`~mppi_gym.viewer.controls.Controls`; the loop that owns the world applies them.
Needs the ``viewer`` extra (viser): ``pip install -e ".[viewer]"``.
"""

from __future__ import annotations

import collections
import contextlib
import io
import math
import socket
import threading
import time
from typing import Any

import numpy as np

from mppi_gym.tasks.base import Task
from mppi_gym.viewer.controls import Controls, weight_fields
from mppi_gym.viewer.traces import TraceSource
from mppi_gym.viewer.web_scene import SceneDrawer

__all__ = ["WebViewer", "check_port", "require_viser"]

PLOTS = (("min_cost", "lowest cost"), ("eta", "eta"), ("act_ms", "act time [ms]"))


def require_viser() -> Any:
    """The ``viser`` module, or an ImportError that says how to install it."""
    try:
        import viser
    except ImportError as err:
        raise type(err)(f"the web viewer needs viser ({err}); install the viewer extra: "
                        "pip install -e '.[viewer]'", name=err.name) from None
    return viser


def check_port(host: str, port: int) -> None:
    """Raise ValueError when ``port`` (1-65535, or 0 for any free one) cannot be served on
    ``host``: out of range, an unknown host, or already in use. (viser itself would quietly
    move to the next free port.)"""
    if not isinstance(port, int) or isinstance(port, bool) or not 0 <= port <= 65535:
        raise ValueError(f"port must be an integer in 0..65535 (0: any free port), got "
                         f"{port!r}")
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as err:
        raise ValueError(f"cannot serve on host {host!r}: {err}") from None
    family, _, _, _, address = infos[0]
    with socket.socket(family, socket.SOCK_STREAM) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind(address)
        except OSError as err:
            raise ValueError(f"cannot serve on {host}:{port}: {err.strerror or err} (another "
                             "server holds it? pick another --port, or 0 for any free one)"
                             ) from None


def _camera(task: Task) -> tuple[np.ndarray, np.ndarray]:
    """(position, look-at) of the task's default MuJoCo free camera."""
    cam = dict(task.camera)
    distance = float(cam.get("distance", 3.0))
    elevation = math.radians(float(cam.get("elevation", -30.0)))
    azimuth = math.radians(float(cam.get("azimuth", 135.0)))
    look_at = np.asarray(cam.get("lookat", np.zeros(3)), dtype=float)
    forward = np.array([math.cos(elevation) * math.cos(azimuth),
                        math.cos(elevation) * math.sin(azimuth), math.sin(elevation)])
    return look_at - distance * forward, look_at


class WebViewer:
    """A viser server showing one task's world and plans.

    Args:
        task: the planner's task (the goal's size, the cost weights, the traced sensor).
        controls: where the page's requests go (a new one by default).
        host, port: where to serve; port 0 takes any free one (:attr:`port` says which).
        trace: the ``framepos`` sensor whose path the traces follow (see
            :class:`~mppi_gym.viewer.traces.TraceSource`).
        realtime: the world runs on the wall clock (``run --realtime``): pause, step and
            new episode are disabled.
        history: how many plans the plots show.
        shadows: the default lights cast shadows (off: cheaper, e.g. for software WebGL).

    Raises:
        ImportError: viser is not installed. ValueError: a bad or busy port, an unknown
            traced sensor.
    """

    def __init__(self, task: Task, controls: Controls | None = None, *,
                 host: str = "127.0.0.1", port: int = 8080, trace: str | None = None,
                 realtime: bool = False, history: int = 300, shadows: bool = True) -> None:
        viser = require_viser()
        self.traces = TraceSource(task, trace)
        check_port(host, port)
        self.task = task
        self.controls = controls if controls is not None else Controls()
        with contextlib.redirect_stdout(io.StringIO()):  # viser's banner: we print the URL
            self.server = viser.ViserServer(host=host, port=port, verbose=False,
                                            label="mppi_gym")
        self.host = host
        self.port = int(self.server.get_port())
        self.drawer = SceneDrawer(self.server)
        self._history: collections.deque[tuple[float, ...]] = collections.deque(
            maxlen=history)
        self._plans = 0
        self._last_plot = -math.inf
        self._status: dict[str, str] = {}
        self._lock = threading.Lock()
        position, look_at = _camera(task)
        self.server.initial_camera.position = position
        self.server.initial_camera.look_at = look_at
        self.server.scene.configure_default_lights(cast_shadow=shadows)
        self._build_gui(realtime)

    @property
    def url(self) -> str:
        """Where to open the page."""
        host = "localhost" if self.host in ("0.0.0.0", "::", "") else self.host
        return f"http://{host}:{self.port}"

    # ------------------------------------------------------------------ the page

    def _build_gui(self, realtime: bool) -> None:
        gui, controls = self.server.gui, self.controls
        self.status = gui.add_markdown("starting...")
        with gui.add_folder("Run"):
            self.pause = gui.add_checkbox("Pause", controls.paused, disabled=realtime,
                                          hint="the world waits; Step moves it one step")
            self.step = gui.add_button("Step", disabled=realtime)
            self.reset = gui.add_button("New episode", disabled=realtime)
        if realtime:
            gui.add_markdown("*Real time: the world's clock does not pause.*")

        @self.pause.on_update
        def _(event: Any) -> None:
            if event.client is not None:  # not our own update
                controls.set_paused(bool(self.pause.value))

        self.step.on_click(lambda _: controls.request_step())
        self.reset.on_click(lambda _: controls.request_reset())
        with gui.add_folder("Goal"):
            self.goal_inputs = [gui.add_number(f"goal[{i}]", 0.0, step=0.001)
                                for i in range(self.task.goal_dim)]
            self.goal_button = gui.add_button("Set goal")
        self.goal_button.on_click(lambda _: controls.request_goal(
            [float(h.value) for h in self.goal_inputs]))
        self.weight_inputs = {}
        fields = weight_fields(self.task.weights)
        if fields:
            with gui.add_folder("Cost weights"):
                self.weight_inputs = {name: gui.add_number(name, value, step=0.0001)
                                      for name, value in fields.items()}
                self.weight_button = gui.add_button(
                    "Apply weights", hint="the planner's update is compiled again (seconds)")
            self.weight_button.on_click(lambda _: controls.request_weights(
                {name: float(h.value) for name, h in self.weight_inputs.items()}))
        with gui.add_folder("Plots"):
            empty = (np.zeros(0), np.zeros(0))
            # uPlot takes an x scale for UNIX time unless told otherwise and would label plan
            # numbers as dates (12:10am 1/1/70): the x here counts plans.
            self.plots = {key: gui.add_uplot(
                empty, ({"label": "plan"}, {"label": label, "stroke": "#1c7ed6", "width": 2}),
                scales={"x": {"time": False, "auto": True}},
                axes=({"label": "plan number"}, {"label": label}),
                title=label, aspect=2.0) for key, label in PLOTS}

    def show_status(self, **fields: str) -> None:
        """Set some lines of the status text at the top of the page."""
        with self._lock:
            self._status.update(fields)
            lines = [f"**{k}**: {v}" for k, v in self._status.items() if v]
        self.status.content = "  \n".join(lines)

    def show_episode(self, index: int, seed: int | None, goal: np.ndarray) -> None:
        """A new episode: the goal inputs show its goal."""
        self.show_goal(goal)
        self.show_status(episode=f"{index}" + ("" if seed is None else f" (seed {seed})"))

    def show_goal(self, goal: np.ndarray) -> None:
        """The goal inputs show ``goal`` (goal_dim,)."""
        for handle, value in zip(self.goal_inputs, np.asarray(goal, float), strict=True):
            handle.value = float(value)

    def show_weights(self, weights: Any) -> None:
        """The weight inputs show ``weights`` (the task's weights dataclass)."""
        for name, value in weight_fields(weights).items():
            if name in self.weight_inputs:
                self.weight_inputs[name].value = value

    def set_paused(self, paused: bool) -> None:
        """The Pause box shows ``paused``."""
        self.pause.value = bool(paused)

    # ------------------------------------------------------------------ the scene

    def show_world(self, model: Any, data: Any) -> None:
        """Draw the world's state (called by the world's thread after each step)."""
        self.drawer.show_world(model, data)

    def show_plan(self, qpos: np.ndarray, diagnostics: Any, *, force: bool = False) -> None:
        """Draw a plan made from ``qpos`` (its :class:`~mppi_gym.agents.PlanDiagnostics`) and
        add it to the plots; the plots are redrawn at most 5 times a second unless
        ``force``."""
        self.drawer.show_plan(self.traces.traces(qpos, diagnostics))
        self._plans += 1
        values = (float(self._plans), float(diagnostics.min_cost), float(diagnostics.eta),
                  1e3 * float(diagnostics.plan_time_s))
        self._history.append(tuple(v if math.isfinite(v) else math.nan for v in values))
        now = time.monotonic()
        if force or now - self._last_plot >= 0.2:
            self._last_plot = now
            table = np.array(self._history, dtype=float).T
            with self.server.atomic():
                for row, (key, _) in enumerate(PLOTS, start=1):
                    self.plots[key].data = (table[0], table[row])
            self.show_status(plan=(
                f"{self._plans}: lowest cost {values[1]:.4g}, eta {values[2]:.3g}, "
                f"ESS {float(diagnostics.ess):.3g}, act {values[3]:.1f} ms"))

    def close(self) -> None:
        """Stop the server (the page loses its connection)."""
        with contextlib.redirect_stdout(io.StringIO()):
            self.server.stop()
