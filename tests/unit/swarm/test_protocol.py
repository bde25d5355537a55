"""Wire messages: exact round trips, raw float64 arrays, and strict rejection by reason."""

from __future__ import annotations

import math

import msgpack
import numpy as np
import pytest

from swarm import messages, protocol, wire
from swarm.wire import ProtocolError

RNG = np.random.default_rng(1234)
Q, DQ, TAU = RNG.normal(size=7), RNG.normal(size=7), RNG.normal(size=7)
FT, GRAVITY = RNG.normal(size=6), np.array([0.0, 0.0, -1.0])
HANDS = RNG.normal(size=(4, 7))


def sensors_payload() -> bytes:
    return protocol.encode_sensors(42, 0.042, Q, DQ, TAU, FT, GRAVITY)


def command_payload() -> bytes:
    return protocol.encode_command(42, TAU, "fault")


def leader_payload(**kw) -> bytes:
    args = dict(
        kind="push",
        force=(10.0, -5.0, 2.5),
        torque=(0.5, 0.25, -1.0),
        point=(0.1, -0.05, 0.02),
        frame="load",
        duration=0.75,
        ramp=0.125,
        start=1.5,
    )
    args.update(kw)
    return protocol.encode_leader(**args)


def world_payload() -> bytes:
    return protocol.encode_world_state(
        7, 0.007, RNG.normal(size=7), RNG.normal(size=6), RNG.normal(size=6), HANDS, 3
    )


DECODERS = {
    "sensors": protocol.decode_sensors,
    "cmd": protocol.decode_command,
    "leader": protocol.decode_leader,
    "world": protocol.decode_world_state,
}
GOOD = {"sensors": sensors_payload, "cmd": command_payload, "leader": leader_payload, "world": world_payload}


DELETE = object()


def raw(payload: bytes) -> dict:
    return msgpack.unpackb(payload, raw=False)


def mutated(which: str, **changes) -> bytes:
    """A good `which` message unpacked, changed (a value of `DELETE` removes the key), repacked."""
    m = raw(GOOD[which]())
    for k, v in changes.items():
        if v is DELETE:
            del m[k]
        else:
            m[k] = v
    return msgpack.packb(m)


def f64(*values) -> bytes:
    return np.array(values, dtype="<f8").tobytes()


def reject(kind: str, payload: bytes) -> ProtocolError:
    with pytest.raises(ProtocolError) as info:
        DECODERS[kind](payload)
    return info.value


def assert_raw_arrays(payload: bytes, arrays: dict) -> None:
    m = raw(payload)
    for name, expected in arrays.items():
        expected = np.asarray(expected, dtype=float)
        assert isinstance(m[name], bytes), name
        assert len(m[name]) == 8 * expected.size, name
        assert m[name] == expected.astype("<f8").tobytes(), name


# --- round trips ---------------------------------------------------------------------------------


def test_sensors_round_trip():
    payload = sensors_payload()
    s = protocol.decode_sensors(payload)
    assert isinstance(s, messages.SensorReading)
    fields = {"seq", "t", "grasp", "q", "dq", "tau", "ft", "gravity", "base", "heading", "handle"}
    assert set(s._fields) == fields
    assert s.seq == 42 and s.t == 0.042 and s.grasp is True and s.handle is None
    assert s.heading == 0.0
    np.testing.assert_array_equal(s.base, np.zeros(6))
    for name, value in (("q", Q), ("dq", DQ), ("tau", TAU), ("ft", FT), ("gravity", GRAVITY)):
        np.testing.assert_array_equal(getattr(s, name), value)
    assert_raw_arrays(payload, {"q": Q, "dq": DQ, "tau": TAU, "ft": FT, "gravity": GRAVITY})
    assert raw(payload)["v"] == wire.VERSION and raw(payload)["kind"] == "sensors"


def test_sensors_grasp_flag_is_strict():
    msg = raw(sensors_payload())
    msg["grasp"] = 1
    with pytest.raises(wire.ProtocolError) as e:
        protocol.decode_sensors(msgpack.packb(msg))
    assert e.value.reason == "type"
    del msg["grasp"]
    with pytest.raises(wire.ProtocolError) as e:
        protocol.decode_sensors(msgpack.packb(msg))
    assert e.value.reason == "missing"


@pytest.mark.parametrize("status", messages.AGENT_STATUSES)
def test_command_round_trip(status):
    payload = protocol.encode_command(9, TAU, status)
    c = protocol.decode_command(payload)
    assert isinstance(c, messages.Command)
    assert c.seq == 9 and c.status == status and c.base is None
    np.testing.assert_array_equal(c.tau, TAU)
    assert_raw_arrays(payload, {"tau": TAU})


