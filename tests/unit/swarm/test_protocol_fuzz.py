"""Property-based fuzzing of the wire decoders (issue 10).

Every decoder, fed anything at all, either returns a record whose values are finite and in range
or raises `ProtocolError` with a reason from `REASONS`: never another exception, and never a
warning (decoding runs with warnings turned into errors, as under `python -W error`).

The inputs are random bytes, random msgpack structures, and valid messages with random
mutations. Each outcome is compared with `judge`, a reference model of the schema written from
the README's "Messages" table: a valid message must decode to exactly what it holds (arrays
bitwise), an invalid one must be rejected for one of the defects it has (exactly that one when it
has a single defect). Round trips check `decode(encode(x)) == x` bit for bit.

Reproducible: no example database, derandomized. `--hypothesis-show-statistics` lists the
number of examples and the outcomes (`event`s) of each property.
"""

from __future__ import annotations

import math
import struct
import sys
import warnings
from collections.abc import Callable
from typing import Any, NamedTuple

import msgpack
import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, note, settings
from hypothesis import strategies as st

from swarm import protocol
from swarm.protocol import ProtocolError

FUZZ = settings(
    database=None,
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.large_base_example],
)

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
        F("status", "choice", choices=protocol.AGENT_STATUSES),
        _arr("base", 3, default=lambda: None),
        F("grip", "choice", choices=protocol.GRIPS, default=lambda: None),
    ),
    "leader": (
        F("action", "choice", choices=protocol.LEADER_KINDS),
        _arr("force", 3),
        _arr("torque", 3),
        _arr("point", 3),
        F("frame", "choice", choices=protocol.LEADER_FRAMES),
        F("duration", "duration"),
        F("ramp", "float", low=">=0"),
        F("start", "float", default=lambda: -1.0),
        _arr("wobble", 3, default=lambda: np.zeros(3)),
        F("wobble_period", "float", default=lambda: protocol.DEFAULT_WOBBLE_PERIOD_S, low=">0"),
        F("until_angle", "float", default=lambda: 0.0, low=">=0"),
        F("queued", "bool", default=lambda: False),
    ),
    "operator": (
        F("action", "choice", choices=protocol.OPERATOR_ACTIONS),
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
        _rows("qpos", 1, protocol.WORLD_MAX_QPOS),
        _rows("mocap_pos", 3, 3 * protocol.WORLD_MAX_MOCAP),
        _rows("mocap_quat", 4, 4 * protocol.WORLD_MAX_MOCAP),
        _arr("leader_point", 3, default=lambda: np.zeros(3)),
    ),
}
RECORDS = {
    "sensors": protocol.SensorReading,
    "cmd": protocol.Command,
    "leader": protocol.LeaderPush,
    "operator": protocol.OperatorCommand,
    "world": protocol.WorldState,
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
    if obj.get("v") != protocol.VERSION:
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
        assert err.reason in protocol.REASONS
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


# --- strategies: valid messages ------------------------------------------------------------------

finite = st.floats(allow_nan=False, allow_infinity=False)  # -0.0, subnormals and ±1.8e308 too
non_negative = st.floats(min_value=0.0, allow_infinity=False) | st.just(-0.0)
positive = st.floats(min_value=0.0, exclude_min=True, allow_infinity=False)
uint = st.integers(0, 2**64 - 1) | st.sampled_from([0, 2**63 - 1, 2**63, 2**64 - 1])


def vec(n: int) -> st.SearchStrategy[np.ndarray]:
    return st.lists(finite, min_size=n, max_size=n).map(lambda v: np.array(v, dtype=np.float64))


@st.composite
def valid_sensors(draw: st.DrawFn) -> tuple[bytes, Any]:
    seq, t, grasp, heading = draw(uint), draw(finite), draw(st.booleans()), draw(finite)
    a = {f.name: draw(vec(f.n)) for f in SCHEMA["sensors"] if f.type == "array" and f.name != "handle"}
    handle = draw(st.none() | vec(7))
    q, dq, tau, ft, g = a["q"], a["dq"], a["tau"], a["ft"], a["gravity"]
    payload = protocol.encode_sensors(seq, t, q, dq, tau, ft, g, grasp, a["base"], heading, handle)
    return payload, protocol.SensorReading(seq=seq, t=t, grasp=grasp, heading=heading, handle=handle, **a)


@st.composite
def valid_command(draw: st.DrawFn) -> tuple[bytes, Any]:
    seq, tau = draw(uint), draw(vec(7))
    status, base = draw(st.sampled_from(protocol.AGENT_STATUSES)), draw(st.none() | vec(3))
    grip = draw(st.none() | st.sampled_from(protocol.GRIPS))
    return protocol.encode_command(seq, tau, status, base, grip), protocol.Command(
        seq, tau, status, base, grip
    )


@st.composite
def valid_leader(draw: st.DrawFn) -> tuple[bytes, Any]:
    want = protocol.LeaderPush(
        action=draw(st.sampled_from(protocol.LEADER_KINDS)),
        force=draw(vec(3)),
        torque=draw(vec(3)),
        point=draw(vec(3)),
        frame=draw(st.sampled_from(protocol.LEADER_FRAMES)),
        duration=draw(non_negative | st.just(math.inf)),
        ramp=draw(non_negative),
        start=draw(finite),
        wobble=draw(vec(3)),
        wobble_period=draw(positive),
        until_angle=draw(non_negative),
        queued=draw(st.booleans()),
    )
    kw = want._asdict()
    kw["kind"] = kw.pop("action")
    return protocol.encode_leader(**kw), want


@st.composite
def valid_operator(draw: st.DrawFn) -> tuple[bytes, Any]:
    action, robot = draw(st.sampled_from(protocol.OPERATOR_ACTIONS)), draw(uint)
    return protocol.encode_operator(action, robot), protocol.OperatorCommand(action, robot)


@st.composite
def valid_world(draw: st.DrawFn) -> tuple[bytes, Any]:
    n, k = draw(st.integers(0, 6)), draw(st.integers(0, 3))
    hands = draw(st.lists(finite, min_size=7 * n, max_size=7 * n))
    want = protocol.WorldState(
        seq=draw(uint),
        t=draw(finite),
        n=n,
        load_pose=draw(vec(7)),
        load_twist=draw(vec(6)),
        leader_wrench=draw(vec(6)),
        hand_poses=np.array(hands, dtype=np.float64).reshape(n, 7),
        answering=draw(uint),
        stopped=tuple(draw(st.lists(st.integers(0, max(n - 1, 0)), max_size=n))) if n else (),
        contexts=tuple(draw(st.lists(st.integers(-1, 5), min_size=n, max_size=n))),
        qpos=np.array(draw(st.lists(finite, max_size=40)), dtype=np.float64),
        mocap_pos=np.array(draw(st.lists(finite, min_size=3 * k, max_size=3 * k)), dtype=np.float64).reshape(
            k, 3
        ),
        mocap_quat=np.array(draw(st.lists(finite, min_size=4 * k, max_size=4 * k)), dtype=np.float64).reshape(
            k, 4
        ),
        leader_point=draw(vec(3)),
    )
    kw = want._asdict()
    del kw["n"]
    return protocol.encode_world_state(**kw), want


VALID = {
    "sensors": valid_sensors(),
    "cmd": valid_command(),
    "leader": valid_leader(),
    "operator": valid_operator(),
    "world": valid_world(),
}

# --- strategies: anything msgpack can carry ------------------------------------------------------

INT_EDGES = [0, 1, -1, 127, 128, 255, 256, -32, -33, 2**16, 2**31 - 1, -(2**31), 2**32]
INT_EDGES += [2**63 - 1, 2**63, -(2**63), 2**64 - 1]
ints = st.integers(-(2**63), 2**64 - 1) | st.sampled_from(INT_EDGES)
NONFINITE_BITS = [
    0x7FF0_0000_0000_0000,  # inf
    0xFFF0_0000_0000_0000,  # -inf
    0x7FF8_0000_0000_0000,  # quiet NaN
    0xFFF8_0000_0000_0000,  # negative quiet NaN
    0x7FF0_0000_0000_0001,  # signalling NaN
    0x7FF4_0000_0000_0000,  # signalling NaN
    0xFFFF_FFFF_FFFF_FFFF,
]


def _bits(b: int) -> float:
    x: float = struct.unpack("<d", struct.pack("<Q", b))[0]
    return x


FLOAT_EDGES = [-0.0, 0.0, 5e-324, sys.float_info.max, -sys.float_info.max, 1e154, 2e154]
FLOAT_EDGES += [_bits(b) for b in NONFINITE_BITS]
floats = st.floats() | st.sampled_from(FLOAT_EDGES)


def f64(values: list[float]) -> bytes:
    return struct.pack(f"<{len(values)}d", *values)


array_bytes = st.lists(floats, max_size=12).map(f64)  # float64 bytes, of any length and value
scalars = st.none() | st.booleans() | ints | floats | st.text(max_size=12) | st.binary(max_size=64)
extensions = st.builds(msgpack.ExtType, st.integers(0, 127), st.binary(max_size=12))
timestamps = st.builds(msgpack.Timestamp, st.integers(-(2**63), 2**63 - 1), st.integers(0, 999_999_999))
leaves = scalars | array_bytes | extensions | timestamps
str_keys = st.text(max_size=8) | st.sampled_from(FIELD_NAMES + ["v", "kind"])
ok_keys = str_keys | st.binary(max_size=6)  # the only keys `strict_map_key` lets through
other_keys = ints | st.none() | st.booleans() | st.floats(allow_nan=False)
accepted_values = st.recursive(  # all of it gets through msgpack.unpackb as the decoders call it
    leaves, lambda c: st.lists(c, max_size=4) | st.dictionaries(ok_keys, c, max_size=4), max_leaves=12
)
any_values = st.recursive(
    leaves,
    lambda c: (
        st.lists(c, max_size=4)
        | st.dictionaries(ok_keys, c, max_size=4)
        | st.dictionaries(other_keys, c, max_size=3)
    ),
    max_leaves=16,
)


def field_values(f: F) -> st.SearchStrategy[Any]:
    """Values of about the right shape for a field: right, or wrong in one way or another."""
    if f.type == "uint":
        return ints
    if f.type in ("float", "duration"):
        return floats | ints
    if f.type == "bool":
        return st.booleans() | st.sampled_from([0, 1, None, "true"])
    if f.type == "choice":
        every = protocol.AGENT_STATUSES + protocol.LEADER_KINDS + protocol.LEADER_FRAMES
        return st.sampled_from(f.choices) | st.sampled_from(every + protocol.OPERATOR_ACTIONS) | st.text()
    if f.type in ("ids", "contexts"):
        return st.lists(ints | st.sampled_from([-1, 0, 1, 2, True, 1.0, "0"]), max_size=8)
    if f.type == "varray":
        rows = st.integers(0, 4).flatmap(lambda k: st.lists(floats, min_size=k * f.n, max_size=k * f.n))
        return rows.map(f64) | array_bytes
    n = f.n if f.name != "hand_poses" else 7 * 2
    exact = st.lists(floats, min_size=n, max_size=n).map(f64)
    return exact | st.binary(min_size=8 * n, max_size=8 * n) | array_bytes


@st.composite
def shaped_messages(draw: st.DrawFn) -> dict[Any, Any]:
    """A map that looks like a message of some kind, with fields of about the right type."""
    kind = draw(st.sampled_from(KINDS))

    def mostly(good: st.SearchStrategy[Any]) -> Any:  # 3 in 4 of about the right type
        return draw(good if draw(st.integers(0, 3)) else any_values)

    msg: dict[Any, Any] = {
        "v": mostly(st.just(protocol.VERSION)),
        "kind": mostly(st.just(kind) | st.sampled_from(KINDS)),
    }
    for f in SCHEMA[kind]:
        if draw(st.integers(0, 9)):  # present
            msg[f.name] = mostly(field_values(f))
    if kind == "world" and draw(st.booleans()):
        msg["n"] = 2  # field_values gives hand_poses the length of two hands
    return msg


# --- strategies: bytes ---------------------------------------------------------------------------

# headers that claim far more data than follows (str32, bin32, array32, map32, ext32, str16,
# array16, map16), and timestamps of a length msgpack rejects
HUGE_HEADERS = [
    b"\xdb\xff\xff\xff\xff",
    b"\xc6\xff\xff\xff\xff",
    b"\xc6\x7f\xff\xff\xff",
    b"\xdd\xff\xff\xff\xff",
    b"\xdf\xff\xff\xff\xff",
    b"\xc9\xff\xff\xff\xff\x05",
    b"\xda\xff\xff",
    b"\xdc\xff\xff",
    b"\xde\xff\xff",
    b"\xd4\xff",  # a timestamp (extension -1) of 1 byte: only 4, 8 and 12 are valid
    b"\xc7\x05\xff",
    b"\xd7\xff",
]
DEPTHS = st.integers(0, 1100) | st.sampled_from([900, 999, 1000, 1023, 1024, 1025])


@st.composite
def nested_bombs(draw: st.DrawFn) -> bytes:
    """Arrays or maps nested up to beyond msgpack's depth limit, alone or as a message's field."""
    opening = draw(st.sampled_from([b"\x91", b"\x81\xa1a", b"\x81\xa1v"]))
    leaf = draw(st.sampled_from([b"\xc0", b"\x01", b"\xa0", b"\x80", b"\x90"]))
    nested = opening * draw(DEPTHS) + leaf
    kind = draw(st.sampled_from(KINDS))
    where = draw(st.sampled_from(["alone", "v", "kind"] + FIELD_NAMES))
    if where == "alone":
        return nested
    if where == "v":
        return b"\x81\xa1v" + nested
    if where == "kind":
        return b"\x82\xa1v\x01\xa4kind" + nested
    return b"\x83\xa1v\x01\xa4kind" + msgpack.packb(kind) + msgpack.packb(where) + nested


@st.composite
def corrupted(draw: st.DrawFn) -> bytes:
    """A valid message, truncated, with bytes flipped, inserted or dropped."""
    payload = bytearray(draw(st.sampled_from(KINDS).flatmap(lambda k: VALID[k]))[0])
    for _ in range(draw(st.integers(1, 4))):
        i = draw(st.integers(0, len(payload)))
        op = draw(st.sampled_from(["truncate", "flip", "insert", "delete"]))
        if op == "truncate":
            del payload[i:]
        elif op == "flip" and i < len(payload):
            payload[i] ^= draw(st.integers(1, 255))
        elif op == "insert":
            payload[i:i] = draw(st.binary(min_size=1, max_size=9))
        elif op == "delete":
            del payload[i : i + draw(st.integers(1, 9))]
    return bytes(payload)


random_bytes = (
    st.binary(max_size=512)
    | st.builds(bytes.__add__, st.sampled_from(HUGE_HEADERS), st.binary(max_size=64))
    | st.builds(bytes.__mul__, st.binary(min_size=1, max_size=3), st.integers(1 << 16, 1 << 20))  # ≤ 3 MB
    | nested_bombs()
    | corrupted()
)

# --- properties ----------------------------------------------------------------------------------


@settings(FUZZ, max_examples=400)
@given(payload=random_bytes)
def test_random_bytes_raise_only_protocol_errors(payload):
    for kind in KINDS:
        check(kind, payload)


@settings(FUZZ, max_examples=300)
@given(obj=any_values | shaped_messages())
def test_random_msgpack_structures_raise_only_protocol_errors(obj):
    payload = msgpack.packb(obj)
    for kind in KINDS:
        check(kind, payload)


@pytest.mark.parametrize("kind", KINDS)
@settings(FUZZ, max_examples=100)
@given(data=st.data())
def test_round_trip_is_exact(kind, data):
    payload, want = data.draw(VALID[kind])
    got, err = decode(kind, payload)
    assert err is None, f"{kind}: rejected its own encoding ({err.reason}: {err})"
    assert_same(got, want)
    assert_sane(kind, got)
    m = msgpack.unpackb(payload, raw=False)
    assert m["v"] == protocol.VERSION and m["kind"] == kind
    for name, value in want._asdict().items():  # arrays travel as raw little-endian float64
        if isinstance(value, np.ndarray):
            assert m[name] == value.astype("<f8").tobytes(), name


@pytest.mark.parametrize("kind", KINDS)
@settings(FUZZ, max_examples=40)
@given(data=st.data())
def test_unknown_extra_fields_are_ignored(kind, data):
    payload, want = data.draw(VALID[kind])
    msg = msgpack.unpackb(payload, raw=False)
    known = {f.name for f in SCHEMA[kind]} | {"v", "kind"}
    extra = data.draw(st.dictionaries(ok_keys.filter(lambda k: k not in known), accepted_values, min_size=1))
    msg.update(extra)
    payload = msgpack.packb(msg)
    assert check(kind, payload) == "accepted"
    got, _ = decode(kind, payload)
    assert_same(got, want)


# what `mutate` may do to a valid message; it records in `touched` the fields it changed
MUTATIONS = ("drop", "retype", "array", "uint", "float", "choice", "nonfinite", "extra", "strange-key")
MUTATIONS += ("version", "kind", "ids")


def _retyped(value: Any) -> st.SearchStrategy[Any]:
    """`value` as another msgpack type: a number as a string, an array as a list, and so on."""
    options: list[Any] = [None, True, False, "", [value], {"x": value}]
    if isinstance(value, bytes):
        options += [np.frombuffer(value[: len(value) // 8 * 8], dtype="<f8").tolist(), value.hex()]
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        options += [str(value), f64([float(value)]), float(value)]
        if -(2**63) <= -value <= 2**64 - 1:
            options.append(-value)
        if isinstance(value, float) and math.isfinite(value) and abs(value) < 2**63:
            options.append(int(value))
    elif isinstance(value, str):
        options += [value.encode(), 0, 1.0]
    return st.sampled_from(options) | accepted_values


def mutate(data: st.DataObject, kind: str, msg: dict[Any, Any], touched: set[Any]) -> None:
    fields = {f.name: f for f in SCHEMA[kind]}
    op = data.draw(st.sampled_from(MUTATIONS), label="mutation")
    if op == "drop" and msg:
        name = data.draw(st.sampled_from(sorted(msg, key=repr)), label="drop")
        del msg[name]
        touched.add(name)
    elif op == "retype":
        name = data.draw(st.sampled_from(sorted(fields) + ["v", "kind"]), label="retype")
        msg[name] = data.draw(_retyped(msg.get(name)), label=f"{name} =")
        touched.add(name)
    elif op == "array" and kind != "operator":  # the one kind without arrays
        arrays = [f for f in fields.values() if f.type in ("array", "varray")]
        f = data.draw(st.sampled_from(arrays), label="array")
        raw = msg.get(f.name)
        raw = raw if isinstance(raw, bytes) else bytes(8 * f.n)
        how = data.draw(st.sampled_from(["short", "long", "odd", "nonfinite", "bits"]), label=f.name)
        if how == "short":
            raw = raw[: data.draw(st.integers(0, max(0, len(raw) - 1)))]
        elif how == "long":
            raw += data.draw(st.binary(min_size=1, max_size=24))
        elif how == "odd":
            raw = raw[:-1] if raw and data.draw(st.booleans()) else raw + b"\x00"
        elif how == "nonfinite" and raw:
            i = data.draw(st.integers(0, len(raw) // 8 - 1))
            bad = struct.pack("<Q", data.draw(st.sampled_from(NONFINITE_BITS)))
            raw = raw[: 8 * i] + bad + raw[8 * i + 8 :]
        elif how == "bits":  # any bit pattern of the right length
            raw = data.draw(st.binary(min_size=len(raw), max_size=len(raw)))
        msg[f.name] = raw
        touched.add(f.name)
    elif op in ("uint", "float", "choice"):
        kinds = ("float", "duration") if op == "float" else (op,)
        names = [f.name for f in fields.values() if f.type in kinds]
        if names:
            name = data.draw(st.sampled_from(names), label=op)
            msg[name] = data.draw(field_values(fields[name]), label=f"{name} =")
            touched.add(name)
    elif op == "ids" and kind == "world":  # the lists of robot ids and contexts
        name = data.draw(st.sampled_from(["stopped", "contexts"]), label="ids")
        msg[name] = data.draw(field_values(fields[name]), label=f"{name} =")
        touched.add(name)
    elif op == "extra":
        key = data.draw(ok_keys.filter(lambda k: k not in fields and k not in ("v", "kind")), label="extra")
        msg[key] = data.draw(accepted_values, label=f"{key!r} =")
    elif op == "strange-key":  # a key that is not a string, at the top or in a field: malformed
        strange = {data.draw(other_keys, label="key"): data.draw(leaves)}
        if data.draw(st.booleans(), label="nested"):
            msg[data.draw(st.sampled_from(sorted(fields) + ["extra"]), label="in")] = strange
        else:
            msg.update(strange)
    elif op == "nonfinite" and kind != "operator":
        f = data.draw(st.sampled_from([f for f in fields.values() if f.type != "uint"]), label="nonfinite")
        bits = data.draw(st.sampled_from(NONFINITE_BITS), label="bits")
        if f.type in ("float", "duration"):
            msg[f.name] = _bits(bits)  # inf is a valid duration
        elif f.type == "array":
            raw = msg.get(f.name)
            raw = raw if isinstance(raw, bytes) and len(raw) >= 8 else bytes(8 * f.n)
            i = data.draw(st.integers(0, len(raw) // 8 - 1), label="at")
            msg[f.name] = raw[: 8 * i] + struct.pack("<Q", bits) + raw[8 * i + 8 :]
        touched.add(f.name)
    elif op == "version":
        bad = [0, 2, -1, 1.0, True, "1", b"\x01", None, 2**64 - 1, [1], {"v": 1}]
        msg["v"] = data.draw(st.sampled_from(bad) | accepted_values, label="v =")
    elif op == "kind":
        others = list(KINDS) + ["", "Sensors", "sensor", "command", "world_state"]
        msg["kind"] = data.draw(st.sampled_from(others) | st.text() | accepted_values, label="kind =")


@pytest.mark.parametrize("kind", KINDS)
@settings(FUZZ, max_examples=200)
@given(data=st.data())
def test_mutated_messages(kind, data):
    payload, original = data.draw(VALID[kind], label="valid")
    msg = msgpack.unpackb(payload, raw=False)
    touched: set[Any] = set()
    for _ in range(data.draw(st.integers(1, 3), label="mutations")):
        mutate(data, kind, msg, touched)
    note(f"touched {sorted(touched, key=repr)}")
    outcome = check(kind, msgpack.packb(msg))
    if outcome == "accepted":  # what the mutations left alone decodes to what was encoded
        got, _ = decode(kind, msgpack.packb(msg))
        kept = tuple(name for name in original._fields if name not in touched)
        if kind == "world" and "n" in touched:
            kept = tuple(name for name in kept if name != "hand_poses")
        assert_same(got, original, kept)


# --- the defects the fuzzing found, as plain regression tests ------------------------------------


@pytest.mark.parametrize("depth", [900, 1000, 1023])
@pytest.mark.parametrize("where", ["v", "kind"])
def test_deeply_nested_version_or_kind_is_rejected(depth, where):
    """A ~1 kB message whose `v` (or `kind`) is a list nested 1000 deep made the builtin repr in
    the rejection message raise RecursionError, which the server's receive loop does not catch."""
    nested = b"\x91" * depth + b"\xc0"
    payload = b"\x81\xa1v" + nested if where == "v" else b"\x82\xa1v\x01\xa4kind" + nested
    for kind in KINDS:
        got, err = decode(kind, payload)
        assert got is None and err is not None and err.reason == ("version" if where == "v" else "kind")
        assert len(str(err)) <= MAX_MESSAGE


def test_long_unknown_choice_gives_a_short_message():
    payload = protocol.encode_command(1, np.zeros(7), "x" * 1_000_000)
    got, err = decode("cmd", payload)
    assert err is not None and err.reason == "range" and len(str(err)) <= MAX_MESSAGE


def test_sensor_decode_is_warning_free_with_warnings_as_errors():
    """Values beyond 1e154 overflow decode_sensors' quick finiteness check (a dot product), and a
    signalling NaN makes it raise the invalid flag; with warnings as errors either escaped as a
    RuntimeWarning. Now the large values are accepted and the NaN rejected as non-finite."""
    big = np.full(7, 1e300)
    payload = protocol.encode_sensors(1, 0.1, big, -big, big, big[:6], big[:3], base=big[:6])
    got, err = decode("sensors", payload)
    assert err is None
    np.testing.assert_array_equal(got.q, big)
    np.testing.assert_array_equal(got.dq, -big)
    msg = msgpack.unpackb(payload, raw=False)
    msg["dq"] = struct.pack("<Q", 0x7FF0_0000_0000_0001) * 7  # signalling NaNs
    got, err = decode("sensors", msgpack.packb(msg))
    assert got is None and err is not None and err.reason == "nonfinite"
