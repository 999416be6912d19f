"""The bridge: MPPI over ZeroMQ gives the agent's own actions; every bad message (malformed,
oversized, wrong schema or version, bad fields) gets its error reply and the next client is
served; a client that stalls or disconnects mid-run costs nothing; a client that stops hearing
from the planner brakes; `mppi-gym serve` serves a separate process."""

from __future__ import annotations

import dataclasses
import json
import socket
import subprocess
import sys
import threading

import gymnasium as gym
import numpy as np
import pytest

zmq = pytest.importorskip("zmq")

import mppi_gym  # noqa: E402
from mppi_gym.agents import MPPIAgent  # noqa: E402
from mppi_gym.cli import main  # noqa: E402
from mppi_gym.realtime import RealtimeLoop, RealtimeSettings  # noqa: E402
from mppi_gym.realtime.client import (  # noqa: E402
    BridgeClient,
    BridgeTimeout,
    RemoteAgent,
    RemotePlanner,
)
from mppi_gym.realtime.schema import (  # noqa: E402
    MAX_DEPTH,
    SCHEMA,
    VERSION,
    BridgeError,
    encode,
    message,
)
from mppi_gym.realtime.server import BridgeSettings, PlannerServer  # noqa: E402

ID = "mppi_gym/PointNav-v0"
LIMITS = BridgeSettings(max_message_bytes=4096, drop_bytes=1 << 16)


def small_agent() -> MPPIAgent:
    task = mppi_gym.make_task(ID)
    return MPPIAgent(task, dataclasses.replace(task.mppi, num_samples=16, horizon=4),
                     engine="mujoco")


@pytest.fixture(scope="module")
def server():
    agent = small_agent()
    with PlannerServer(agent, "tcp://127.0.0.1:*", LIMITS, env_id=ID) as srv:
        srv.start()
        yield srv
    agent.close()


@pytest.fixture(scope="module")
def obs():
    env = gym.make(ID)
    first, _ = env.reset(seed=0)
    env.close()
    return first


class Raw:
    """A bare DEALER socket: sends any bytes, reads replies."""

    def __init__(self, address: str) -> None:
        self.context = zmq.Context()
        self.socket = self.context.socket(zmq.DEALER)
        self.socket.setsockopt(zmq.LINGER, 0)
        self.socket.connect(address)

    def send(self, *frames: bytes) -> None:
        self.socket.send_multipart([b"", *frames])

    def reply(self, timeout_s: float = 20.0) -> dict | None:
        if not self.socket.poll(int(timeout_s * 1e3)):
            return None
        return json.loads(self.socket.recv_multipart()[-1])

    def close(self) -> None:
        self.socket.close()
        self.context.term()


def served(address: str, obs: np.ndarray) -> bool:
    """Whether a fresh client gets a plan."""
    with BridgeClient(address, timeout_s=20.0) as client:
        return client.plan(obs).actions.shape == (4, 3)


def test_the_bridge_gives_the_agents_own_actions(server, obs):
    direct = small_agent()
    env = gym.make(ID)
    with BridgeClient(server.address, timeout_s=20.0) as client:
        info = client.hello()
        assert (info.env_id, info.obs_dim, info.nu, info.horizon) == (ID, 23, 3, 4)
        assert info.dt == pytest.approx(0.04) and np.all(info.brake == 0.0)
        assert np.all(info.ctrl_high == 1.5)
        remote = RemoteAgent(client, info)
        state, _ = env.reset(seed=0)
        for _ in range(4):
            action = direct.act(state)
            np.testing.assert_array_equal(remote.act(state), action)
            np.testing.assert_array_equal(remote.last.actions, direct.last.plan)
            state, *_ = env.step(action)
        assert remote.last.diagnostics["num_finite"] == 16 and remote.timeouts == 0
    env.close()
    direct.close()


def bad(fields: dict) -> bytes:
    return encode({**message("plan", 7), **fields})


@pytest.mark.parametrize(("frames", "code"), [
    ((b"\xff\xfe not json",), "malformed"),
    ((b"[1, 2, 3]",), "malformed"),
    ((b"{}", b"{}"), "malformed"),
    ((bad({"schema": "ros"}),), "schema"),
    ((bad({"version": VERSION + 1}),), "version"),
    ((bad({"type": "fly"}),), "type"),
    ((bad({"id": "seven"}),), "field"),
    ((bad({"obs": [0.0] * 5}),), "observation"),
    ((bad({"obs": ["0"] * 23}),), "observation"),
    ((bad({"obs": [None] * 23}),), "observation"),
    ((bad({"obs": [0.0] * 22 + [True]}),), "observation"),
    ((bad({"obs": [[0.0] * 23]}),), "observation"),
    ((bad({"obs": [0.0] * 23, "time": "now"}),), "field"),
    ((bad({"obs": [0.0] * 23, "reset": 1}),), "field"),
    ((bad({"obs": [0.0] * 23}).replace(b"0.0]", b"Infinity]"),), "observation"),
    ((encode({**message("plan", 7), "obs": [0.0] * 2000}),), "too_large"),
])
def test_a_bad_message_gets_its_error_and_the_next_client_is_served(server, obs, frames,
                                                                     code):
    raw = Raw(server.address)
    raw.send(*frames)
    reply = raw.reply()
    raw.close()
    assert reply is not None and reply["type"] == "error" and reply["code"] == code, reply
    assert reply["schema"] == SCHEMA and reply["version"] == VERSION and reply["message"]
    assert served(server.address, obs)


