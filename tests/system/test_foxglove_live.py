"""`swarm launch --foxglove`: the run's record, live over Foxglove's WebSocket protocol, read by a
real WebSocket client (physics_server/foxglove_live.py, docs/record.md "Live in Foxglove")."""

from __future__ import annotations

import base64
import json
import math
import signal
import socket
import struct
import subprocess
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
from conftest import free_port, read_pids, run_module, swarm, wait_dead, wait_for
from mcap.reader import make_reader
from websockets.sync.client import connect

from launch.run.record import read_record
from physics_server.record_writer import LIVE_COPY
from swarm import record_format as fmt
from swarm import record_proto as proto

SUBPROTOCOL = "foxglove.sdk.v1"  # what foxglove-sdk's server accepts (not foxglove.websocket.v1)
MESSAGE_DATA = 0x01  # binary opcode: u32 subscription id, u64 log time (ns), payload


class FoxgloveClient:
    """A Foxglove WebSocket client on a connection: what the server advertised, and every
    message of its subscriptions, as (log time ns, payload) per topic. It reads only in `pump`."""

    def __init__(self, ws):
        self.ws = ws
        self.info: dict | None = None
        self.channels: dict[int, dict] = {}  # id → the advertised channel
        self.subs: dict[int, str] = {}  # subscription id → topic
        self.got: dict[str, list[tuple[int, bytes]]] = defaultdict(list)

    def pump(self, until, timeout: float, what: str) -> None:
        """Read the server's messages until `until()` holds."""
        deadline = time.monotonic() + timeout
        while not until():
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError(f"timed out waiting for {what}")
            try:
                self._take(self.ws.recv(timeout=min(left, 0.5)))
            except TimeoutError:
                pass

    def _take(self, m: str | bytes) -> None:
        if isinstance(m, str):
            j = json.loads(m)
            if j["op"] == "serverInfo":
                self.info = j
            elif j["op"] == "advertise":
                self.channels.update({c["id"]: c for c in j["channels"]})
            elif j["op"] == "unadvertise":
                for i in j["channelIds"]:
                    self.channels.pop(i, None)
        elif m[0] == MESSAGE_DATA:
            sub, log_time = struct.unpack_from("<IQ", m, 1)
            self.got[self.subs[sub]].append((log_time, bytes(m[13:])))

    def topics(self) -> dict[str, dict]:
        return {c["topic"]: c for c in self.channels.values()}

    def subscribe(self, *topics: str) -> None:
        self.pump(lambda: set(topics) <= set(self.topics()), 30, f"{topics} advertised")
        channels, subs = self.topics(), []
        for topic in topics:
            sub = len(self.subs) + 1
            self.subs[sub] = topic
            subs.append({"id": sub, "channelId": channels[topic]["id"]})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def decode(self, topic: str, payload: bytes) -> dict:
        """A message of `topic`, by its channel's encoding: the record's protobuf or JSON."""
        ch = self.topics()[topic]
        return (
            proto.decode(ch["schemaName"], payload) if ch["encoding"] == "protobuf" else json.loads(payload)
        )

    def decoded(self, topic: str) -> list[tuple[int, dict]]:
        return [(t, self.decode(topic, p)) for t, p in self.got[topic]]

    def latest(self, topic: str) -> dict | None:
        """The newest message of `topic`, decoded (`pump` checks after each message)."""
        got = self.got[topic]
        return self.decode(topic, got[-1][1]) if got else None


def _varint(b: bytes, i: int) -> tuple[int, int]:
    out = shift = 0
    while True:
        out |= (b[i] & 0x7F) << shift
        shift += 7
        i += 1
        if not b[i - 1] & 0x80:
            return out, i


def _fields(b: bytes) -> list[tuple[int, bytes | int]]:
    """A protobuf message's top-level fields, (number, bytes of a length-delimited one or the
    value of a varint); fixed 32/64-bit ones as their bytes."""
    out: list[tuple[int, bytes | int]] = []
    i = 0
    while i < len(b):
        key, i = _varint(b, i)
        number, kind = key >> 3, key & 7
        if kind == 0:
            v, i = _varint(b, i)
            out.append((number, v))
        elif kind == 2:
            n, i = _varint(b, i)
            out.append((number, b[i : i + n]))
            i += n
        else:
            size = 8 if kind == 1 else 4
            out.append((number, b[i : i + size]))
            i += size
    return out