def test_leader_push_round_trip():
    payload = leader_payload()
    m = protocol.decode_leader(payload)
    assert isinstance(m, messages.LeaderPush)
    assert m.action == "push" and m.frame == "load"
    assert (m.duration, m.ramp, m.start) == (0.75, 0.125, 1.5)
    np.testing.assert_array_equal(m.force, [10.0, -5.0, 2.5])
    np.testing.assert_array_equal(m.torque, [0.5, 0.25, -1.0])
    np.testing.assert_array_equal(m.point, [0.1, -0.05, 0.02])
    assert_raw_arrays(
        payload, {"force": [10.0, -5.0, 2.5], "torque": [0.5, 0.25, -1.0], "point": [0.1, -0.05, 0.02]}
    )


def test_leader_release_round_trip():
    m = protocol.decode_leader(protocol.encode_leader(kind="release", ramp=0.2))
    assert m.action == "release" and m.frame == "world"
    assert m.ramp == 0.2 and m.start == -1.0 and m.duration == math.inf
    for name in ("force", "torque", "point"):
        np.testing.assert_array_equal(getattr(m, name), np.zeros(3))


def test_leader_start_defaults_to_now_when_absent():
    m = protocol.decode_leader(mutated("leader", start=DELETE))
    assert m.start == -1.0


def test_leader_infinite_duration_is_accepted():
    m = protocol.decode_leader(leader_payload(duration=math.inf))
    assert m.duration == math.inf


def test_world_state_round_trip():
    pose, twist, wrench = RNG.normal(size=7), RNG.normal(size=6), RNG.normal(size=6)
    payload = protocol.encode_world_state(11, 0.011, pose, twist, wrench, HANDS, 3)
    w = protocol.decode_world_state(payload)
    assert isinstance(w, messages.WorldState)
    assert (w.seq, w.t, w.n, w.answering) == (11, 0.011, 4, 3)
    np.testing.assert_array_equal(w.load_pose, pose)
    np.testing.assert_array_equal(w.load_twist, twist)
    np.testing.assert_array_equal(w.leader_wrench, wrench)
    assert w.hand_poses.shape == (4, 7)
    np.testing.assert_array_equal(w.hand_poses, HANDS)
    assert_raw_arrays(
        payload, {"load_pose": pose, "load_twist": twist, "leader_wrench": wrench, "hand_poses": HANDS}
    )


def test_sensors_carry_base_odometry_and_heading():
    base = np.arange(6, dtype=float) * 0.1
    s = protocol.decode_sensors(
        protocol.encode_sensors(3, 0.003, Q, DQ, TAU, FT, GRAVITY, grasp=False, base=base, heading=1.25)
    )
    assert s.grasp is False and s.heading == 1.25
    np.testing.assert_array_equal(s.base, base)
    assert s._replace(seq=4).seq == 4 and s.seq == 3  # a record: replaced, not mutated


def test_command_with_a_base_setpoint():
    c = protocol.decode_command(protocol.encode_command(5, TAU, "ok", base=[0.1, -0.2, 0.3]))
    np.testing.assert_array_equal(c.base, [0.1, -0.2, 0.3])


def test_leader_wobble_and_until_angle_round_trip():
    m = protocol.decode_leader(leader_payload(wobble=(0.0, 3.0, 3.0), wobble_period=2.0, until_angle=1.5))
    np.testing.assert_array_equal(m.wobble, [0.0, 3.0, 3.0])
    assert (m.wobble_period, m.until_angle) == (2.0, 1.5)
    d = protocol.decode_leader(mutated("leader", wobble=DELETE, wobble_period=DELETE, until_angle=DELETE))
    np.testing.assert_array_equal(d.wobble, np.zeros(3))
    assert d.wobble_period == protocol.DEFAULT_WOBBLE_PERIOD_S and d.until_angle == 0.0


# --- rejections ----------------------------------------------------------------------------------

