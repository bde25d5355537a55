"""The record's state-rate messages as protobuf: one table of fields, its schema and its codec.

The numeric topics of the record (swarm/record_format.py: /load, /leader, /internal, /mujoco,
/robot/{i}/state and /robot/{i}/agent) are protobuf messages: MCAP schema encoding `protobuf`,
the schema data a serialized `google.protobuf.FileDescriptorSet`, message encoding `protobuf`.
Foxglove reads them as it reads its own schemas; docs/record.md says how to read them with plain
`mcap` and `protobuf`.

`MESSAGES` is the one table: each message's fields, in field-number order (the first is field 1),
with the same names as the JSON messages of older records and the units of docs/record.md's
topic table (s, m, rad, N, N·m; poses [x, y, z, qw, qx, qy, qz]). The descriptors are built from
it in Python (`descriptor_pb2`, once, on first use), so there is no .proto file to compile and
no generated code. A field is never renumbered or removed: a new one goes at the end of its
message. `from_json` reads the JSON messages of older records into the values `decode` gives.

Float arrays are `repeated double` (packed), so every value round-trips exactly. A nested array
(rows of a fixed width, e.g. one wrench per grasp) is flattened row by row; `Field.width` says
how `decode` reshapes it. The codec here writes and reads the wire format itself, from and into
NumPy arrays, because the state rate makes it the record's hot path: packed doubles are an
array's bytes. It writes what the protobuf library parses (tests/unit/swarm/test_record_proto.py
checks it against the library's own message classes).
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Mapping
from functools import cache, partial
from typing import Any, NamedTuple

import numpy as np
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.message import DecodeError

from swarm.errors import MalformedMessage

DOUBLE, DOUBLES, BOOL, STRING = "double", "doubles", "bool", "string"
PACKAGE = "swarm"
FILE_NAME = "swarm/record.proto"


class Field(NamedTuple):
    """One field of a message: its name (the JSON key of older records), its kind (`DOUBLE`,
    `DOUBLES`: repeated double, `BOOL` or `STRING`) and, for `DOUBLES`, its row width (0: a flat
    array; k: rows of k values, decoded as an (n, k) array)."""

    name: str
    kind: str
    width: int = 0


def _f(name: str, width: int = 0) -> Field:
    return Field(name, DOUBLES, width)


T = Field("t", DOUBLE)  # s of sim time: every message's field 1
MESSAGES: dict[str, tuple[Field, ...]] = {
    "swarm.Load": (T, _f("pose"), _f("twist"), _f("com"), _f("contact")),
    "swarm.Leader": (T, _f("wrench"), _f("point")),
    "swarm.RobotState": (
        T,
        _f("q"),
        _f("dq"),
        _f("tau"),
        Field("cmd_step", DOUBLE),
        _f("ft"),
        _f("hand_pose"),
        _f("base_pose"),
        Field("grasped", BOOL),
        Field("stopped", BOOL),
        Field("status", STRING),
    ),
    "swarm.Internal": (
        T,
        _f("grasp_wrenches", 6),
        _f("grasp_points", 3),
        _f("internal_force", 3),
        _f("internal_moment", 3),
    ),
    "swarm.MujocoState": (T, _f("qpos"), _f("mocap_pos", 3), _f("mocap_quat", 4)),
    "swarm.AgentLog": (T, _f("wrench"), _f("beliefs", 5)),
}

_TYPES = {
    DOUBLE: descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE,
    DOUBLES: descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE,
    BOOL: descriptor_pb2.FieldDescriptorProto.TYPE_BOOL,
    STRING: descriptor_pb2.FieldDescriptorProto.TYPE_STRING,
}


def file_descriptor() -> Any:
    """The table as one proto3 `FileDescriptorProto` (package `swarm`, file `swarm/record.proto`)."""
    f = descriptor_pb2.FileDescriptorProto(name=FILE_NAME, package=PACKAGE, syntax="proto3")
    for full, fields in MESSAGES.items():
        m = f.message_type.add(name=full.removeprefix(PACKAGE + "."))
        for number, field in enumerate(fields, start=1):
            d = m.field.add(name=field.name, number=number, type=_TYPES[field.kind], label=_label(field))
            if field.kind == DOUBLES:
                d.options.packed = True  # proto3's default, said outright
    return f


def _label(f: Field) -> int:
    """A field's protobuf label: repeated for `DOUBLES`, else optional (proto3's plain field)."""
    d = descriptor_pb2.FieldDescriptorProto
    return int(d.LABEL_REPEATED if f.kind == DOUBLES else d.LABEL_OPTIONAL)


@cache
def schema_data() -> bytes:
    """The MCAP schema data of every message: a serialized `FileDescriptorSet` (one file, no
    imports), the same bytes for each channel."""
    fds = descriptor_pb2.FileDescriptorSet()
    fds.file.append(file_descriptor())
    return bytes(fds.SerializeToString())


@cache
def _pool() -> Any:
    pool = descriptor_pool.DescriptorPool()
    pool.Add(file_descriptor())
    return pool


@cache
def message_class(name: str) -> Any:
    """The protobuf library's own message class of `name` (e.g. "swarm.Load"), built from the
    same descriptors: for tools and tests. The record itself uses `encode` and `decode`."""
    return message_factory.GetMessageClass(_pool().FindMessageTypeByName(name))


def _varint(n: int) -> bytes:
    out = bytearray()
    while n > 0x7F:
        out.append((n & 0x7F) | 0x80)
        n >>= 7
    out.append(n)
    return bytes(out)


_LENGTHS = [_varint(n) for n in range(1 << 14)]  # every length of up to 2047 doubles, ready made


def _length(n: int) -> bytes:
    return _LENGTHS[n] if n < len(_LENGTHS) else _varint(n)


class _Spec(NamedTuple):
    """One message's codec tables, from its row of `MESSAGES`."""

    encoders: tuple[tuple[str, str, bytes], ...]  # (name, kind, key bytes), in field order
    by_number: tuple[tuple[str, str] | None, ...]  # field number → (name, kind)
    rows: tuple[tuple[str, int], ...]  # (name, width) of the nested arrays
    empty: dict[str, Any]  # each field's value when it is not on the wire