def plan_with(obs: bytes | str, **fields) -> bytes:
    """A plan request (id 7) whose ``obs`` is the JSON text ``obs`` as it is."""
    head = encode({**message("plan", 7), **fields})[:-1]
    return head + b',"obs":' + (obs.encode() if isinstance(obs, str) else obs) + b"}"


def nested(obs: np.ndarray, depth: int) -> str:
    """``obs`` as JSON inside ``depth`` - 1 more lists (a list of ``depth`` levels)."""
    return "[" * (depth - 1) + json.dumps(obs.tolist()) + "]" * (depth - 1)


def with_scene(obs: np.ndarray, first_obstacle) -> str:
    """``obs`` as JSON with the first obstacle's x, y, radius (obs[8:11]) replaced."""
    edited = obs.astype(float).copy()
    edited[8:11] = first_obstacle
    return json.dumps(edited.tolist())


def test_fuzz_a_live_server_answers_each_malformed_request_and_serves_on(server, obs):
    """Messages the parametrized cases above do not cover: nesting past the parser's and the
    field checks' recursion, obstacle values MuJoCo cannot handle (1e300 made it end the
    process), garbage bytes and wrong types. Each gets its error reply, none falls through
    to ``internal``, and a valid plan request is served afterwards."""
    good = json.dumps(obs.tolist())
    cases = [  # (payload frames, code, a word the message must hold)
        ((b"[" * 1000 + b"]" * 1000,), "malformed", "nested"),
        ((b'{"":' * 800 + b"1" + b"}" * 800,), "malformed", "nested"),  # within 4096 bytes
        ((plan_with(nested(obs, 500)),), "malformed", "nested"),
        ((plan_with(nested(obs, MAX_DEPTH)),), "malformed", "nested"),  # the message is 1
        ((plan_with(nested(obs, MAX_DEPTH - 1)),), "observation", "shape"),  # just within
        ((plan_with(with_scene(obs, [1e300, 1e300, 1e300])),), "observation", "obstacle0"),
        ((plan_with(with_scene(obs, [2e6, 0.0, 0.3])),), "observation", "obstacle0"),
        ((plan_with(with_scene(obs, [0.5, 0.5, -0.3])),), "observation", "obstacle0"),
        ((plan_with(with_scene(obs, [0.5, 0.5, 1e300])),), "observation", "obstacle0"),
        ((plan_with("[" + "9" * 400 + good[good.index(","):]),), "observation", "range"),
        ((bytes(range(256)),), "malformed", "UTF-8"),
        ((b"",), "malformed", "JSON"),
        ((b"{",), "malformed", "JSON"),
        ((b"null",), "malformed", "object"),
        ((b'"plan"',), "malformed", "object"),
        ((b"1e999",), "malformed", "object"),
        ((b"", b"{}"), "malformed", "frames"),
        ((bad({"schema": "\ud800"}),), "schema", "schema"),
        ((bad({"schema": None}),), "schema", "schema"),
        ((bad({"version": True}),), "version", "version"),
        ((bad({"version": "1"}),), "version", "version"),
        ((bad({"type": None}),), "type", "type"),
        ((bad({"type": ["plan"]}),), "type", "type"),
        ((bad({"id": 1.5}),), "field", "id"),
        ((bad({"id": True}),), "field", "id"),
        ((bad({"obs": {"x": 1.0}}),), "observation", "obs"),
        ((bad({"obs": "0" * 23}),), "observation", "obs"),
        ((bad({"obs": None}),), "observation", "obs"),
        ((plan_with(good, time=[0.0]),), "field", "time"),
        ((plan_with(good).replace(b'"obs"', b'"time":1e999,"obs"'),), "field", "time"),
        ((plan_with(good).replace(b'"obs"', b'"time":' + b"9" * 400 + b',"obs"'),), "field",
         "time"),
        ((plan_with(good, reset="true"),), "field", "reset"),
        ((plan_with(good, reset=None),), "field", "reset"),
    ]
    internal = server.counts["internal"]
    raw = Raw(server.address)
    try:
        for frames, code, word in cases:
            raw.send(*frames)  # one at a time: waiting plans of one client supersede
            reply = raw.reply()
            label = frames[0][:60]
            assert reply is not None, f"no reply to {label!r}"
            assert reply["type"] == "error" and reply["code"] == code, (label, reply)
            assert word in reply["message"], (label, reply)
            assert reply["schema"] == SCHEMA and reply["version"] == VERSION
    finally:
        raw.close()
    assert server.counts["internal"] == internal  # each was refused by its own check
    with BridgeClient(server.address, timeout_s=20.0) as client:
        plan = client.plan(obs)
    assert plan.action.shape == (3,) and np.all(np.isfinite(plan.action))
    assert np.all(np.abs(plan.action) <= 1.5)  # the task's control limits


