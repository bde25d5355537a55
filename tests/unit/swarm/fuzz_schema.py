"""The wire fuzzing's reference model of the schema (test_protocol_fuzz.py): each kind's fields as
the README's "Messages" table gives them, what a message must decode to, and one decode's check."""

from __future__ import annotations

import math
import struct
import warnings
from collections.abc import Callable
from typing import Any, NamedTuple

import msgpack
import numpy as np
from hypothesis import event

from swarm import messages, protocol, wire
from swarm.wire import ProtocolError

DECODERS: dict[str, Callable[[bytes], Any]] = {
    "sensors": protocol.decode_sensors,
    "cmd": protocol.decode_command,
    "leader": protocol.decode_leader,
    "operator": protocol.decode_operator,
    "world": protocol.decode_world_state,
}
KINDS = tuple(DECODERS)
MAX_MESSAGE = 200  # characters of a rejection message: short and one line, whatever came in

# --- reference model of the schema ---------------------------------------------------------------

REQUIRED = object()


class F(NamedTuple):
    """One field: `type` is uint, float, duration (float ≥ 0 or +inf), bool, choice, array or
    varray (any number of rows of `n` float64, up to `most` values)."""

    name: str
    type: str
    n: int = 0  # float64 count of an array (hand_poses: per hand, times the field n)
    choices: tuple[str, ...] = ()
    default: Any = REQUIRED  # a value for an optional field, or a factory (called when absent)
    low: str = ""  # "" (any), ">=0" or ">0"
    most: int = 0  # a varray's most values


def _arr(name: str, n: int, default: Any = REQUIRED) -> F:
    return F(name, "array", n, default=default)


def _rows(name: str, n: int, most: int) -> F:
    """An optional varray of rows of `n` (absent: no rows)."""
    return F(name, "varray", n, default=lambda: np.zeros((0, n)) if n > 1 else np.zeros(0), most=most)


SCHEMA: dict[str, tuple[F, ...]] = {
    "sensors": (
        F("seq", "uint"),
        F("t", "float"),
        F("grasp", "bool"),
        F("heading", "float"),
        _arr("q", 7),
        _arr("dq", 7),
        _arr("tau", 7),
        _arr("ft", 6),
        _arr("gravity", 3),
        _arr("base", 6),
        _arr("handle", 7, default=lambda: None),  # a joining robot's view of its handle
    ),
    "cmd": (
        F("seq", "uint"),
        _arr("tau", 7),
        F("status", "choice", choices=messages.AGENT_STATUSES),
        _arr("base", 3, default=lambda: None),
        F("grip", "choice", choices=messages.GRIPS, default=lambda: None),
    ),
    "leader": (
        F("action", "choice", choices=messages.LEADER_KINDS),
        _arr("force", 3),
        _arr("torque", 3),
        _arr("point", 3),
        F("frame", "choice", choices=messages.LEADER_FRAMES),
        F("duration", "duration"),
        F("ramp", "float", low=">=0"),
        F("start", "float", default=lambda: -1.0),
        _arr("wobble", 3, default=lambda: np.zeros(3)),
        F("wobble_period", "float", default=lambda: protocol.DEFAULT_WOBBLE_PERIOD_S, low=">0"),
        F("until_angle", "float", default=lambda: 0.0, low=">=0"),
        F("queued", "bool", default=lambda: False),
    ),
    "operator": (
        F("action", "choice", choices=messages.OPERATOR_ACTIONS),
        F("robot", "uint"),
    ),
    "world": (
        F("n", "uint"),  # before hand_poses, whose length it gives
        F("seq", "uint"),
        F("t", "float"),
        _arr("load_pose", 7),
        _arr("load_twist", 6),
        _arr("leader_wrench", 6),
        _arr("hand_poses", 7),
        F("answering", "uint"),
        F("stopped", "ids", default=lambda: ()),  # robot ids, 0 to n − 1
        F("contexts", "contexts", default=lambda: ()),  # a context index per robot, −1 unknown
        _rows("qpos", 1, messages.WORLD_MAX_QPOS),
        _rows("mocap_pos", 3, 3 * messages.WORLD_MAX_MOCAP),
        _rows("mocap_quat", 4, 4 * messages.WORLD_MAX_MOCAP),
        _arr("leader_point", 3, default=lambda: np.zeros(3)),
    ),
}
RECORDS = {
    "sensors": messages.SensorReading,
    "cmd": messages.Command,
    "leader": messages.LeaderPush,
    "operator": messages.OperatorCommand,
    "world": messages.WorldState,
}
FIELD_NAMES = sorted({f.name for fields in SCHEMA.values() for f in fields})
EXPONENT = 0x7FF0_0000_0000_0000  # the exponent bits of a float64