def _wire_type(kind: str) -> int:
    return {DOUBLE: 1, BOOL: 0}.get(kind, 2)  # 64-bit, varint, length-delimited


def _empty(f: Field) -> Any:
    if f.kind == DOUBLES:
        a = np.zeros((0, f.width) if f.width else 0)
        a.flags.writeable = False  # shared by every message that lacks the field
        return a
    return {DOUBLE: 0.0, BOOL: False, STRING: ""}[f.kind]


def _spec(fields: tuple[Field, ...]) -> _Spec:
    return _Spec(
        tuple((f.name, f.kind, _varint(k << 3 | _wire_type(f.kind))) for k, f in enumerate(fields, 1)),
        (None, *((f.name, f.kind) for f in fields)),
        tuple((f.name, f.width) for f in fields if f.width),
        {f.name: _empty(f) for f in fields},
    )


_SPECS = {name: _spec(fields) for name, fields in MESSAGES.items()}
_D = struct.Struct("<d")
_F64 = np.dtype("<f8")


def encode(name: str, msg: Mapping[str, Any]) -> bytes:
    """One message of schema `name` as protobuf bytes.

    Args:
        name: a schema of `MESSAGES`.
        msg: field name → value: a float (`DOUBLE`), anything NumPy takes as a float array
            (`DOUBLES`, nested rows flattened), a bool or a str. A field left out, an empty
            array or an empty str is not written (it decodes as 0, False, "" or an empty array).
    """
    parts: list[bytes] = []
    for key, kind, tag in _SPECS[name].encoders:
        v = msg.get(key)
        if v is None:
            continue
        if kind == DOUBLES:
            # an array of little-endian doubles already (the record's case) is taken as it is
            b = v.tobytes() if type(v) is np.ndarray and v.dtype is _F64 else np.asarray(v, _F64).tobytes()
            if b:
                parts += (tag, _length(len(b)), b)
        elif kind == DOUBLE:
            parts += (tag, _D.pack(v))
        elif kind == BOOL:
            parts += (tag, b"\x01" if v else b"\x00")
        elif v:
            b = v.encode()
            parts += (tag, _length(len(b)), b)
    return b"".join(parts)


