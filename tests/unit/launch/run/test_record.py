"""Reading a record back (launch/run/record.py): each channel by its message encoding, so a
record of JSON messages (written before protobuf) reads as one of protobuf messages does."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import Tee
from google.protobuf import descriptor_pb2
from mcap.writer import Writer

from launch.run.record import RecordError, read_record, trajectory
from launch.scenarios.scenario import load_scenario
from physics_server.record_writer import RecordWriter, prefixed_urdf
from physics_server.simulation import Simulation
from swarm import record_format as fmt
from swarm import record_proto as proto


def _plain(value):
    """What the old writer's JSON held: lists for arrays."""
    return value.tolist() if isinstance(value, np.ndarray) else value


class OldJsonRecord:
    """A record as the writer wrote it before protobuf: every topic a JSON message (lists for
    arrays) on a channel of message encoding `json` with a `jsonschema` schema."""

    def __init__(self, path):
        self.f = open(path, "wb")
        self.w = Writer(self.f)
        self.w.start(profile=fmt.PROFILE)
        self.channels: dict[str, int] = {}

    def log(self, topic: str, schema: str, msg: dict, t: float) -> None:
        if topic not in self.channels:
            sid = self.w.register_schema(schema, "jsonschema", json.dumps({"type": "object"}).encode())
            self.channels[topic] = self.w.register_channel(topic, "json", sid)
        data = json.dumps({k: _plain(v) for k, v in msg.items()}).encode()
        self.w.add_message(self.channels[topic], round(t * 1e9), data, round(t * 1e9))

    def sample(self, s: fmt.Sample) -> None:
        for topic, schema, msg in fmt.sample_messages(s):
            self.log(topic, schema, msg, s.t)

    def event(self, e: fmt.Event) -> None:
        self.log(fmt.EVENTS, "swarm.Event", fmt.event_message(e), e.t)

    def close(self, metadata: dict[str, dict[str, str]]) -> None:
        for name, values in metadata.items():
            self.w.add_metadata(name, values)
        self.w.finish()
        self.f.close()


@pytest.fixture(scope="module")
def records(tmp_path_factory):
    """One 0.3 s hold of 2 robots (a stop injected), written both ways: (protobuf, old JSON)."""
    folder = tmp_path_factory.mktemp("records")
    sets = ["server.inject_stop_robot=1", "server.inject_stop_at_s=0.2"]
    scn = load_scenario("hold", robots=2, duration=0.3, sets=sets)
    sim = Simulation(scn.config, 0)
    both = Tee(
        new=RecordWriter(folder / "new.mcap", scn.config, sim.world, 0),
        old=OldJsonRecord(folder / "old.mcap"),
    )
    sim.attach(both)
    for i in range(2):
        description = {"data": prefixed_urdf(i)}
        both.old.log(fmt.robot_description(i), "swarm.RobotDescription", description, 0.0)
    for _ in range(300):
        sim.step()
    logs = [
        (0, 0.1, {"wrench": np.linspace(-1, 1, 6)}),
        (1, 0.2, {"wrench": np.ones(6), "beliefs": np.eye(5)[:2]}),
    ]
    for i, t, msg in logs:
        both.new.agent_log(i, t, msg)
        both.old.log(fmt.robot_agent(i), "swarm.AgentLog", {"t": t} | msg, t)
    both.new.close({"ticks": 300}, sim.time)
    both.old.event(fmt.Event(sim.time, fmt.END, -1, "the run ended", {"failure": None}))
    both.old.close(read_record(folder / "new.mcap").metadata)
    return read_record(folder / "new.mcap"), read_record(folder / "old.mcap")


def _same(a, b) -> bool:
    """The same value and type; arrays of the same shape, bit for bit."""
    if isinstance(b, np.ndarray):
        return isinstance(a, np.ndarray) and a.shape == b.shape and a.tobytes() == b.tobytes()
    return type(a) is type(b) and a == b


