"""The wire fuzzing's inputs (test_protocol_fuzz.py): valid messages of each kind, anything msgpack
can carry, hostile bytes, and the mutations of a valid message."""

from __future__ import annotations

import math
import struct
import sys
from typing import Any

import msgpack
import numpy as np
from hypothesis import strategies as st

from swarm import messages, protocol, wire

from .fuzz_schema import FIELD_NAMES, KINDS, SCHEMA, F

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
    return payload, messages.SensorReading(seq=seq, t=t, grasp=grasp, heading=heading, handle=handle, **a)


@st.composite
def valid_command(draw: st.DrawFn) -> tuple[bytes, Any]:
    seq, tau = draw(uint), draw(vec(7))
    status, base = draw(st.sampled_from(messages.AGENT_STATUSES)), draw(st.none() | vec(3))
    grip = draw(st.none() | st.sampled_from(messages.GRIPS))
    return protocol.encode_command(seq, tau, status, base, grip), messages.Command(
        seq, tau, status, base, grip
    )


@st.composite
def valid_leader(draw: st.DrawFn) -> tuple[bytes, Any]:
    want = messages.LeaderPush(
        action=draw(st.sampled_from(messages.LEADER_KINDS)),
        force=draw(vec(3)),
        torque=draw(vec(3)),
        point=draw(vec(3)),
        frame=draw(st.sampled_from(messages.LEADER_FRAMES)),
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
    action, robot = draw(st.sampled_from(messages.OPERATOR_ACTIONS)), draw(uint)
    return protocol.encode_operator(action, robot), messages.OperatorCommand(action, robot)


@st.composite
def valid_world(draw: st.DrawFn) -> tuple[bytes, Any]:
    n, k = draw(st.integers(0, 6)), draw(st.integers(0, 3))
    hands = draw(st.lists(finite, min_size=7 * n, max_size=7 * n))
    want = messages.WorldState(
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
        every = messages.AGENT_STATUSES + messages.LEADER_KINDS + messages.LEADER_FRAMES
        return st.sampled_from(f.choices) | st.sampled_from(every + messages.OPERATOR_ACTIONS) | st.text()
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
        "v": mostly(st.just(wire.VERSION)),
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
