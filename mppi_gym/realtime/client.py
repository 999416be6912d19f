"""The bridge's reference client: a robot process's side of :mod:`mppi_gym.realtime.server`.

:class:`BridgeClient` sends requests and waits for their replies up to a timeout (a DEALER
socket: after a timeout it simply sends the next request, and a stale reply is recognised by
its id and dropped). Two ways to drive a world with it:

- :class:`RemotePlanner` in a :class:`~mppi_gym.realtime.RealtimeLoop`: the world steps in
  wall-clock time, plays the newest plan by time, and brakes when the server goes quiet
  (``scripts/bridge_client.py ID --connect ADDR --realtime``);
- :class:`RemoteAgent`, an ``act(obs)`` policy for any step-by-step loop
  (:func:`mppi_gym.evaluation.run_episodes`): each act is one round trip, and a request that
  times out gives the brake action.
"""

from __future__ import annotations

import dataclasses
import itertools
import time
from typing import Any

import numpy as np

from mppi_gym.realtime.planners import Plan
from mppi_gym.realtime.schema import BridgeError, decode, encode, message, numbers
from mppi_gym.realtime.server import require_zmq

__all__ = ["BridgeClient", "BridgeTimeout", "RemoteAgent", "RemotePlan", "RemotePlanner",
           "ServerInfo"]


class BridgeTimeout(TimeoutError):
    """No reply within the client's timeout."""


@dataclasses.dataclass(frozen=True)
class ServerInfo:
    """The planner behind the bridge (its ``hello`` reply): ``brake`` (nu,), ``ctrl_low`` /
    ``ctrl_high`` (nu,; inf where unlimited), ``dt`` the control step [s], ``horizon`` T."""

    env_id: str
    env_kwargs: dict[str, Any]
    task: str
    obs_dim: int
    nu: int
    dt: float
    horizon: int
    num_samples: int
    engine: str
    brake: np.ndarray
    ctrl_low: np.ndarray
    ctrl_high: np.ndarray
    max_message_bytes: int
    idle_reset_s: float


@dataclasses.dataclass(frozen=True)
class RemotePlan:
    """A plan reply: ``action`` (nu,), ``actions`` (T, nu) with ``actions[i]`` for the step
    that starts at ``time + i dt``; ``reset``: the server forgot its warm start first."""

    action: np.ndarray
    actions: np.ndarray
    time: float
    dt: float
    reset: bool
    diagnostics: dict[str, Any]


