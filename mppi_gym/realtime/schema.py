"""The bridge's messages, version 1: one UTF-8 JSON object per ZeroMQ message.

Every message carries ``"schema": "mppi_gym.bridge"``, ``"version": 1``, a ``"type"`` and the
client's request ``"id"`` (an int; a reply carries its request's id, so a client can drop a
stale reply). Arrays are JSON lists of numbers (float64 round-trips exactly); a number that is
not finite (an infinite ``min_cost``) is ``null``. Lists and objects nest at most
:data:`MAX_DEPTH` deep (the message itself is depth 1).

Requests (client -> server):

``hello``
    ``{}`` -> the planner's description: ``env_id`` and ``env_kwargs`` (the world its task
    matches), ``task``, ``obs_dim``, ``nu``,
    ``dt`` (the control step, s), ``horizon`` (T), ``num_samples``, ``engine``, ``brake``
    (nu,), ``ctrl_low`` / ``ctrl_high`` (nu,; null where unlimited), ``max_message_bytes``,
    ``idle_reset_s``.
``plan``
    ``obs`` (obs_dim,): ``[qpos, qvel, goal, scene]`` as the task's world observes it;
    ``time``: when it was measured, on the client's clock (s; echoed, never read); optional
    ``reset`` (bool): a new episode, forget the warm start.
    -> ``action`` (nu,) to apply now; ``plan`` (T, nu): ``plan[i]`` is for the control step
    that starts at ``time + i * dt`` (``plan[0] == action``); ``time`` and ``dt``; ``reset``
    (whether the warm start was forgotten first: asked for, another client, or a pause longer
    than ``idle_reset_s``); ``diagnostics``: ``plan_time_s``, ``min_cost``, ``ess``,
    ``beta``, ``eta``, ``num_finite``, ``num_diverged``, ``num_rolled`` of ``num_samples``
    (fewer where the engine's time budget left some out), ``server_s`` (request received to
    reply sent), ``superseded`` (older requests of this client dropped for this one).
``reset``
    ``{}`` -> ``{}``: forget the warm start now.

A request that cannot be served gets ``{"type": "error", "code": CODE, "message": ...}`` (its
``id`` when one could be read, else null), with CODE one of :data:`ERROR_CODES`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["ERROR_CODES", "MAX_DEPTH", "REQUEST_TYPES", "SCHEMA", "VERSION", "BridgeError",
           "decode", "encode", "error_reply", "message", "numbers"]

SCHEMA = "mppi_gym.bridge"
VERSION = 1
REQUEST_TYPES = ("hello", "plan", "reset")
# The schema's fixed fields nest 3 deep at most (a plan reply's (T, nu) rows); 32 leaves room
# for a hello's env_kwargs of any option while keeping the parser and the field checks, which
# recurse, far from Python's recursion limit (1000), which a message nested 1000 deep hits in
# json.loads and an obs nested 500 deep in the field checks (a RecursionError each).
MAX_DEPTH = 32
ERROR_CODES = {
    "malformed": "not one UTF-8 JSON object (or not one payload frame, or nested deeper than "
                 "MAX_DEPTH)",
    "too_large": "longer than the server's max_message_bytes",
    "schema": "no 'schema': 'mppi_gym.bridge'",
    "version": "a schema version this server does not speak",
    "type": "an unknown message type",
    "field": "a field missing or of the wrong type",
    "observation": "an observation of the wrong size or not finite",
    "superseded": "a newer request of the same client came before this one was served",
    "internal": "the planner failed (the server keeps serving)",
}


class BridgeError(Exception):
    """A message that breaks the schema, or an error reply: ``code`` (see
    :data:`ERROR_CODES`), ``message`` and the request ``id`` (None when unknown)."""

    def __init__(self, code: str, message: str, request_id: int | None = None) -> None:
        super().__init__(f"{code}: {message}")
        self.code = code
        self.message = message
        self.request_id = request_id


def _finite_or_none(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, Mapping):
        return {k: _finite_or_none(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite_or_none(v) for v in x]
    return x


def message(type_: str, request_id: int | None, **fields: Any) -> dict[str, Any]:
    """A message of this schema: ``schema``, ``version``, ``type``, ``id`` and ``fields``
    (NumPy arrays become lists)."""
    body = {k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in fields.items()}
    return {"schema": SCHEMA, "version": VERSION, "type": type_, "id": request_id, **body}


def error_reply(request_id: int | None, code: str, text: str) -> dict[str, Any]:
    """The reply to a request that cannot be served."""
    if code not in ERROR_CODES:
        raise ValueError(f"unknown error code {code!r}; codes: {sorted(ERROR_CODES)}")
    return message("error", request_id, code=code, message=text)


def encode(msg: Mapping[str, Any]) -> bytes:
    """``msg`` as compact UTF-8 JSON; NaN and infinities become null."""
    try:  # nearly every message is finite: encode it as it is, and walk it only if not
        text = json.dumps(msg, allow_nan=False, separators=(",", ":"))
    except ValueError:
        text = json.dumps(_finite_or_none(msg), allow_nan=False, separators=(",", ":"))
    return text.encode()


def decode(data: bytes, max_bytes: int | None = None,
           types: tuple[str, ...] | None = None) -> dict[str, Any]:
    """One message: checked for size, JSON, schema, version and (``types``) its type.

    Raises:
        BridgeError: with the code of what is wrong (and the id when it could be read).
    """
    if max_bytes is not None and len(data) > max_bytes:
        raise BridgeError("too_large", f"message of {len(data)} bytes; the limit is "
                          f"{max_bytes} bytes")
    try:
        msg = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as err:
        raise BridgeError("malformed", f"not UTF-8 JSON: {err}") from None
    except RecursionError:  # nested about 1000 deep: past the parser's own limit
        raise BridgeError("malformed", f"lists or objects nested deeper than {MAX_DEPTH}; "
                          "send a flat message of this schema") from None
    if not isinstance(msg, dict):
        raise BridgeError("malformed", f"a JSON {type(msg).__name__}, not an object")
    if _nested_deeper(msg, MAX_DEPTH):
        raise BridgeError("malformed", f"lists or objects nested deeper than {MAX_DEPTH}; "
                          "send a flat message of this schema",
                          _int_or_none(msg.get("id")))
    rid = msg.get("id")
    if rid is not None and (not isinstance(rid, int) or isinstance(rid, bool)):
        raise BridgeError("field", f"'id' must be an int or null, got {rid!r}")
    if msg.get("schema") != SCHEMA:
        raise BridgeError("schema", f"'schema' must be {SCHEMA!r}, got "
                          f"{msg.get('schema')!r}", rid)
    if type(msg.get("version")) is not int or msg["version"] != VERSION:  # true == 1 in Python
        raise BridgeError("version", f"this side speaks version {VERSION} of {SCHEMA}, the "
                          f"message is version {msg.get('version')!r}", rid)
    if types is not None and msg.get("type") not in types:
        raise BridgeError("type", f"'type' must be one of {list(types)}, got "
                          f"{msg.get('type')!r}", rid)
    return msg


def numbers(msg: Mapping[str, Any], key: str, shape: tuple[int, ...],
            code: str = "field") -> np.ndarray:
    """Field ``key`` of ``msg`` as a float64 array of ``shape``; one that is missing, of
    another shape or holds anything but numbers (null, a string, a bool) raises
    :class:`BridgeError` with ``code``."""
    rid = msg.get("id")
    if key not in msg:
        raise BridgeError(code, f"missing field {key!r}", rid)
    value = msg[key]
    if not _only_numbers(value):
        raise BridgeError(code, f"{key!r} must be a list of numbers, got {_preview(value)}",
                          rid)
    try:
        array = np.asarray(value, dtype=np.float64)
    except ValueError:  # ragged nesting
        raise BridgeError(code, f"{key!r} is not a rectangular array: {_preview(value)}",
                          rid) from None
    except OverflowError:  # an integer literal past float64's range (JSON allows any)
        raise BridgeError(code, f"{key!r} holds an integer beyond float64's range: "
                          f"{_preview(value)}", rid) from None
    if array.shape != shape:
        raise BridgeError(code, f"{key!r} has shape {array.shape}, expected {shape}", rid)
    return array


_NUMBER_TYPES = (float, int)  # exact types: bool (a subclass of int) is not a number here


def _nested_deeper(value: dict[str, Any] | list[Any], limit: int) -> bool:
    """Whether lists and objects nest more than ``limit`` deep in ``value`` (depth 1); level
    by level, without recursion, so that any depth is measured."""
    level: list[Any] = [value]
    depth = 1
    while level:
        if depth > limit:
            return True
        level = [child for v in level for child in (v.values() if isinstance(v, dict) else v)
                 if isinstance(child, list | dict)]
        depth += 1
    return False


def _int_or_none(value: Any) -> int | None:
    """A request id as it may be echoed: an int (not a bool), else None."""
    return value if isinstance(value, int) and not isinstance(value, bool) else None


def _only_numbers(value: Any) -> bool:
    if isinstance(value, list):
        # A flat list of numbers (every observation, action and plan row) without a call each.
        if all(type(v) in _NUMBER_TYPES for v in value):
            return True
        return all(_only_numbers(v) for v in value)
    return isinstance(value, int | float) and not isinstance(value, bool)


def _preview(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."
