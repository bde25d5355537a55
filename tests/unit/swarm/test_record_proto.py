"""The record's state-rate messages as protobuf (swarm/record_proto.py): the schema, the codec
against the protobuf library's own classes, and a record file read with plain `mcap`."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import Tee
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.decoder import DecoderFactory
from mcap.reader import make_reader

from launch.scenarios.scenario import load_scenario
from physics_server.record_writer import RecordWriter
from physics_server.simulation import Simulation
from swarm import messages, telemetry_codec
from swarm import record_format as fmt
from swarm import record_proto as proto
from swarm.errors import MalformedMessage, SwarmError

MIXED = ["sensors.noise=false", "robots.models=panda,xarm7,ur5,kinova"]  # 7, 7, 6 and 6 joints


def _same(a, b) -> bool:
    """Equal values and shapes, bit for bit (NaN equal to NaN, −0 unequal to +0)."""
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype.kind == "f" or b.dtype.kind == "f":
        a, b = np.asarray(a, float), np.asarray(b, float)
        return a.shape == b.shape and a.tobytes() == b.tobytes()
    return a.shape == b.shape and bool(np.all(a == b))


def _assert_same_message(got: dict, want: dict) -> None:
    assert set(got) == set(want)
    for key, value in want.items():
        assert _same(got[key], value), key
        assert type(got[key]) is type(value) or isinstance(value, np.ndarray), key


@pytest.fixture(scope="module")
def sample_messages() -> list[tuple[str, str, dict]]:
    """Every state-rate message of one sample of a team of four different arms, mid-carry, and
    two of an agent's logs (its estimate alone, then with belief revisions)."""
    sim = Simulation(load_scenario("carry", robots=4, sets=MIXED).config, 0)
    for _ in range(30):
        sim.step()
    out = fmt.sample_messages(sim.sample())
    beliefs = np.array([[0.10, 2.0, 0.0, -0.0, 0.05], [0.11, 2.01, 1e-310, 0.0, 0.05]])
    switch = messages.Switch(0.105, 0, 1, "tx", -3.25)
    for seq, t, b, sw in ((0, 0.0, np.zeros((0, 5)), ()), (10, 0.01, beliefs, (switch,))):
        report = telemetry_codec.decode_telemetry(
            telemetry_codec.encode_telemetry(seq, t, np.full(6, t), b, sw)
        )
        msg, _ = fmt.agent_report(2, report)
        out.append((fmt.robot_agent(2), "swarm.AgentLog", {"t": t} | msg))
    return out


def test_the_schema_is_a_file_descriptor_set_naming_every_field():
    fds = descriptor_pb2.FileDescriptorSet.FromString(proto.schema_data())
    assert [f.name for f in fds.file] == [proto.FILE_NAME] and fds.file[0].syntax == "proto3"
    assert not fds.file[0].dependency  # one file, nothing to import
    pool = descriptor_pool.DescriptorPool()  # a fresh pool, as a reader of the file has
    for f in fds.file:
        pool.Add(f)
    declared = {f"swarm.{m.name}": m for m in fds.file[0].message_type}
    for name, fields in proto.MESSAGES.items():
        d = pool.FindMessageTypeByName(name)
        assert [(f.name, f.number) for f in d.fields] == [(f.name, k) for k, f in enumerate(fields, 1)]
        for f, field in zip(declared[name].field, fields):
            assert (f.type == f.TYPE_DOUBLE) == (field.kind in (proto.DOUBLE, proto.DOUBLES)), f.name
            repeated = f.label == f.LABEL_REPEATED
            assert repeated == (field.kind == proto.DOUBLES), f.name
            assert not repeated or f.options.packed, f.name
    assert set(proto.MESSAGES) == {
        "swarm.Load", "swarm.Leader", "swarm.RobotState", "swarm.Internal", "swarm.MujocoState",
        "swarm.AgentLog",
    }  # fmt: skip