class BridgeClient:
    """Requests to a planner server.

    Args:
        address: the server's endpoint, e.g. ``tcp://127.0.0.1:5555``.
        timeout_s: how long a request waits for its reply before :class:`BridgeTimeout`.
    """

    def __init__(self, address: str, timeout_s: float = 0.5) -> None:
        if not timeout_s > 0:
            raise ValueError(f"timeout_s must be positive seconds, got {timeout_s!r}")
        zmq = require_zmq()
        self._zmq = zmq
        self.address = address
        self.timeout_s = float(timeout_s)
        self._context = zmq.Context()
        self._socket = self._context.socket(zmq.DEALER)
        self._socket.setsockopt(zmq.LINGER, 0)
        try:
            self._socket.connect(address)
        except zmq.ZMQError as err:
            self.close()
            raise ValueError(f"cannot connect to {address!r}: {err}") from None
        self._ids = itertools.count(1)
        self.stale = 0  # replies that came after their request had timed out

    def request(self, type_: str, timeout_s: float | None = None,
                **fields: Any) -> dict[str, Any]:
        """Send one request and return its reply.

        Raises:
            BridgeTimeout: no reply within ``timeout_s`` (default: the client's).
            BridgeError: the server's error reply, or a reply that breaks the schema.
        """
        zmq = self._zmq
        rid = next(self._ids)
        self._socket.send_multipart([b"", encode(message(type_, rid, **fields))])
        deadline = time.perf_counter() + (self.timeout_s if timeout_s is None else timeout_s)
        while True:
            left = deadline - time.perf_counter()
            if left <= 0 or not self._socket.poll(max(1, int(1e3 * left)), zmq.POLLIN):
                raise BridgeTimeout(f"no reply from {self.address} within "
                                    f"{self.timeout_s if timeout_s is None else timeout_s} s")
            frames = self._socket.recv_multipart()
            reply = decode(frames[-1])
            if reply.get("id") != rid:
                self.stale += 1
                continue
            if reply.get("type") == "error":
                raise BridgeError(str(reply.get("code")), str(reply.get("message")), rid)
            return reply

    def hello(self, timeout_s: float | None = None) -> ServerInfo:
        """The server's description (a longer ``timeout_s`` for a server still starting)."""
        r = self.request("hello", timeout_s)
        nu = int(r["nu"])

        def bound(key: str, unlimited: float) -> np.ndarray:  # null: an unlimited control
            return np.array([unlimited if v is None else v for v in r[key]], dtype=float)

        return ServerInfo(
            env_id=r["env_id"], env_kwargs=dict(r.get("env_kwargs") or {}), task=r["task"],
            obs_dim=int(r["obs_dim"]), nu=nu,
            dt=float(r["dt"]), horizon=int(r["horizon"]), num_samples=int(r["num_samples"]),
            engine=r["engine"], brake=numbers(r, "brake", (nu,)),
            ctrl_low=bound("ctrl_low", -np.inf), ctrl_high=bound("ctrl_high", np.inf),
            max_message_bytes=int(r["max_message_bytes"]), idle_reset_s=float(r["idle_reset_s"]))

    def plan(self, obs: np.ndarray, time_s: float = 0.0, reset: bool = False) -> RemotePlan:
        """The plan for observation ``obs`` (obs_dim,) measured at ``time_s`` (the client's
        clock; the plan's rows start there)."""
        obs = np.asarray(obs, dtype=np.float64)
        r = self.request("plan", obs=obs, time=float(time_s), reset=bool(reset))
        actions = np.asarray(r["plan"], dtype=np.float64)
        if actions.ndim != 2:
            raise BridgeError("field", f"'plan' must be (T, nu), got shape {actions.shape}")
        return RemotePlan(numbers(r, "action", actions.shape[1:]), actions, float(r["time"]),
                          float(r["dt"]), bool(r["reset"]), dict(r["diagnostics"]))

    def reset(self) -> None:
        """Make the server forget its warm start."""
        self.request("reset")

    def close(self) -> None:
        self._socket.close()
        self._context.term()

    def __enter__(self) -> BridgeClient:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()


class RemotePlanner:
    """The bridge as a :class:`~mppi_gym.realtime.planners.Planner` for the real-time loop.

    A request that times out (or gets an error reply) gives no plan: the world plays the last
    one on, then brakes after the loop's timeout.

    Args:
        client: connected to the server; info: its ``hello`` (asked for when not given).
    """

    def __init__(self, client: BridgeClient, info: ServerInfo | None = None) -> None:
        self.client = client
        self.info = info if info is not None else client.hello()
        self.brake = self.info.brake
        self.dt = self.info.dt
        self.errors: list[str] = []
        self._reset = True

    def plan(self, obs: np.ndarray) -> Plan | None:
        try:
            reply = self.client.plan(obs, time.perf_counter(), reset=self._reset)
        except BridgeTimeout:
            return None
        except BridgeError as err:
            self.errors.append(str(err))
            return None
        self._reset = False
        return Plan(reply.actions, {k: v for k, v in reply.diagnostics.items()
                                    if isinstance(v, int | float)})

    def reset(self) -> None:
        self._reset = True


class RemoteAgent:
    """The bridge as an ``act(obs)`` / ``reset()`` policy, one round trip per act; a request
    that times out gives the brake (``timeouts`` counts them). An error reply raises
    :class:`~mppi_gym.realtime.schema.BridgeError`."""

    def __init__(self, client: BridgeClient, info: ServerInfo | None = None) -> None:
        self.client = client
        self.info = info if info is not None else client.hello()
        self.timeouts = 0
        self.last: RemotePlan | None = None
        self._reset = True

    def act(self, obs: np.ndarray) -> np.ndarray:
        """(nu,) the action for ``obs`` (obs_dim,), or the brake without a reply in time."""
        try:
            self.last = self.client.plan(obs, time.perf_counter(), reset=self._reset)
        except BridgeTimeout:
            self.timeouts += 1
            self.last = None
            return self.info.brake.astype(np.float32)
        self._reset = False
        return self.last.action.astype(np.float32)

    def reset(self, seed: int | None = None) -> None:
        self._reset = True