BAD = [
    # (id, kind, payload factory, reason)
    ("undecodable", "sensors", lambda: b"\xc1", "malformed"),
    ("truncated", "cmd", lambda: command_payload()[:-3], "malformed"),
    ("not-a-map", "sensors", lambda: msgpack.packb([1, 2, 3]), "malformed"),
    ("scalar", "leader", lambda: msgpack.packb(5), "malformed"),
    ("wrong-version", "sensors", lambda: mutated("sensors", v=2), "version"),
    ("no-version", "cmd", lambda: mutated("cmd", v=DELETE), "version"),
    ("wrong-kind", "sensors", lambda: command_payload(), "kind"),
    ("wrong-kind-world", "world", lambda: mutated("world", kind="sensors"), "kind"),
    ("missing-q", "sensors", lambda: mutated("sensors", q=DELETE), "missing"),
    ("missing-seq", "cmd", lambda: mutated("cmd", seq=DELETE), "missing"),
    ("missing-status", "cmd", lambda: mutated("cmd", status=DELETE), "missing"),
    ("missing-ramp", "leader", lambda: mutated("leader", ramp=DELETE), "missing"),
    ("missing-hands", "world", lambda: mutated("world", hand_poses=DELETE), "missing"),
    ("array-as-list", "sensors", lambda: mutated("sensors", q=[0.0] * 7), "type"),
    ("tau-as-list", "cmd", lambda: mutated("cmd", tau=list(TAU)), "type"),
    ("short-array", "sensors", lambda: mutated("sensors", q=f64(*range(6))), "length"),
    ("long-ft", "sensors", lambda: mutated("sensors", ft=f64(*range(7))), "length"),
    ("hands-vs-n", "world", lambda: mutated("world", n=5), "length"),
    ("nan-array", "cmd", lambda: mutated("cmd", tau=f64(0, 0, math.nan, 0, 0, 0, 0)), "nonfinite"),
    ("inf-array", "sensors", lambda: mutated("sensors", dq=f64(0, 0, 0, 0, 0, 0, math.inf)), "nonfinite"),
    ("-inf-force", "leader", lambda: mutated("leader", force=f64(0, -math.inf, 0)), "nonfinite"),
    ("nan-t", "sensors", lambda: mutated("sensors", t=math.nan), "nonfinite"),
    ("inf-t", "world", lambda: mutated("world", t=math.inf), "nonfinite"),
    ("nan-duration", "leader", lambda: mutated("leader", duration=math.nan), "nonfinite"),
    ("-inf-duration", "leader", lambda: mutated("leader", duration=-math.inf), "nonfinite"),
    ("negative-seq", "sensors", lambda: mutated("sensors", seq=-1), "range"),
    ("negative-answering", "world", lambda: mutated("world", answering=-2), "range"),
    ("bool-seq", "cmd", lambda: mutated("cmd", seq=True), "type"),
    ("float-seq", "sensors", lambda: mutated("sensors", seq=1.0), "type"),
    ("bool-t", "sensors", lambda: mutated("sensors", t=False), "type"),
    ("string-t", "sensors", lambda: mutated("sensors", t="0.1"), "type"),
    ("unknown-status", "cmd", lambda: mutated("cmd", status="asleep"), "range"),
    ("status-not-str", "cmd", lambda: mutated("cmd", status=1), "type"),
    ("unknown-frame", "leader", lambda: mutated("leader", frame="tcp"), "range"),
    ("unknown-action", "leader", lambda: mutated("leader", action="shove"), "range"),
    ("negative-ramp", "leader", lambda: mutated("leader", ramp=-0.01), "range"),
    ("negative-duration", "leader", lambda: mutated("leader", duration=-1.0), "range"),
]