def test_every_channels_message_round_trips_exactly(sample_messages):
    names = {name for _, name, _ in sample_messages}
    assert names == set(proto.MESSAGES)
    for _, name, msg in sample_messages:
        got = proto.decode(name, proto.encode(name, msg))
        want = {f.name: proto.decode(name, b"")[f.name] for f in proto.MESSAGES[name]} | msg
        _assert_same_message(got, want)
    states = [m for topic, _, m in sample_messages if topic.endswith("/state")]
    assert [len(m["q"]) for m in states] == [7, 7, 6, 6]  # each arm's own joints


def test_the_protobuf_library_reads_what_is_written_and_writes_what_is_read(sample_messages):
    for _, name, msg in sample_messages:
        cls = proto.message_class(name)
        lib = cls.FromString(proto.encode(name, msg))
        for key, value in msg.items():
            got = getattr(lib, key)
            if isinstance(value, np.ndarray):
                got = np.array(got, dtype=float).reshape(value.shape)
            assert _same(got, value), (name, key)
        _assert_same_message(
            proto.decode(name, lib.SerializeToString()), proto.decode(name, proto.encode(name, msg))
        )


def test_doubles_keep_every_bit():
    values = [0.0, -0.0, 1e-310, -5e-324, 1.7976931348623157e308, math.inf, -math.inf, math.nan, 0.1]
    msg = {"t": -0.0, "wrench": values, "point": [1 / 3, 2 / 3, -1e-300]}
    got = proto.decode("swarm.Leader", proto.encode("swarm.Leader", msg))
    assert math.copysign(1.0, got["t"]) < 0
    assert _same(got["wrench"], values) and _same(got["point"], msg["point"])
    assert not got["wrench"].flags.writeable  # a view of the message's bytes


def test_a_missing_field_decodes_as_its_default_and_strs_keep_their_text():
    got = proto.decode("swarm.RobotState", proto.encode("swarm.RobotState", {"status": "hält ✓"}))
    assert got["status"] == "hält ✓" and got["t"] == 0.0 and got["grasped"] is False
    assert got["q"].shape == (0,)
    internal = proto.decode("swarm.Internal", b"")
    assert internal["grasp_wrenches"].shape == (0, 6) and internal["internal_force"].shape == (0, 3)
    assert fmt.agent_logs([proto.decode("swarm.AgentLog", b"")])["wrench"].shape == (0, 7)


def test_other_valid_encodings_read_too():
    """Unpacked repeated doubles, a packed field in two parts, and fields unknown here."""
    t = b"\x09" + np.float64(2.5).tobytes()
    unpacked = b"".join(b"\x11" + np.float64(v).tobytes() for v in (1.0, 2.0, 3.0))  # field 2, 64-bit
    parts = b"\x1a\x08" + np.float64(4.0).tobytes() + b"\x1a\x10" + np.array([5.0, 6.0]).tobytes()
    unknown = b"\xf8\x01\x07" + b"\x85\x02abcd" + b"\x82\x02\x02hi"  # fields 31, 32 and 32 again
    got = proto.decode("swarm.Leader", t + unpacked + parts + unknown)
    assert (
        got["t"] == 2.5 and got["wrench"].tolist() == [1.0, 2.0, 3.0] and got["point"].tolist() == [4, 5, 6]
    )


@pytest.mark.parametrize(
    "data,match",
    [
        (b"\x09\x00\x00", "cut short|past"),  # a double cut short
        (b"\x12\x10" + bytes(8), "past the message's end"),  # a length past the end
        (b"\x12\x03abc", "not whole doubles"),
        (b"\x10\x01", "a varint, not a doubles"),  # field 2 (wrench) as a varint
        (b"\x0d\x00\x00\x00\x00", "wire type 5"),  # field 1 (t) as a 32-bit value
        (b"\x12", "cut short"),
    ],
)
def test_a_message_of_another_shape_is_refused(data, match):
    with pytest.raises(MalformedMessage, match=match):
        proto.decode("swarm.Leader", data)