def _all_finite(raw: bytes) -> bool:
    """From the bits, not from float arithmetic: an exponent of all ones is inf or NaN."""
    bits = np.frombuffer(raw, dtype="<u8")
    return bool(((bits & EXPONENT) != EXPONENT).all())


def _judge_field(f: F, value: Any, values: dict[str, Any]) -> str | None:
    """The defect of one present field (None: fine, and its decoded value put in `values`)."""
    if f.type == "uint":
        if type(value) is not int:
            return "type"
        if value < 0:
            return "range"
    elif f.type == "bool":
        if type(value) is not bool:
            return "type"
    elif f.type == "choice":
        if type(value) is not str:
            return "type"
        if value not in f.choices:
            return "range"
    elif f.type in ("ids", "contexts"):
        if "n" not in values:
            return None  # n is rejected first
        lo, hi = (0, values["n"] - 1) if f.type == "ids" else (-1, 2**31 - 1)
        if type(value) is not list or not all(type(x) is int for x in value):
            return "type"
        if len(value) > values["n"]:
            return "length"
        if not all(lo <= x <= hi for x in value):
            return "range"
        value = tuple(value)
    elif f.type in ("float", "duration"):
        if f.type == "duration" and type(value) is float and value == math.inf:
            pass  # "until released"
        elif type(value) not in (int, float):
            return "type"
        elif not math.isfinite(value):
            return "nonfinite"
        value = float(value)
        if (f.low == ">=0" or f.type == "duration") and value < 0:
            return "range"
        if f.low == ">0" and not value > 0:
            return "range"
    elif f.type == "varray":
        if type(value) is not bytes:
            return "type"
        if len(value) % (8 * f.n) or len(value) > 8 * f.most:
            return "length"
        if not _all_finite(value):
            return "nonfinite"
        value = np.frombuffer(value, dtype="<f8")
        if f.n > 1:
            value = value.reshape(-1, f.n)
    else:
        n = f.n
        if f.name == "hand_poses":
            if "n" not in values:
                return None  # n is rejected first; the decoder never gets this far
            n *= values["n"]
        if type(value) is not bytes:
            return "type"
        if len(value) != 8 * n:
            return "length"
        if not _all_finite(value):
            return "nonfinite"
        value = np.frombuffer(value, dtype="<f8")
        if f.name == "hand_poses":
            value = value.reshape(n // 7, 7)
    values[f.name] = value
    return None


def judge(kind: str, obj: Any) -> Any:
    """The record an unpacked message must decode to, or the set of reasons it may be rejected
    for (the decoder reports the first defect it finds, in an order of its own)."""
    if not isinstance(obj, dict):
        return {"malformed"}
    # compared by value, as the decoder does, so 1.0 and True pass as version 1: a known laxity,
    # left as is since a type check would cost decode_sensors time on every message
    if obj.get("v") != wire.VERSION:
        return {"version"}
    if obj.get("kind") != kind:
        return {"kind"}
    values: dict[str, Any] = {}
    reasons = set()
    for f in SCHEMA[kind]:
        if f.name not in obj:
            if f.default is REQUIRED:
                reasons.add("missing")
            else:
                values[f.name] = f.default()
            continue
        reason = _judge_field(f, obj[f.name], values)
        if reason is not None:
            reasons.add(reason)
    return reasons or RECORDS[kind](**values)


def expect(kind: str, payload: bytes) -> Any:
    try:  # what counts as well-formed msgpack is msgpack's business; maps need str keys
        obj = msgpack.unpackb(payload, raw=False, strict_map_key=True)
    except Exception:
        return {"malformed"}
    return judge(kind, obj)


# --- checking one decode -------------------------------------------------------------------------


def decode(kind: str, payload: bytes) -> tuple[Any, ProtocolError | None]:
    """The decoder's record or its ProtocolError. Anything else it raises (a warning included)
    propagates and fails the property."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            return DECODERS[kind](payload), None
        except ProtocolError as exc:
            return None, exc


def assert_same(got: Any, want: Any, names: tuple[str, ...] | None = None) -> None:
    """Field by field: same types, floats and arrays bit for bit (so -0.0 is not 0.0)."""
    assert type(got) is type(want)
    for name in want._fields if names is None else names:
        a, b = getattr(got, name), getattr(want, name)
        if isinstance(b, np.ndarray):
            assert isinstance(a, np.ndarray) and a.dtype == np.float64, name
            assert a.shape == b.shape and a.tobytes() == np.asarray(b, dtype="<f8").tobytes(), name
        elif isinstance(b, float):
            assert type(a) is float and struct.pack("<d", a) == struct.pack("<d", b), name
        else:
            assert type(a) is type(b) and a == b, name


SHAPES = {(kind, f.name): (f.n,) for kind, fields in SCHEMA.items() for f in fields if f.type == "array"}
ROWS = {(kind, f.name): f.n for kind, fields in SCHEMA.items() for f in fields if f.type == "varray"}
CHOICES = {(kind, f.name): f.choices for kind, fields in SCHEMA.items() for f in fields if f.choices}


def assert_sane(kind: str, rec: Any) -> None:
    """What any accepted record must satisfy, independently of the message it came from."""
    assert type(rec) is RECORDS[kind]
    for name, value in zip(rec._fields, rec):
        if isinstance(value, np.ndarray):
            if (kind, name) in ROWS:
                n = ROWS[kind, name]
                shape = (len(value),) if n == 1 else (value.shape[0], n)
            else:
                shape = (rec.n, 7) if name == "hand_poses" else SHAPES[kind, name]
            assert value.shape == shape and value.dtype == np.float64, name
            assert np.isfinite(value).all(), name
        elif isinstance(value, bool):
            assert name in ("grasp", "queued")
        elif isinstance(value, int):
            assert value >= 0, name
        elif isinstance(value, float):
            assert math.isfinite(value) or (name == "duration" and value == math.inf), name
        elif isinstance(value, str):
            assert value in CHOICES[kind, name], name
        elif isinstance(value, tuple):  # the world's stopped robots and their contexts
            assert kind == "world" and len(value) <= rec.n and all(type(x) is int for x in value), name
            assert all(0 <= x < rec.n for x in value) if name == "stopped" else all(x >= -1 for x in value)
        else:
            assert value is None and (kind, name) in (("cmd", "base"), ("cmd", "grip"), ("sensors", "handle"))
    if kind == "leader":
        assert rec.duration >= 0 and rec.ramp >= 0 and rec.until_angle >= 0 and rec.wobble_period > 0


def check(kind: str, payload: bytes) -> str:
    """Decode `payload` as `kind` and hold the outcome against the reference model."""
    want = expect(kind, payload)
    got, err = decode(kind, payload)
    if isinstance(want, set):
        assert err is not None, f"{kind}: accepted a message with defects {sorted(want)}"
        assert err.reason in wire.REASONS
        assert err.reason in want, f"{kind}: rejected for {err.reason!r}, expected one of {sorted(want)}"
        text = str(err)
        assert text and len(text) <= MAX_MESSAGE and len(text.splitlines()) == 1, text[:400]
        outcome = err.reason
    else:
        assert err is None, f"{kind}: rejected a valid message ({err.reason}: {err})"
        assert_same(got, want)
        assert_sane(kind, got)
        outcome = "accepted"
    event(f"{kind}: {outcome}")
    return outcome