def tf_children(payload: bytes) -> set[str]:
    """The child frames of a foxglove.FrameTransforms message (field 1: the transforms; each
    one's field 3: child_frame_id)."""
    return {
        value.decode()
        for number, tf in _fields(payload)
        if number == 1 and isinstance(tf, bytes)
        for n, value in _fields(tf)
        if n == 3 and isinstance(value, bytes)
    }


def record_payloads(out: Path, topic: str) -> list[tuple[int, bytes]]:
    """Every message of `topic` in the run's record file, as (log time, bytes)."""
    with open(out / fmt.RECORD_FILE, "rb") as f:
        return [(m.log_time, m.data) for _, _, m in make_reader(f).iter_messages(topics=[topic])]


def record_channel_metadata(out: Path) -> list[dict[str, str]]:
    with open(out / fmt.RECORD_FILE, "rb") as f:
        summary = make_reader(f).get_summary()
        assert summary is not None
        return [dict(c.metadata) for c in summary.channels.values()]


def one_line_error(r: subprocess.CompletedProcess, *needles: str, prog: str = "swarm") -> str:
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    lines = [ln for ln in (r.stdout + r.stderr).splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"{prog}: error:"), lines
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


def test_a_client_sees_the_records_channels_live_and_a_late_one_still_gets_the_scene(started, tmp_path):
    out, fox = tmp_path / "live", free_port()
    p = started.swarm(
        "launch", "hold", "--robots", "1", "--port", str(free_port()), "--foxglove", str(fox),
        "--out", str(out), out=out,
    )  # fmt: skip
    url = f"ws://127.0.0.1:{fox}"
    wait_for(lambda: any("live in Foxglove" in ln for ln in p.lines) or p.poll() is not None, 120, "launch")
    assert p.poll() is None, "".join(p.lines)
    banner = next(ln for ln in p.lines if "live in Foxglove" in ln)
    assert f"open {url} (Open connection → Foxglove WebSocket)" in banner
    pids = read_pids(out)
    assert f"swarm-server: foxglove live on {url}" in (out / "logs" / "server.log").read_text()

    with connect(url, subprotocols=[SUBPROTOCOL], open_timeout=10) as ws:
        a = FoxgloveClient(ws)
        record_topics = {fmt.TF, fmt.SCENE, fmt.LOAD, fmt.LEADER, fmt.INTERNAL, fmt.MUJOCO}
        record_topics |= {fmt.robot_state(0), fmt.robot_description(0)}
        a.pump(lambda: a.info is not None and record_topics <= set(a.topics()), 30, "the record's channels")
        assert a.info["name"] == "force-swarm world default"
        names = [c["topic"] for c in a.channels.values()]
        assert len(names) == len(set(names)), names  # one channel per topic: the live copies replace
        ch = a.topics()
        assert ch[fmt.TF]["schemaName"] == "foxglove.FrameTransforms"
        assert ch[fmt.SCENE]["schemaName"] == "foxglove.SceneUpdate"
        assert ch[fmt.LOAD]["schemaName"] == "swarm.Load" and ch[fmt.LOAD]["encoding"] == "protobuf"
        assert ch[fmt.LOAD]["schemaEncoding"] == "protobuf"  # a FileDescriptorSet, in base64 over JSON
        assert base64.b64decode(ch[fmt.LOAD]["schema"]) == proto.schema_data()
        assert ch[fmt.robot_description(0)]["encoding"] == "json"  # what is not at the state rate

        a.subscribe(fmt.LOAD, fmt.LEADER, fmt.MUJOCO, fmt.SCENE, fmt.robot_description(0), fmt.TF)
        a.pump(lambda: len(a.got[fmt.LOAD]) >= 50 and a.got[fmt.SCENE], 30, "0.5 s of /load and the scene")
        loads = a.decoded(fmt.LOAD)
        times = np.array([m["t"] for _, m in loads])
        assert np.all(np.diff(times) > 0) and times[0] > 0  # it joined after t=0: still a scene
        assert all(log_time == round(m["t"] * 1e9) for log_time, m in loads)
        pose = np.array([m["pose"] for _, m in loads])
        assert np.isfinite(pose).all()
        mujoco = a.decoded(fmt.MUJOCO)
        assert np.isfinite(np.array([m["qpos"] for _, m in mujoco])).all()
        urdf = a.decoded(fmt.robot_description(0))[0][1]["data"]
        assert urdf.startswith("<") and 'name="r0/panda_link0"' in urdf

        leader = str(out / "zenoh" / "leader.json5")
        r = swarm("leader", "push", "--force", "20", "0", "0", "--duration", "1", "--zenoh-config", leader)
        assert r.returncode == 0, r.stderr
        a.pump(
            lambda: (m := a.latest(fmt.LEADER)) is not None and abs(m["wrench"][0] - 20) < 1e-9,
            30,
            "the push live",
        )
        pushed = next(m for _, m in a.decoded(fmt.LEADER) if abs(m["wrench"][0] - 20) < 1e-9)
        assert pushed["wrench"][1:].tolist() == [0, 0, 0, 0, 0]
        a.subscribe(fmt.EVENTS)  # its channel came with the push's event

        # a client that joins now gets the scene, the URDF and, within a flush, every frame
        with connect(url, subprotocols=[SUBPROTOCOL], open_timeout=10) as ws_b:
            b = FoxgloveClient(ws_b)
            b.subscribe(fmt.SCENE, fmt.robot_description(0), fmt.TF)
            frames: set[str] = set()  # what /tf brought so far
            every_frame = {"load", "r0/base", "r0/panda_link0", "r0/panda_link7", "r0/panda_hand_tcp"}

            def drawable() -> bool:
                for _, m in b.got.pop(fmt.TF, []):
                    frames.update(tf_children(m))
                return bool(b.got[fmt.SCENE] and b.got[fmt.robot_description(0)] and every_frame <= frames)

            b.pump(drawable, 10, "the late joiner's scene, URDF and frames")
            assert b.got[fmt.SCENE][0][1] == a.got[fmt.SCENE][0][1]
            assert b.got[fmt.SCENE][0][0] > a.got[fmt.SCENE][0][0] >= 0  # stamped when sent
            assert b.decoded(fmt.robot_description(0))[0][1]["data"] == urdf
        # Ctrl-C with a client connected: the run's end reaches it, then the server stops
        p.send_signal(signal.SIGINT)
        a.pump(lambda: (m := a.latest(fmt.EVENTS)) is not None and m["kind"] == fmt.END, 60, "the end, live")
    assert p.wait(60) == 0, "".join(p.lines)
    assert wait_dead(pids.values()) == []
    log = (out / "logs" / "server.log").read_text()
    assert "already exists" not in log and "Started server" not in log, log  # the SDK's lines stay out

    # what went live is the record: the same messages, and the static ones once in the file
    rec = read_record(out)
    assert rec.complete
    assert rec.counts[fmt.SCENE] == 1 and rec.counts[fmt.robot_description(0)] == 1
    assert all(LIVE_COPY not in m for m in record_channel_metadata(out))
    assert record_payloads(out, fmt.SCENE)[0][1] == a.got[fmt.SCENE][0][1]
    in_file = dict(record_payloads(out, fmt.LOAD))
    assert all(in_file[t] == payload for t, payload in a.got[fmt.LOAD])
    start = rec.messages[fmt.LOAD][0]["pose"]
    # held: the load within 5 mm of where the scenario put it before the push
    assert all(math.dist(m["pose"][:3], start[:3]) < 5e-3 for _, m in loads)