@pytest.mark.parametrize("kind,make,reason", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_rejects_bad_message_with_reason(kind, make, reason):
    assert reject(kind, make()).reason == reason


def test_every_rejection_message_is_one_line():
    for name, kind, make, _ in BAD:
        text = str(reject(kind, make()))
        assert text and "\n" not in text and "\r" not in text, name


def test_reasons_are_the_documented_set():
    assert {b[3] for b in BAD} == set(wire.REASONS)


def test_world_state_carries_the_whole_world_for_a_viewer():
    qpos, mpos, mquat = RNG.normal(size=47), RNG.normal(size=(2, 3)), RNG.normal(size=(2, 4))
    point = RNG.normal(size=3)
    payload = protocol.encode_world_state(
        3, 0.5, RNG.normal(size=7), np.zeros(6), np.zeros(6), HANDS, 4,
        qpos=qpos, mocap_pos=mpos, mocap_quat=mquat, leader_point=point,
    )  # fmt: skip
    w = protocol.decode_world_state(payload)
    np.testing.assert_array_equal(w.qpos, qpos)
    np.testing.assert_array_equal(w.mocap_pos, mpos)
    np.testing.assert_array_equal(w.mocap_quat, mquat)
    np.testing.assert_array_equal(w.leader_point, point)
    # an older sender's message, without them: empty, and the leader at the origin
    old = msgpack.unpackb(payload, raw=False)
    for k in ("qpos", "mocap_pos", "mocap_quat", "leader_point"):
        del old[k]
    w = protocol.decode_world_state(msgpack.packb(old))
    assert w.qpos.shape == (0,) and w.mocap_pos.shape == (0, 3) and w.mocap_quat.shape == (0, 4)
    np.testing.assert_array_equal(w.leader_point, np.zeros(3))


@pytest.mark.parametrize(
    "field, raw, reason",
    [
        ("qpos", b"\x00" * 8 * (messages.WORLD_MAX_QPOS + 1), "length"),
        ("mocap_pos", b"\x00" * 8 * 4, "length"),  # not rows of three
        ("mocap_quat", np.array([1.0, 0, 0, np.nan]).tobytes(), "nonfinite"),
        ("qpos", [0.0, 1.0], "type"),
        ("leader_point", b"", "length"),
    ],
)
def test_world_state_rejects_a_bad_world_pose(field, raw, reason):
    msg = msgpack.unpackb(
        protocol.encode_world_state(1, 0.0, np.zeros(7), np.zeros(6), np.zeros(6), HANDS, 4)
    )
    msg[field] = raw
    with pytest.raises(wire.ProtocolError) as e:
        protocol.decode_world_state(msgpack.packb(msg))
    assert e.value.reason == reason and field in str(e.value)


def test_description_round_trip_and_bad_ones():
    tables = {"scenario": {"name": "team"}, "robots": {"count": 4}}
    assert protocol.decode_description(protocol.encode_description("w", tables)) == ("w", tables)
    bad = [
        b"\xc1",  # not msgpack
        msgpack.packb({"v": 1, "kind": "description", "world": "w"}),  # no config
        msgpack.packb({"v": 1, "kind": "description", "world": 3, "config": {}}),
        msgpack.packb({"v": 1, "kind": "description", "world": "w", "config": [1]}),
        msgpack.packb({"v": 1, "kind": "world", "world": "w", "config": {}}),
        b"\x00" * (protocol.DESCRIPTION_MAX_BYTES + 1),
    ]
    for payload in bad:
        with pytest.raises(wire.ProtocolError):
            protocol.decode_description(payload)


def test_a_joining_robot_sees_its_handle_and_commands_its_gripper():
    handle = np.array([0.4, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0])
    payload = protocol.encode_sensors(1, 0.001, *(np.zeros(n) for n in (7, 7, 7, 6)), np.array([0, 0, -1.0]),
                                      handle=handle)  # fmt: skip
    s = protocol.decode_sensors(payload)
    np.testing.assert_array_equal(s.handle, handle)
    msg = msgpack.unpackb(payload)
    msg["handle"] = np.array([np.nan] * 7).tobytes()
    with pytest.raises(ProtocolError, match="handle"):
        protocol.decode_sensors(msgpack.packb(msg))
    c = protocol.decode_command(protocol.encode_command(3, np.zeros(7), "ok", None, "close"))
    assert c.grip == "close" and c.base is None
    assert protocol.decode_command(protocol.encode_command(3, np.zeros(7))).grip is None
    with pytest.raises(ProtocolError) as e:
        bad = {"v": 1, "kind": "cmd", "seq": 1, "tau": bytes(56), "status": "ok", "grip": "squeeze"}
        protocol.decode_command(msgpack.packb(bad))
    assert e.value.reason == "range"


# --- joint arrays of each arm's own length (issue 16) -----------------------------------------


def _sensors(n: int) -> bytes:
    return protocol.encode_sensors(
        3, 0.003, np.arange(n) * 0.1, np.zeros(n), np.ones(n), np.zeros(6), [0.0, 0.0, -1.0]
    )


@pytest.mark.parametrize("n", [6, 7])
def test_a_sensor_message_decodes_with_its_arms_own_joint_count(n):
    s = protocol.decode_sensors(_sensors(n), n)
    assert s.q.shape == s.dq.shape == s.tau.shape == (n,)
    np.testing.assert_array_equal(s.q, np.arange(n) * 0.1)
    np.testing.assert_array_equal(s.gravity, [0.0, 0.0, -1.0])
    assert s.ft.shape == (6,) and s.base.shape == (6,)


@pytest.mark.parametrize("sent,own", [(7, 6), (6, 7)])
def test_joint_arrays_of_another_length_than_the_receivers_arm_are_refused(sent, own):
    with pytest.raises(wire.ProtocolError) as err:
        protocol.decode_sensors(_sensors(sent), own)
    assert err.value.reason == "length" and f"expected {own} float64" in str(err.value)
    with pytest.raises(wire.ProtocolError) as err:
        protocol.decode_command(protocol.encode_command(1, np.zeros(sent)), own)
    assert err.value.reason == "length" and "cmd.tau" in str(err.value)


def test_a_six_joint_row_encodes_as_encode_sensors_does():
    row = np.arange(protocol.SENSOR_ROW, dtype=float)  # q, dq, tau 7 wide each, then ft, gravity, base
    out = protocol.encode_sensor_row(5, 0.005, row.tobytes(), True, 0.25, None, joints=6)
    want = protocol.encode_sensors(
        5, 0.005, row[0:6], row[7:13], row[14:20], row[21:27], row[27:30], True, row[30:36], 0.25
    )
    assert out == want
    s = protocol.decode_sensors(out, 6)
    np.testing.assert_array_equal(s.tau, row[14:20])
    np.testing.assert_array_equal(s.base, row[30:36])
