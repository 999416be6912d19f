"""The planner as a ZeroMQ server, for any robot process: ``mppi-gym serve ID --bind ADDR``.

One MPPI agent behind a ROUTER socket speaking :mod:`mppi_gym.realtime.schema` (version 1).
A client connects a DEALER (or a REQ) socket and sends one JSON request per message; every
request gets one reply, an error reply for one that cannot be served, and the server goes on
serving the next: a malformed, oversized or wrong-version message is answered with its error
code; a message over the hard limit (``drop_bytes``) makes libzmq drop that connection
(``ZMQ_MAXMSGSIZE``) and the client hears nothing; a client that stalls (never reads its
replies) or disconnects mid-run only loses its own replies (a ROUTER drops what it cannot
deliver, it never blocks). When several plan requests of one client wait, only the newest is
planned (the others get ``superseded``): the newest observation wins.

The agent keeps one warm start: it is forgotten on a request's ``reset``, when the plan
requests come from another client than the last ones, and after ``idle_reset_s`` without one.
One robot per server.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import threading
import time
import traceback
from collections.abc import Callable
from typing import Any

import numpy as np

from mppi_gym.realtime.planners import AgentPlanner, Plan
from mppi_gym.realtime.schema import (
    REQUEST_TYPES,
    BridgeError,
    decode,
    encode,
    error_reply,
    message,
    numbers,
)
from mppi_gym.settings import settings

__all__ = ["BridgeSettings", "PlannerServer", "require_zmq"]


def require_zmq() -> Any:
    """The ``zmq`` module, or an ImportError that says which extra brings it."""
    try:
        import zmq
    except ImportError as err:
        raise type(err)("the bridge needs pyzmq: pip install -e '.[realtime]' (or "
                        "pip install 'pyzmq>=26')", name=err.name) from None
    return zmq


@settings
class BridgeSettings:
    """How the server treats its clients.

    Attributes:
        max_message_bytes: a longer request is answered with ``too_large``.
        drop_bytes: a request longer than this is never read: libzmq drops the connection;
            None: 16 x max_message_bytes.
        idle_reset_s: a plan request after this long without one starts a new episode (the
            warm start is forgotten).
        poll_s: how often :meth:`PlannerServer.serve` looks whether it was stopped.
    """

    max_message_bytes: int = 1 << 20
    drop_bytes: int | None = None
    idle_reset_s: float = 1.0
    poll_s: float = 0.05

    def __post_init__(self) -> None:
        if self.max_message_bytes < 64:
            raise ValueError(f"BridgeSettings.max_message_bytes must be >= 64, got "
                             f"{self.max_message_bytes}")
        if self.drop_bytes is not None and self.drop_bytes < self.max_message_bytes:
            raise ValueError(f"BridgeSettings.drop_bytes ({self.drop_bytes}) must be >= "
                             f"max_message_bytes ({self.max_message_bytes}) or None")
        for name in ("idle_reset_s", "poll_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"BridgeSettings.{name} must be positive seconds, got "
                                 f"{value!r}")


def _finite_number(value: Any) -> float | None:
    """``value`` as a finite float, or None for anything else (a bool, a string, an infinity,
    an integer past float64's range)."""
    if not isinstance(value, int | float) or isinstance(value, bool):
        return None
    try:
        number = float(value)
    except OverflowError:
        return None
    return number if math.isfinite(number) else None


@dataclasses.dataclass
class _Request:
    envelope: list[bytes]  # [identity] or [identity, b""] (a REQ socket's delimiter)
    received: float
    msg: dict[str, Any] | None = None
    error: BridgeError | None = None


class PlannerServer:
    """An MPPI agent served over ZeroMQ.

    Args:
        agent: the planner (``MPPIAgent``: ``act``, ``reset``, ``last.plan``, ``task``).
        bind: a ZeroMQ endpoint, e.g. ``tcp://127.0.0.1:5555`` (``tcp://127.0.0.1:*``: a free
            port; :attr:`address` says which).
        settings: limits and the warm-start rule (:class:`BridgeSettings`).
        env_id, env_kwargs: what ``hello`` names the task as (the id and ``gym.make``
            options of the world the planner's task matches), for a client to build its world.

    Serve in this thread with :meth:`serve` (until :meth:`stop`, from another thread or a
    signal) or in a background thread with :meth:`start`; :meth:`close` ends both.
    ``on_plan`` callbacks get ``(request, plan)`` after each plan, in the serving thread.
    """

    def __init__(self, agent: Any, bind: str, settings: BridgeSettings | None = None, *,
                 env_id: str = "", env_kwargs: dict[str, Any] | None = None) -> None:
        zmq = require_zmq()
        self.settings = settings if settings is not None else BridgeSettings()
        self.agent = agent
        self.planner = AgentPlanner(agent)
        task = agent.task
        self.env_id = env_id
        self.env_kwargs = dict(env_kwargs or {})
        self.obs_dim, self.nu, self.dt = task.obs_dim, task.nu, float(task.control_dt)
        self.horizon = int(agent.config.horizon)
        self._ctrl = (task.ctrl_low, task.ctrl_high)
        self.counts: collections.Counter[str] = collections.Counter()
        self.on_plan: list[Callable[[dict[str, Any], Plan], None]] = []
        self._zmq = zmq
        self._context = zmq.Context()
        self._socket = self._context.socket(zmq.ROUTER)
        self._socket.setsockopt(zmq.LINGER, 0)
        drop = self.settings.drop_bytes or 16 * self.settings.max_message_bytes
        self._socket.setsockopt(zmq.MAXMSGSIZE, drop)
        try:
            self._socket.bind(bind)
        except zmq.ZMQError as err:
            self._socket.close()
            self._context.term()
            raise ValueError(f"cannot bind {bind!r}: {err} (an endpoint like "
                             "tcp://127.0.0.1:5555, free)") from None
        self.address: str = self._socket.getsockopt_string(zmq.LAST_ENDPOINT)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._last_client: bytes | None = None
        self._last_plan = -math.inf

    # ------------------------------------------------------------------ running

    def serve(self, max_requests: int | None = None) -> None:
        """Answer requests until :meth:`stop` (or ``max_requests`` have been answered)."""
        zmq = self._zmq
        poller = zmq.Poller()
        poller.register(self._socket, zmq.POLLIN)
        poll_ms = int(1e3 * self.settings.poll_s)
        while not self._stop.is_set():
            if max_requests is not None and self.counts["requests"] >= max_requests:
                return
            if not poller.poll(poll_ms):
                continue
            batch: list[_Request] = []
            while len(batch) < 64:
                try:
                    frames = self._socket.recv_multipart(zmq.NOBLOCK)
                except zmq.Again:
                    break
                batch.append(self._parse(frames, time.perf_counter()))
            self._serve_batch(batch)

    def start(self) -> PlannerServer:
        """Serve in a background thread; returns self."""
        if self._thread is not None:
            raise RuntimeError("the server is already serving")
        self._thread = threading.Thread(target=self.serve, name="mppi-bridge", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Make :meth:`serve` return (thread-safe)."""
        self._stop.set()

    def close(self) -> None:
        """Stop, wait for the serving thread, close the socket."""
        self.stop()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        self._socket.close()
        self._context.term()

    def __enter__(self) -> PlannerServer:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    # ------------------------------------------------------------------ requests

    def _parse(self, frames: list[bytes], received: float) -> _Request:
        identity, rest = frames[0], frames[1:]
        if len(rest) == 2 and rest[0] == b"":  # a REQ socket's envelope
            envelope, payload = [identity, b""], [rest[1]]
        else:
            envelope, payload = [identity], rest
        request = _Request(envelope, received)
        if len(payload) != 1:
            request.error = BridgeError("malformed", f"{len(payload)} payload frames; send one "
                                        "JSON message per request")
            return request
        try:
            request.msg = decode(payload[0], self.settings.max_message_bytes, REQUEST_TYPES)
        except BridgeError as err:
            request.error = err
        return request

    def _serve_batch(self, batch: list[_Request]) -> None:
        newest: dict[bytes, int] = {}  # a client's newest plan request in the batch
        for i, r in enumerate(batch):
            if r.msg is not None and r.msg["type"] == "plan":
                newest[r.envelope[0]] = i
        dropped: collections.Counter[bytes] = collections.Counter()
        for i, r in enumerate(batch):
            self.counts["requests"] += 1
            if r.error is not None:
                self._reply(r, error_reply(r.error.request_id, r.error.code, r.error.message))
            elif r.msg is not None and r.msg["type"] == "plan" and newest[r.envelope[0]] != i:
                dropped[r.envelope[0]] += 1
                self._reply(r, error_reply(r.msg.get("id"), "superseded", "a newer plan "
                                           "request of this client came first"))
            else:
                try:
                    reply = self._answer(r, dropped[r.envelope[0]])
                except Exception as err:  # a request no check foresaw: answer it, serve on
                    self.counts["internal"] += 1
                    traceback.print_exc()
                    reply = error_reply(r.msg.get("id") if r.msg else None, "internal",
                                        f"{type(err).__name__}: {err}")
                self._reply(r, reply)

    def _answer(self, r: _Request, superseded: int) -> dict[str, Any]:
        msg = r.msg
        assert msg is not None
        rid = msg.get("id")
        if msg["type"] == "hello":
            return message("hello", rid, **self.describe())
        if msg["type"] == "reset":
            self.agent.reset()
            self._last_client = None
            return message("reset", rid)
        try:
            obs = numbers(msg, "obs", (self.obs_dim,), code="observation")
            if not np.all(np.isfinite(obs)):
                raise BridgeError("observation", "'obs' holds NaN, inf or null at indices "
                                  f"{np.flatnonzero(~np.isfinite(obs)).tolist()}", rid)
            stamp = _finite_number(msg.get("time", 0.0))
            if stamp is None:  # echoed in the reply, where the client reads it as a float
                raise BridgeError("field", "'time' must be a finite number, got "
                                  f"{msg.get('time')!r}", rid)
            reset = msg.get("reset", False)
            if not isinstance(reset, bool):
                raise BridgeError("field", f"'reset' must be true or false, got {reset!r}", rid)
        except BridgeError as err:
            return error_reply(rid, err.code, err.message)
        client = r.envelope[0]
        reset = (reset or client != self._last_client
                 or r.received - self._last_plan > self.settings.idle_reset_s)
        if reset:
            self.planner.reset()
        self._last_client = client
        try:
            plan = self.planner.plan(obs)
        except (TypeError, ValueError) as err:
            return error_reply(rid, "observation", str(err))
        except Exception as err:  # the planner failed on this request; serve the next
            self.counts["internal"] += 1
            traceback.print_exc()
            return error_reply(rid, "internal", f"{type(err).__name__}: {err}")
        finally:
            self._last_plan = time.perf_counter()
        self.counts["plans"] += 1
        for callback in self.on_plan:
            callback(msg, plan)
        diagnostics = {**plan.diagnostics, "superseded": superseded,
                       "server_s": time.perf_counter() - r.received}
        return message("plan", rid, time=stamp, dt=self.dt, reset=reset,
                       action=plan.actions[0], plan=plan.actions, diagnostics=diagnostics)

    def describe(self) -> dict[str, Any]:
        """What ``hello`` replies (see :mod:`mppi_gym.realtime.schema`)."""
        low, high = self._ctrl
        return {"env_id": self.env_id, "env_kwargs": self.env_kwargs,
                "task": type(self.agent.task).__name__,
                "obs_dim": self.obs_dim, "nu": self.nu, "dt": self.dt,
                "horizon": self.horizon, "num_samples": int(self.agent.config.num_samples),
                "engine": str(getattr(self.agent, "engine_name", "")),
                "brake": self.planner.brake.tolist(), "ctrl_low": low.tolist(),
                "ctrl_high": high.tolist(),
                "max_message_bytes": self.settings.max_message_bytes,
                "idle_reset_s": self.settings.idle_reset_s}

    def _reply(self, r: _Request, reply: dict[str, Any]) -> None:
        if reply["type"] == "error":
            self.counts[f"error:{reply['code']}"] += 1
        try:
            self._socket.send_multipart([*r.envelope, encode(reply)], self._zmq.NOBLOCK)
        except self._zmq.Again:  # a client that does not read: its reply is dropped
            self.counts["unsent"] += 1