def test_a_bad_foxglove_port_is_one_line_and_exit_2_before_any_process_starts(tmp_path):
    out = tmp_path / "bad"
    one_line_error(
        swarm("launch", "--foxglove", "70000", "--out", str(out), timeout=60), "between 1 and 65535"
    )
    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        port = held.getsockname()[1]
        one_line_error(swarm("launch", "--foxglove", str(port), "--out", str(out), timeout=60), "in use")
    assert not out.exists()  # no run folder, so no process of it


def server(*args: str) -> subprocess.CompletedProcess:
    return run_module("physics_server", *args, timeout=60)


def test_the_servers_foxglove_option_is_refused_in_one_line_without_a_record_or_a_free_port(tmp_path):
    from launch.scenarios.scenario import load_scenario

    config = tmp_path / "config.json"
    config.write_text(json.dumps(load_scenario("hold", 1).config.to_tables()))
    # the server process's own lines begin with its name
    one_line_error(server("--config", str(config), "--foxglove", "0"), "needs --out", prog="swarm-server")
    one_line_error(
        server("--config", str(config), "--foxglove", "localhost:x"), "[HOST:]PORT", prog="swarm-server"
    )
    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        port = held.getsockname()[1]
        out = tmp_path / "run"
        one_line_error(
            server("--config", str(config), "--out", str(out), "--foxglove", f"127.0.0.1:{port}"),
            "taken",
            prog="swarm-server",
        )
    assert not (out / fmt.RECORD_FILE).exists()  # a run that never started leaves no record