def test_an_old_json_record_reads_as_a_protobuf_one(records):
    new, old = records
    assert new.complete and old.complete and not new.skipped and not old.skipped
    assert new.schemas[fmt.LOAD] == old.schemas[fmt.LOAD] == "swarm.Load"
    decoded = set(old.messages)
    assert set(new.messages) == decoded and fmt.robot_state(1) in decoded and fmt.EVENTS in decoded
    for topic in decoded:
        assert len(new.messages[topic]) == len(old.messages[topic]), topic
        for a, b in zip(new.messages[topic], old.messages[topic]):
            assert set(b) <= set(a), topic  # protobuf has every field; JSON left out absent ones
            for key, value in b.items():
                assert _same(a[key], value), (topic, key)  # float64 arrays, rows as rows, in both
            assert all(a[key].size == 0 for key in set(a) - set(b)), topic  # an absent array
    a, b = trajectory(new), trajectory(old)
    assert set(a) == set(b) and len(a["t"]) == 31
    for key in a:
        assert np.array_equal(a[key], b[key]), key  # both keep every double exactly
    assert a["stopped"][-1].tolist() == [0.0, 1.0]
    for i in range(2):
        logs = [fmt.agent_logs(rec.messages[fmt.robot_agent(i)]) for rec in records]
        assert all(np.array_equal(logs[0][k], logs[1][k]) for k in logs[0])
    assert fmt.agent_logs(new.messages[fmt.robot_agent(1)])["inertial"].shape == (2, 5)


def test_the_state_rate_channels_are_protobuf_and_the_rest_json(tmp_path, records):
    new, _ = records
    from mcap.reader import make_reader

    with open(new.path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    encodings = {c.topic: c.message_encoding for c in summary.channels.values()}
    for topic in (fmt.LOAD, fmt.LEADER, fmt.INTERNAL, fmt.MUJOCO, fmt.robot_state(0), fmt.robot_agent(1)):
        assert encodings[topic] == "protobuf", topic
        schema = summary.schemas[next(c.schema_id for c in summary.channels.values() if c.topic == topic)]
        assert schema.encoding == "protobuf" and schema.data == proto.schema_data()
    assert encodings[fmt.EVENTS] == encodings[fmt.robot_description(0)] == "json"


def _record(path, channels: list[tuple[str, str, str, str, bytes, list[bytes]]]) -> None:
    """A record of (topic, schema name, schema encoding, message encoding, schema data,
    messages) channels, message k of each at k × 10 ms, with the world metadata of 1 robot."""
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile=fmt.PROFILE)
        for topic, name, schema_encoding, encoding, data, payloads in channels:
            ch = w.register_channel(topic, encoding, w.register_schema(name, schema_encoding, data))
            for k, payload in enumerate(payloads):
                w.add_message(ch, k * 10_000_000, payload, k * 10_000_000)
        w.add_metadata("world", {"robots": "1", "hand_mass": "[0.7]", "load_half_size": "[0.5, 0.1, 0.1]"})
        w.finish()


def _sample(k: int) -> dict[str, dict]:
    """Every state-rate message of a 1-robot sample at k × 10 ms, by topic."""
    t = k / 100
    return {
        fmt.LOAD: {
            "t": t,
            "pose": np.full(7, k),
            "twist": np.zeros(6),
            "com": np.ones(3),
            "contact": np.zeros(3),
        },
        fmt.LEADER: {"t": t, "wrench": np.full(6, float(k)), "point": np.zeros(3)},
        fmt.INTERNAL: {"t": t, "grasp_wrenches": np.ones((1, 6))}
        | {key: np.ones((1, 3)) for key in ("grasp_points", "internal_force", "internal_moment")},
        fmt.MUJOCO: {"t": t, "qpos": np.arange(9.0)},
        fmt.robot_state(0): {"t": t, "q": np.full(7, k / 10), "grasped": True, "status": "ok"},
    }


SCHEMAS = {
    fmt.LOAD: "swarm.Load",
    fmt.LEADER: "swarm.Leader",
    fmt.INTERNAL: "swarm.Internal",
    fmt.MUJOCO: "swarm.MujocoState",
    fmt.robot_state(0): "swarm.RobotState",
}


