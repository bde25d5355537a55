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

import struct
from typing import Any

import msgpack
import numpy as np
import pytest
from hypothesis import HealthCheck, given, note, settings
from hypothesis import strategies as st

from swarm import protocol, wire

from .fuzz_schema import KINDS, MAX_MESSAGE, SCHEMA, assert_same, assert_sane, check, decode
from .fuzz_strategies import (
    VALID,
    accepted_values,
    any_values,
    mutate,
    ok_keys,
    random_bytes,
    shaped_messages,
)

FUZZ = settings(
    database=None,
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.large_base_example],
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
    assert m["v"] == wire.VERSION and m["kind"] == kind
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
