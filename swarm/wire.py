"""The wire format under every codec of swarm/protocol.py: the schema version, msgpack and
float64 packing, `ProtocolError` and the strict field checks a decoder is made of."""

from __future__ import annotations

import math
from typing import Any

import msgpack
import numpy as np
from numpy.typing import ArrayLike

VERSION = 1
REASONS = ("malformed", "version", "kind", "missing", "type", "length", "nonfinite", "range")
_F64 = np.dtype("<f8")


class ProtocolError(ValueError):
    """A message that cannot be accepted; `reason` names the kind of defect."""

    def __init__(self, reason: str, message: str):
        assert reason in REASONS, reason
        super().__init__(message)
        self.reason = reason


def _packb(msg: dict[str, Any]) -> bytes:
    out: bytes = msgpack.packb(msg)
    return out


def pack_array(a: ArrayLike) -> bytes:
    return np.ascontiguousarray(a, dtype=_F64).tobytes()


def _brief(value: Any) -> str:
    """A received value for a rejection message: at most 40 characters, one line. (The builtin
    repr is unbounded, and raises RecursionError on a list nested 1000 deep, a 1 kB message.)"""
    import reprlib  # only ever needed for a rejection

    shown = reprlib.repr(value)  # depth-limited, long strings and containers abridged
    return shown if len(shown) <= 40 else shown[:37] + "..."


def _unpack(msg: Any, kind: str) -> dict[str, Any]:
    if not isinstance(msg, dict):
        raise ProtocolError("malformed", f"{kind}: not a msgpack map")
    if msg.get("v") != VERSION:
        raise ProtocolError("version", f"{kind}: unsupported schema version {_brief(msg.get('v'))}")
    if msg.get("kind") != kind:
        raise ProtocolError("kind", f"expected a {kind} message, got {_brief(msg.get('kind'))}")
    return msg


def _loads(payload: bytes, kind: str) -> dict[str, Any]:
    try:
        msg = msgpack.unpackb(payload, raw=False, strict_map_key=True)
    except Exception as exc:  # msgpack raises several unrelated types
        raise ProtocolError("malformed", f"{kind}: undecodable msgpack ({type(exc).__name__})") from None
    return _unpack(msg, kind)


def _field(msg: dict[str, Any], kind: str, name: str) -> Any:
    try:
        return msg[name]
    except KeyError:
        raise ProtocolError("missing", f"{kind}: missing field {name!r}") from None


def _array(msg: dict[str, Any], kind: str, name: str, n: int) -> np.ndarray:
    raw = _field(msg, kind, name)
    if not isinstance(raw, bytes):
        raise ProtocolError("type", f"{kind}.{name}: expected float64 bytes, got {type(raw).__name__}")
    if len(raw) != 8 * n:
        raise ProtocolError("length", f"{kind}.{name}: expected {n} float64, got {len(raw)} bytes")
    a = np.frombuffer(raw, dtype=_F64)
    if not np.isfinite(a).all():
        raise ProtocolError("nonfinite", f"{kind}.{name}: non-finite value")
    return a


def _bool(msg: dict[str, Any], kind: str, name: str, default: bool) -> bool:
    """An optional true/false field."""
    v = msg.get(name, default)
    if type(v) is not bool:
        raise ProtocolError("type", f"{kind}.{name}: expected true or false, got {type(v).__name__}")
    return v


def _int(msg: dict[str, Any], kind: str, name: str) -> int:
    v = _field(msg, kind, name)
    if not isinstance(v, int) or isinstance(v, bool):
        raise ProtocolError("type", f"{kind}.{name}: expected an integer, got {type(v).__name__}")
    if v < 0:
        raise ProtocolError("range", f"{kind}.{name}: negative ({v})")
    return v


def _float(msg: dict[str, Any], kind: str, name: str, default: float | None = None) -> float:
    if default is not None and name not in msg:
        return default
    v = _field(msg, kind, name)
    if not isinstance(v, (int, float)) or isinstance(v, bool):
        raise ProtocolError("type", f"{kind}.{name}: expected a number, got {type(v).__name__}")
    if not math.isfinite(v):
        raise ProtocolError("nonfinite", f"{kind}.{name}: non-finite value")
    return float(v)


def _choice(
    msg: dict[str, Any], kind: str, name: str, choices: tuple[str, ...], default: str | None = None
) -> str:
    v = msg.get(name, default) if default is not None else _field(msg, kind, name)
    if not isinstance(v, str):
        raise ProtocolError("type", f"{kind}.{name}: expected a string, got {type(v).__name__}")
    if v not in choices:
        raise ProtocolError("range", f"{kind}.{name}: {_brief(v)} is not one of {', '.join(choices)}")
    return v


def _optional_array(msg: dict[str, Any], kind: str, name: str, most: int, step: int) -> np.ndarray:
    """An optional float64 array of at most `most` values, a multiple of `step` of them
    (absent: empty), all finite."""
    raw = msg.get(name, b"")
    if not isinstance(raw, bytes):
        raise ProtocolError("type", f"{kind}.{name}: expected float64 bytes, got {type(raw).__name__}")
    if len(raw) % (8 * step) or len(raw) > 8 * most:
        what = f"{len(raw)} bytes, not a multiple of {step} float64 up to {most}"
        raise ProtocolError("length", f"{kind}.{name}: {what}")
    a = np.frombuffer(raw, dtype=_F64)
    if not np.isfinite(a).all():
        raise ProtocolError("nonfinite", f"{kind}.{name}: non-finite value")
    return a


def _ints(msg: dict[str, Any], kind: str, name: str, most: int, lo: int, hi: int) -> tuple[int, ...]:
    """An optional list of at most `most` integers in [lo, hi] (absent: empty)."""
    v = msg.get(name, [])
    if type(v) is not list or not all(type(x) is int for x in v):
        raise ProtocolError("type", f"{kind}.{name}: expected a list of integers")
    if len(v) > most:
        raise ProtocolError("length", f"{kind}.{name}: {len(v)} values for {most} robots")
    if not all(lo <= x <= hi for x in v):
        raise ProtocolError("range", f"{kind}.{name}: expected integers in [{lo}, {hi}]")
    return tuple(v)