def test_a_message_that_does_not_decode_is_counted_and_skipped(tmp_path, caplog):
    """Protobuf cut short, JSON that is not JSON or of another shape: each message is skipped
    with one warning line per topic, and the trajectory keeps the samples every topic has."""
    samples = [_sample(k) for k in range(5)]
    channels = []
    for topic, name in SCHEMAS.items():
        payloads = [proto.encode(name, s[topic]) for s in samples]
        if topic == fmt.LEADER:
            payloads[2] = payloads[2][:-3]  # sample 2's /leader cut short
        channels.append((topic, name, "protobuf", "protobuf", proto.schema_data(), payloads))
    bad_json = [b'{"t": 0.0, "kind": "grasp"}', b"{not json", b"[1, 2]", b'{"t": 0.03, "kind": "end"}']
    channels.append((fmt.EVENTS, "swarm.Event", "jsonschema", "json", b"{}", bad_json))
    old_agent = [b'{"t": 0.0, "wrench": [1, 2, 3, 4, 5, 6]}', b'{"t": 0.01, "wrench": "six"}']
    channels.append((fmt.robot_agent(0), "swarm.AgentLog", "jsonschema", "json", b"{}", old_agent))
    _record(tmp_path / "r.mcap", channels)
    with caplog.at_level("WARNING", logger="swarm"):
        rec = read_record(tmp_path / "r.mcap")
    assert rec.complete and rec.counts[fmt.LEADER] == 5 and len(rec.messages[fmt.LEADER]) == 4
    assert rec.skipped == {fmt.LEADER: 1, fmt.EVENTS: 2, fmt.robot_agent(0): 1}
    assert rec.problems[fmt.LEADER].startswith("a message at 0.020 s: ")
    assert "not JSON" in rec.problems[fmt.EVENTS]
    assert rec.problems[fmt.robot_agent(0)].endswith("wrench: a JSON str, not a flat array of numbers")
    assert [e["kind"] for e in rec.messages[fmt.EVENTS]] == ["grasp", "end"]
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 3 and all("\n" not in line for line in lines)
    assert any(f"1 {fmt.LEADER} message(s) skipped" in line for line in lines)
    traj = trajectory(rec)
    assert traj["t"].tolist() == [0.0, 0.01, 0.03, 0.04]  # sample 2 left out of every topic
    assert traj["leader_wrench"][:, 0].tolist() == [0, 1, 3, 4]
    assert traj["q"][:, 0, 0].tolist() == [0, 0.1, 0.3, 0.4]
    assert fmt.agent_logs(rec.messages[fmt.robot_agent(0)])["wrench"].tolist() == [[0.0, 1, 2, 3, 4, 5, 6]]


def test_a_channel_whose_schema_does_not_read_is_skipped_whole(tmp_path):
    payload = [proto.encode("swarm.Load", _sample(0)[fmt.LOAD])]
    fds = descriptor_pb2.FileDescriptorSet.FromString(proto.schema_data())
    load = next(m for m in fds.file[0].message_type if m.name == "Load")
    next(f for f in load.field if f.name == "pose").type = descriptor_pb2.FieldDescriptorProto.TYPE_FLOAT
    _record(
        tmp_path / "r.mcap",
        [
            (fmt.LOAD, "swarm.Load", "protobuf", "protobuf", b"\xff\xff", payload),
            (fmt.LEADER, "swarm.Leader", "jsonschema", "protobuf", b"{}", [b""]),
            (fmt.MUJOCO, "swarm.Load", "protobuf", "protobuf", fds.SerializeToString(), payload),
            (fmt.INTERNAL, "swarm.Internal", "protobuf", "protobuf", proto.schema_data(), [b""]),
        ],
    )
    rec = read_record(tmp_path / "r.mcap")
    assert rec.skipped == {fmt.LOAD: 1, fmt.LEADER: 1, fmt.MUJOCO: 1}
    assert "its schema: the schema of swarm.Load is not a FileDescriptorSet" in rec.problems[fmt.LOAD]
    assert "protobuf messages with a 'jsonschema' schema" in rec.problems[fmt.LEADER]
    assert "swarm.Load.pose is field, type, label (2, 2, 3) in the record" in rec.problems[fmt.MUJOCO]
    assert rec.messages[fmt.INTERNAL][0]["t"] == 0.0 and trajectory(rec)["t"].shape == (0,)


def test_a_file_that_is_not_mcap_is_one_line(tmp_path):
    (tmp_path / "r.mcap").write_bytes(b"not an mcap file at all")
    with pytest.raises(RecordError, match="is not a readable MCAP record"):
        read_record(tmp_path / "r.mcap")
    with pytest.raises(RecordError, match="no record at"):
        read_record(tmp_path / "missing.mcap")