def test_rows_that_do_not_fill_their_width_are_refused():
    with pytest.raises(MalformedMessage, match="grasp_wrenches: 4 values are not rows of 6"):
        proto.decode("swarm.Internal", proto.encode("swarm.Internal", {"grasp_wrenches": np.ones(4)}))


def test_a_decoder_follows_the_records_own_schema():
    fds = descriptor_pb2.FileDescriptorSet.FromString(proto.schema_data())
    load = next(m for m in fds.file[0].message_type if m.name == "Load")
    contact = next(f for f in load.field if f.name == "contact")
    load.field.remove(contact)  # a record from before /load had its contact force
    older = fds.SerializeToString()
    data = proto.encode("swarm.Load", {"t": 1.0, "pose": np.arange(7.0)})
    assert "contact" not in proto.decoder("swarm.Load", older)(data)
    assert "contact" in proto.decoder("swarm.Load", proto.schema_data())(data)
    next(f for f in load.field if f.name == "pose").number = 9
    with pytest.raises(
        MalformedMessage, match=r"swarm.Load.pose is field, type, label \(9, 1, 3\) in the record"
    ):
        proto.decoder("swarm.Load", fds.SerializeToString())
    next(f for f in load.field if f.name == "pose").number = 2
    next(f for f in load.field if f.name == "t").label = descriptor_pb2.FieldDescriptorProto.LABEL_REPEATED
    with pytest.raises(
        MalformedMessage, match=r"swarm.Load.t is field, type, label \(1, 1, 3\) in the record"
    ):
        proto.decoder("swarm.Load", fds.SerializeToString())
    with pytest.raises(MalformedMessage, match="does not define swarm.Nothing"):
        proto.recorded_fields(proto.schema_data(), "swarm.Nothing")
    with pytest.raises(MalformedMessage, match="not a FileDescriptorSet"):
        proto.recorded_fields(b"\xff\xff", "swarm.Load")


def test_a_json_message_of_an_older_record_reads_as_its_protobuf_does(sample_messages):
    for _, name, msg in sample_messages:
        old = json.loads(
            json.dumps({k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in msg.items()})
        )
        got = proto.from_json(name, old)
        want = proto.decode(name, proto.encode(name, msg))
        assert set(got) == set(msg)  # what the JSON had, no more
        for key in got:
            assert _same(got[key], want[key]) and type(got[key]) is type(want[key]), (name, key)
    assert proto.from_json("swarm.AgentLog", {"t": 1, "beliefs": []})["beliefs"].shape == (0, 5)
    assert proto.from_json("swarm.Load", {"t": 0, "extra": "kept"}) == {"t": 0.0, "extra": "kept"}


@pytest.mark.parametrize(
    "msg,match",
    [
        ([1, 2], "a JSON list, not an object"),
        ({"pose": [0.0] * 7}, "no t"),
        ({"t": "0.1"}, "t: a JSON str, not a number"),
        ({"t": True}, "t: a JSON bool, not a number"),
        ({"t": 0, "pose": None}, "pose: null"),
        ({"t": 0, "pose": 1.0}, "pose: a JSON float, not a flat array of numbers"),
        ({"t": 0, "pose": [[1.0, 2.0]]}, r"pose: an array of shape \(1, 2\), not a flat array"),
        ({"t": 0, "pose": [1.0, "x"]}, "pose: not a flat array of numbers"),
    ],
)
def test_a_json_message_of_another_shape_is_refused(msg, match):
    with pytest.raises(MalformedMessage, match=match) as err:
        proto.from_json("swarm.Load", msg)
    assert isinstance(err.value, SwarmError) and isinstance(err.value, ValueError)