def test_the_client_refuses_a_reply_nested_too_deep():
    """The reference client decodes replies with the same function as the server: a reply
    nested 1000 deep is a BridgeError (malformed), not a RecursionError."""
    context = zmq.Context()
    fake = context.socket(zmq.ROUTER)
    fake.setsockopt(zmq.LINGER, 0)
    port = fake.bind_to_random_port("tcp://127.0.0.1")

    def answer() -> None:
        if fake.poll(20_000):
            identity, *_ = fake.recv_multipart()
            fake.send_multipart([identity, b"", b"[" * 1000 + b"]" * 1000])

    thread = threading.Thread(target=answer)
    thread.start()
    try:
        with BridgeClient(f"tcp://127.0.0.1:{port}", timeout_s=20.0) as client, \
                pytest.raises(BridgeError, match="nested") as err:
            client.hello()
        assert err.value.code == "malformed"
    finally:
        thread.join()
        fake.close()
        context.term()


def test_non_finite_numbers_are_sent_as_null():
    text = encode(message("plan", 1, plan=np.array([[1.0, np.nan]]),
                          diagnostics={"min_cost": float("inf"), "ess": 2.0}))
    assert json.loads(text) == {**message("plan", 1), "plan": [[1.0, None]],
                                "diagnostics": {"min_cost": None, "ess": 2.0}}


def test_an_error_reply_raises_in_the_client(server):
    with BridgeClient(server.address, timeout_s=20.0) as client, \
            pytest.raises(BridgeError, match="observation") as err:
        client.plan(np.zeros(5))
    assert err.value.code == "observation"


def test_a_message_over_the_hard_limit_drops_only_that_connection(server, obs):
    raw = Raw(server.address)
    raw.send(b"x" * (2 << 16))  # over drop_bytes: libzmq closes the connection unread
    assert raw.reply(timeout_s=1.0) is None
    raw.close()
    assert served(server.address, obs)


def test_stalled_and_vanished_clients_cost_nothing(server, obs):
    request = encode({**message("plan", 1), "obs": obs.tolist(), "time": 0.0})
    stalled = Raw(server.address)
    stalled.send(request)  # and never reads its reply
    gone = Raw(server.address)
    gone.send(request)
    gone.close()  # disconnects before its reply
    tcp = socket.create_connection(("127.0.0.1", int(server.address.rsplit(":", 1)[1])))
    tcp.sendall(b"GET / HTTP/1.0\r\n\r\n")  # not ZMTP, and left open
    half = socket.create_connection(("127.0.0.1", int(server.address.rsplit(":", 1)[1])))
    assert served(server.address, obs)  # while all of them hang on
    assert served(server.address, obs)
    tcp.close()
    half.close()
    stalled.close()


def test_only_the_newest_of_waiting_requests_is_planned(obs):
    agent = small_agent()
    with PlannerServer(agent, "tcp://127.0.0.1:*", LIMITS) as srv:
        raw = Raw(srv.address)
        for i in (1, 2, 3):
            raw.send(encode({**message("plan", i), "obs": obs.tolist(), "time": float(i)}))
        # give loopback time to deliver all three before the server reads
        threading.Event().wait(0.5)
        srv.serve(max_requests=3)
        replies = [raw.reply() for _ in range(3)]
        raw.close()
    agent.close()
    assert [(r["id"], r["type"]) for r in replies] == [(1, "error"), (2, "error"),
                                                       (3, "plan")]
    assert {r.get("code") for r in replies[:2]} == {"superseded"}
    assert replies[2]["diagnostics"]["superseded"] == 2 and replies[2]["time"] == 3.0


def test_the_warm_start_is_forgotten_for_a_new_client_or_on_reset(server, obs):
    with BridgeClient(server.address, timeout_s=20.0) as a:
        assert a.plan(obs).reset is True  # a client the server has not planned for
        assert a.plan(obs).reset is False
        assert a.plan(obs, reset=True).reset is True
        with BridgeClient(server.address, timeout_s=20.0) as b:
            assert b.plan(obs).reset is True
        assert a.plan(obs).reset is True  # b came between
        a.reset()
        assert a.plan(obs).reset is True