def _read_varint(b: bytes, i: int) -> tuple[int, int]:
    out = shift = 0
    while True:
        c = b[i]
        out |= (c & 0x7F) << shift
        i += 1
        if c < 0x80:
            return out, i
        shift += 7


def decode(name: str, data: bytes) -> dict[str, Any]:
    """A message of schema `name` from its protobuf bytes: every field of the table, `DOUBLES`
    as read-only float64 arrays over `data` ((n, width) for rows), the rest as Python values (a
    field not on the wire: 0.0, False, "" or an empty array). Unknown fields are skipped, and a
    repeated double is read packed or not, whole or in parts, as protobuf allows.

    Raises:
        MalformedMessage: `data` is not a message of that schema (cut short, a field of another
            type, doubles or rows that are not whole).
    """
    spec = _SPECS[name]
    out = dict(spec.empty)
    fields = spec.by_number
    n, i = len(data), 0
    try:
        while i < n:
            key = data[i]
            i += 1
            if key >= 0x80:
                key, i = _read_varint(data, i - 1)
            number, wire = key >> 3, key & 7
            f = fields[number] if number < len(fields) else None
            if wire == 2:  # length-delimited: packed doubles, a str, or a field unknown here
                size = data[i]
                i += 1
                if size >= 0x80:
                    size, i = _read_varint(data, i - 1)
                if i + size > n:
                    raise MalformedMessage("a field runs past the message's end")
                if f is not None:
                    if f[1] == DOUBLES:
                        if size & 7:
                            raise MalformedMessage(f"{f[0]}: {size} bytes are not whole doubles")
                        _put(out, spec, f[0], np.frombuffer(data, _F64, size >> 3, i))
                    elif f[1] == STRING:
                        out[f[0]] = data[i : i + size].decode()
                    else:
                        raise MalformedMessage(f"{f[0]}: length-delimited, not a {f[1]}")
                i += size
            elif wire == 1:  # 64-bit: a double, or one element of an unpacked repeated double
                if i + 8 > n:
                    raise MalformedMessage("a double runs past the message's end")
                if f is not None:
                    if f[1] == DOUBLE:
                        out[f[0]] = _D.unpack_from(data, i)[0]
                    elif f[1] == DOUBLES:
                        _put(out, spec, f[0], np.frombuffer(data, _F64, 1, i))
                    else:
                        raise MalformedMessage(f"{f[0]}: a 64-bit value, not a {f[1]}")
                i += 8
            elif wire == 0:  # varint: a bool
                v, i = _read_varint(data, i)
                if f is not None:
                    if f[1] != BOOL:
                        raise MalformedMessage(f"{f[0]}: a varint, not a {f[1]}")
                    out[f[0]] = bool(v)
            elif wire == 5 and f is None:  # 32-bit, of a field unknown here
                i += 4
            else:
                raise MalformedMessage(f"field {number}: wire type {wire}, which no field here has")
    except IndexError:
        raise MalformedMessage("the message is cut short") from None
    except UnicodeDecodeError as exc:
        raise MalformedMessage(f"a str that is not UTF-8: {exc.reason}") from None
    if i != n:
        raise MalformedMessage("the last field runs past the message's end")
    for field, width in spec.rows:
        a = out[field]
        if a.ndim == 1:
            if a.size % width:
                raise MalformedMessage(f"{field}: {a.size} values are not rows of {width}")
            out[field] = a.reshape(-1, width)
    return out


def _put(out: dict[str, Any], spec: _Spec, key: str, a: np.ndarray) -> None:
    """A repeated double's values, after any that came before (a field may come in parts)."""
    before = out[key]
    out[key] = a if before is spec.empty[key] else np.concatenate([before, a])