@pytest.mark.parametrize(
    "name,msg,match",
    [
        ("swarm.Internal", {"t": 0, "grasp_points": [[1.0, 2.0]]}, "grasp_points: an array of shape"),
        ("swarm.Internal", {"t": 0, "grasp_points": [[1.0, 2.0, 3.0], [1.0]]}, "not rows of 3 numbers"),
        ("swarm.RobotState", {"t": 0, "grasped": 1}, "grasped: a JSON int, not a bool"),
        ("swarm.RobotState", {"t": 0, "status": 3}, "status: a JSON int, not a string"),
    ],
)
def test_a_json_field_of_another_kind_is_refused(name, msg, match):
    with pytest.raises(MalformedMessage, match=match):
        proto.from_json(name, msg)


class _LibraryDecoders(DecoderFactory):
    """What a reader that knows nothing of this project does with a protobuf channel (the
    fallback when mcap-protobuf-support is not installed, written as it does it): the message
    class built by the protobuf library from the channel's own FileDescriptorSet."""

    def decoder_for(self, message_encoding, schema):
        if message_encoding != "protobuf" or schema is None or schema.encoding != "protobuf":
            return None
        pool = descriptor_pool.DescriptorPool()
        for file in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
            pool.Add(file)
        return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name)).FromString


def _third_party_factory() -> DecoderFactory:
    try:
        from mcap_protobuf.decoder import DecoderFactory as McapProtobuf
    except ImportError:
        return _LibraryDecoders()
    return McapProtobuf()


def test_a_record_reads_with_mcaps_own_reader_and_protobuf_as_the_writer_got_it(tmp_path):
    """The whole path as Foxglove takes it: `mcap`'s reader and a protobuf decoder from the
    record's own schemas, with no code of ours, decode every state-rate message to the values
    the writer was given (and Foxglove's own /tf and /scene too)."""
    path = tmp_path / fmt.RECORD_FILE
    scn = load_scenario("carry", robots=4, duration=0.2, sets=MIXED)
    sim = Simulation(scn.config, 0)
    tee = Tee(writer=RecordWriter(path, scn.config, sim.world, 0), memory=fmt.MemorySink())
    sim.attach(tee)
    for _ in range(200):
        sim.step()
    tee.writer.agent_log(1, 0.2, {"wrench": np.arange(6.0), "beliefs": np.ones((2, 5))})
    tee.writer.close()
    written = tee.memory.messages | {
        fmt.robot_agent(1): [{"t": 0.2, "wrench": np.arange(6.0), "beliefs": np.ones((2, 5))}]
    }
    ours: dict[str, list[dict]] = {}
    library: dict[str, list] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[_third_party_factory()])
        protobuf = {
            c.topic for c in reader.get_summary().channels.values() if c.message_encoding == "protobuf"
        }
        for schema, channel, message, decoded in reader.iter_decoded_messages(topics=sorted(protobuf)):
            library.setdefault(channel.topic, []).append(decoded)
            if schema.name in proto.MESSAGES:
                assert schema.encoding == "protobuf" and schema.data == proto.schema_data()
                ours.setdefault(channel.topic, []).append(proto.decode(schema.name, message.data))
    assert {fmt.TF, fmt.SCENE} <= set(library) and library[fmt.TF][0].transforms[0].parent_frame_id == "world"
    protobuf_topics = {t for t in written if t != fmt.EVENTS}
    assert set(ours) == protobuf_topics and len(ours[fmt.LOAD]) == 21
    for topic in protobuf_topics:
        assert len(ours[topic]) == len(library[topic]) == len(written[topic]), topic
        for a, b, lib in zip(ours[topic], written[topic], library[topic]):
            assert set(b) <= set(a)
            for key, value in b.items():
                assert _same(a[key], value), (topic, key)
                if isinstance(value, np.ndarray):
                    assert _same(np.array(getattr(lib, key)).reshape(np.shape(value)), value), (topic, key)
                else:
                    assert getattr(lib, key) == value and type(getattr(lib, key)) is type(value), (topic, key)