def test_a_client_that_stops_hearing_from_the_planner_brakes(obs):
    """The server's planner stalls (its third plan is held back): the remote agent times out
    into the brake; then in the real-time loop, where the planner stalls after the world's
    fifth step, the world brakes after its timeout and to the end."""
    agent = small_agent()
    first_gate, second_gate, stall_now = threading.Event(), threading.Event(), threading.Event()
    count = [0]

    def stall(request, plan):
        count[0] += 1
        if count[0] == 3:
            first_gate.wait(20.0)
        elif stall_now.is_set():
            second_gate.wait(20.0)

    moves = []

    def on_step(event):
        moves.append(event)
        if event.step == 4:
            stall_now.set()
        if event.step == 24:
            second_gate.set()

    with PlannerServer(agent, "tcp://127.0.0.1:*", LIMITS) as srv:
        srv.on_plan.append(stall)
        srv.start()
        with BridgeClient(srv.address, timeout_s=20.0) as client:
            info = client.hello()
            remote = RemoteAgent(client, info)
            remote.act(obs)  # the first includes compilation: under the long timeout
            remote.act(obs)
            client.timeout_s = 0.3
            np.testing.assert_array_equal(remote.act(obs), info.brake)  # held back
            np.testing.assert_array_equal(remote.act(obs), info.brake)  # still
            assert remote.timeouts == 2
            first_gate.set()
            env = gym.make(ID, max_episode_steps=25)
            loop = RealtimeLoop(env, RemotePlanner(client, info),
                                RealtimeSettings(rate_hz=25, timeout_s=0.15), on_step=on_step)
            loop.warm_up()
            record = loop.run_episode(seed=0)
            env.close()
    agent.close()
    assert moves[0].source == "plan" and moves[-1].source == "brake"
    first = [m.source for m in moves].index("brake")
    assert first >= 5  # plans came while the planner was well
    # then only brakes: the last plan ran out (T = 4 steps) and no other came in time
    assert all(m.source == "brake" and np.array_equal(m.action, info.brake)
               for m in moves[first:])
    assert moves[-1].why == "timeout" and record.no_plan >= 1
    assert record.brakes.total() == len(moves) - first


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_serve_command(obs, capsys):
    assert main(["serve", ID, "--engine", "mujoco", "--samples", "16", "--horizon", "2",
                 "--bind", "nonsense"]) == 2
    assert "cannot bind 'nonsense'" in capsys.readouterr().err
    address = f"tcp://127.0.0.1:{free_port()}"
    proc = subprocess.Popen(
        [sys.executable, "-m", "mppi_gym.cli", "serve", ID, "--engine", "mujoco",
         "--samples", "12", "--horizon", "3", "--bind", address],
        stderr=subprocess.PIPE, text=True)
    try:
        with BridgeClient(address, timeout_s=5.0) as client:
            info = client.hello(timeout_s=120.0)  # the server imports JAX and warms up
            assert (info.env_id, info.num_samples, info.horizon) == (ID, 12, 3)
            assert client.plan(obs).actions.shape == (3, 3)
    finally:
        proc.terminate()  # SIGTERM: a clean stop
        _, err = proc.communicate(timeout=30)
    assert f"on {address}" in err and "stopped; " in err and proc.returncode == 0


def test_bridge_client_script_without_a_server_says_so_in_one_line(capsys):
    """No server: the script waits --wait seconds for its hello, then one line and exit 1 (the
    command line was fine); a bad --connect is exit 2, argparse's status for a bad one."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "scripts" / "bridge_client.py"
    spec = importlib.util.spec_from_file_location("bridge_client", path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    address = f"tcp://127.0.0.1:{free_port()}"
    assert script.main(["--connect", address, "--wait", "0.2"]) == 1
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1 and "Traceback" not in captured.err
    assert captured.err.startswith("error: no reply from " + address) and "--wait" in \
        captured.err
    with pytest.raises(SystemExit) as stop:
        script.main(["--connect", "nonsense"])
    assert stop.value.code == 2 and "cannot connect" in capsys.readouterr().err


def test_client_errors():
    with pytest.raises(ValueError, match="timeout_s"):
        BridgeClient("tcp://127.0.0.1:1", timeout_s=0.0)
    with pytest.raises(ValueError, match="cannot connect"):
        BridgeClient("nonsense")
    with BridgeClient(f"tcp://127.0.0.1:{free_port()}", timeout_s=0.05) as client, \
            pytest.raises(BridgeTimeout):
        client.hello()
    with pytest.raises(ValueError, match="max_message_bytes"):
        BridgeSettings(max_message_bytes=10)