def recorded_fields(schema_data: bytes, name: str) -> dict[str, tuple[int, int, int]]:
    """Message `name`'s fields in a record's own schema data (a serialized FileDescriptorSet), as
    field name → (number, protobuf type, protobuf label).

    Raises:
        MalformedMessage: the data is not a FileDescriptorSet, or it does not define `name`.
    """
    fds = descriptor_pb2.FileDescriptorSet()
    try:
        fds.ParseFromString(schema_data)
    except DecodeError as exc:
        raise MalformedMessage(f"the schema of {name} is not a FileDescriptorSet: {exc}") from None
    for f in fds.file:
        for m in f.message_type:
            if f"{f.package}.{m.name}".lstrip(".") == name:
                return {d.name: (d.number, d.type, d.label) for d in m.field}
    raise MalformedMessage(f"the schema data does not define {name}")


def decoder(name: str, schema_data: bytes) -> Callable[[bytes], dict[str, Any]]:
    """`decode` for messages of `name` written with the schema `schema_data` (a record's own):
    a field the table has and that schema lacks (a record from before the field) is left out of
    each message, as it was absent from the JSON of its time.

    Raises:
        MalformedMessage: the schema does not define `name`, or gives one of its fields another
            number or type than `MESSAGES` (written by an incompatible version).
    """
    theirs = recorded_fields(schema_data, name)
    missing = []
    for number, f in enumerate(MESSAGES[name], start=1):
        ours = (number, _TYPES[f.kind], _label(f))
        if f.name not in theirs:
            missing.append(f.name)
        elif theirs[f.name] != ours:
            raise MalformedMessage(
                f"{name}.{f.name} is field, type, label {theirs[f.name]} in the record, {ours} here: "
                "another version wrote it"
            )
    if not missing:
        return partial(decode, name)

    def without_missing(data: bytes) -> dict[str, Any]:
        out = decode(name, data)
        for key in missing:
            del out[key]
        return out

    return without_missing


def from_json(name: str, msg: Any) -> dict[str, Any]:
    """A JSON message of schema `name` (a record from before protobuf) with the values and types
    `decode` gives: arrays as float64 arrays ((n, width) for rows), `t` and `DOUBLE`s as floats.
    A field it lacks stays out (as `decoder` leaves out one its schema lacks); a key the table
    does not have is kept as it is.

    Raises:
        MalformedMessage: not an object, no number `t`, or a field of another kind or shape.
    """
    if not isinstance(msg, dict):
        raise MalformedMessage(f"a JSON {type(msg).__name__}, not an object")
    if "t" not in msg:
        raise MalformedMessage("no t")
    out = dict(msg)
    for f in MESSAGES[name]:
        v = msg.get(f.name)
        if v is None and f.name in msg:
            raise MalformedMessage(f"{f.name}: null, not a {f.kind}")
        if v is None:
            continue
        if f.kind == DOUBLES:
            out[f.name] = _array(f, v)
        elif f.kind == DOUBLE:
            if type(v) not in (int, float):
                raise MalformedMessage(f"{f.name}: a JSON {type(v).__name__}, not a number")
            out[f.name] = float(v)
        elif type(v) is not (bool if f.kind == BOOL else str):
            raise MalformedMessage(f"{f.name}: a JSON {type(v).__name__}, not a {f.kind}")
    return out


def _array(f: Field, v: Any) -> np.ndarray:
    """A JSON list as `decode`'s array of field `f`: flat, or (n, width) rows."""
    what = f"rows of {f.width} numbers" if f.width else "a flat array of numbers"
    if not isinstance(v, list):
        raise MalformedMessage(f"{f.name}: a JSON {type(v).__name__}, not {what}")
    try:
        a = np.array(v, dtype=_F64)
    except (ValueError, TypeError):  # ragged, or not numbers
        raise MalformedMessage(f"{f.name}: not {what}") from None
    if not f.width and a.ndim == 1:
        return a
    if f.width and ((a.ndim == 2 and a.shape[1] == f.width) or (a.ndim == 1 and a.size == 0)):
        return a.reshape(-1, f.width)
    raise MalformedMessage(f"{f.name}: an array of shape {a.shape}, not {what}")
