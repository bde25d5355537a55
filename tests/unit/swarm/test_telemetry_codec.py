"""The agent's telemetry message (agent i → server, into the record only): round trips, and
fuzzing: anything at all either decodes to finite, bounded values or is refused with a reason."""

from __future__ import annotations

import math
import warnings

import msgpack
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from swarm import messages, telemetry_codec, wire
from swarm.messages import Switch
from swarm.wire import ProtocolError

FUZZ = settings(database=None, derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def valid(**over):
    msg = {
        "v": 1,
        "kind": "telemetry",
        "seq": 10,
        "t": 0.01,
        "nb": 1,
        "beliefs": np.array([0.01, 2.0, 0.0, 0.0, 0.05]).tobytes(),
        "switches": [[0.01, 0, 1, "tx", 3.5]],
        "wrench": np.arange(6.0).tobytes(),
    }
    msg.update(over)
    return msgpack.packb(msg)


def test_round_trip_is_exact():
    beliefs = np.array([[0.5, 2.0, 0.01, -0.02, 0.03], [0.51, 2.1, 0.0, 0.0, 0.0]])
    sw = (Switch(1.234, 0, 1, "tx", -7.5), Switch(2.0, 1, 0, "fz", 0.25))
    r = telemetry_codec.decode_telemetry(
        telemetry_codec.encode_telemetry(7, 0.52, np.arange(6.0), beliefs, sw)
    )
    assert r.seq == 7 and r.t == 0.52 and r.switches == sw
    assert np.array_equal(r.wrench, np.arange(6.0)) and np.array_equal(r.beliefs, beliefs)
    none = telemetry_codec.decode_telemetry(
        telemetry_codec.encode_telemetry(0, 0.0, None, np.zeros((0, 5)), [])
    )
    assert none.wrench is None and none.beliefs.shape == (0, 5) and none.switches == ()


@pytest.mark.parametrize(
    "over, reason",
    [
        ({"nb": 2}, "length"),
        ({"nb": messages.TELEMETRY_MAX_ROWS + 1}, "range"),
        ({"switches": [[0.0, 0, 1, "tx", 1.0]] * (messages.TELEMETRY_MAX_ROWS + 1)}, "range"),
        ({"switches": [[0.0, 0, 1, "x" * 17, 1.0]]}, "range"),
        ({"switches": [[0.0, 0, 1, "", 1.0]]}, "range"),
        ({"switches": [[0.0, 0, 1, 5, 1.0]]}, "range"),
        ({"switches": [[0.0, 0, 99, "tx", 1.0]]}, "range"),
        ({"switches": [[0.0, -1, 1, "tx", 1.0]]}, "range"),
        ({"switches": [[math.nan, 0, 1, "tx", 1.0]]}, "nonfinite"),
        ({"switches": [[0.0, 0, 1, "tx"]]}, "type"),
        ({"switches": "no"}, "type"),
        ({"wrench": np.full(6, np.inf).tobytes()}, "nonfinite"),
        ({"wrench": b"\0" * 40}, "length"),
        ({"t": math.inf}, "nonfinite"),
        ({"kind": "cmd"}, "kind"),
    ],
)
def test_defects_are_refused_with_their_reason(over, reason):
    with pytest.raises(ProtocolError) as e:
        telemetry_codec.decode_telemetry(valid(**over))
    assert e.value.reason == reason, str(e.value)
    assert len(str(e.value)) < 200 and "\n" not in str(e.value)


def _check(payload: bytes) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            r = telemetry_codec.decode_telemetry(payload)
        except ProtocolError as exc:
            assert exc.reason in wire.REASONS
            assert len(str(exc)) < 200 and "\n" not in str(exc)
            return
    assert math.isfinite(r.t) and r.seq >= 0
    assert r.beliefs.shape[1] == 5 and len(r.beliefs) <= messages.TELEMETRY_MAX_ROWS
    assert np.isfinite(r.beliefs).all() and (r.wrench is None or np.isfinite(r.wrench).all())
    assert len(r.switches) <= messages.TELEMETRY_MAX_ROWS
    for s in r.switches:
        assert math.isfinite(s.t) and math.isfinite(s.wrench) and 0 <= s.source <= 64 and 0 <= s.target <= 64
        assert isinstance(s.cause, str) and 0 < len(s.cause) <= 16


@FUZZ
@given(st.binary(max_size=300))
def test_random_bytes(payload):
    _check(payload)


json_like = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(2**63), 2**64 - 1)
    | st.floats()
    | st.text(max_size=20)
    | st.binary(max_size=60),
    lambda inner: st.lists(inner, max_size=6) | st.dictionaries(st.text(max_size=8), inner, max_size=6),
    max_leaves=30,
)


@FUZZ
@given(st.sampled_from(["seq", "t", "nb", "beliefs", "switches", "wrench", "v"]), json_like)
def test_one_field_replaced_by_anything(field, value):
    _check(valid(**{field: value}))


@FUZZ
@given(st.lists(st.lists(json_like, max_size=6), max_size=20))
def test_switch_lists_of_anything(rows):
    _check(valid(switches=rows))
