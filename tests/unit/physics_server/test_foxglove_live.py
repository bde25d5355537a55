"""The record's channels served live (physics_server/foxglove_live.py), in this process: the
writer, its Foxglove WebSocket server on a free port, and a WebSocket client."""

from __future__ import annotations

import json
import socket
import struct
import time

import pytest
from websockets.sync.client import connect

from launch.run.record import read_record
from launch.scenarios.scenario import load_scenario
from physics_server.foxglove_live import LiveServer, parse_address, ws_url
from physics_server.record_writer import LIVE_COPY, RecordWriter, prefixed_urdf, scene
from physics_server.simulation import Simulation
from swarm import record_format as fmt
from swarm.errors import UsageError


@pytest.mark.parametrize(
    "text,address",
    [
        ("8765", ("127.0.0.1", 8765)),
        ("0", ("127.0.0.1", 0)),
        ("0.0.0.0:9000", ("0.0.0.0", 9000)),
        ("localhost:65535", ("localhost", 65535)),
        ("[::1]:8765", ("::1", 8765)),
    ],
)
def test_an_address_is_host_and_port(text, address):
    assert parse_address(text) == address


@pytest.mark.parametrize("text", ["", "x", "65536", "-1", "127.0.0.1:", "::1:8765", "host:8o", "١٢"])
def test_a_bad_address_is_refused(text):
    with pytest.raises(ValueError, match=r"\[HOST:\]PORT"):
        parse_address(text)


def test_a_url_brackets_an_ipv6_host():
    assert ws_url("127.0.0.1", 8765) == "ws://127.0.0.1:8765"
    assert ws_url("::1", 8765) == "ws://[::1]:8765"


def _writer(path):
    scn = load_scenario("hold", robots=1, duration=1.0)
    sim = Simulation(scn.config, 0)
    w = RecordWriter(path, scn.config, sim.world, 0)
    sim.attach(w)
    return sim, w


def _read_until(ws, done, got):
    """The server's messages into `got` (text ops by op, binary by subscription id) until `done()`."""
    while not done():
        m = ws.recv(timeout=10)
        if isinstance(m, str):
            j = json.loads(m)
            got.setdefault(j["op"], []).append(j)
        else:
            sub, log_time = struct.unpack_from("<IQ", m, 1)
            got.setdefault(sub, []).append((log_time, m[13:]))


def test_a_late_joiner_gets_what_was_logged_once_and_the_file_holds_it_once(tmp_path):
    path = tmp_path / fmt.RECORD_FILE
    sim, w = _writer(path)
    live = LiveServer(w, "127.0.0.1", 0, name="test")
    try:
        assert live.port > 0 and live.url == f"ws://127.0.0.1:{live.port}"
        for _ in range(200):  # 0.2 s, 21 samples, before anyone connects
            sim.step()
        with connect(live.url, subprotocols=["foxglove.sdk.v1"]) as ws:
            got: dict = {}
            topics = {fmt.SCENE, fmt.robot_description(0), fmt.LOAD, fmt.TF}
            advertised = lambda: {c["topic"]: c for a in got.get("advertise", []) for c in a["channels"]}  # noqa: E731
            _read_until(ws, lambda: topics <= set(advertised()), got)
            assert got["serverInfo"][0]["name"] == "test"
            channels = advertised()
            # the static topics from their live copies, the rest from the record's own channels
            assert channels[fmt.SCENE]["metadata"] == {LIVE_COPY: "static"}
            assert channels[fmt.SCENE]["schemaName"] == "foxglove.SceneUpdate"
            assert channels[fmt.robot_description(0)]["schemaName"] == "swarm.RobotDescription"
            assert LIVE_COPY not in channels[fmt.LOAD].get("metadata", {})
            ids = {fmt.SCENE: 1, fmt.robot_description(0): 2}
            subs = [{"id": i, "channelId": channels[t]["id"]} for t, i in ids.items()]
            ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            _read_until(ws, lambda: 1 in got and 2 in got, got)
        names = w.tree.names
        assert got[1] == [(200_000_000, scene(sim.world.model, names).encode())]  # stamped when sent
        assert json.loads(got[2][0][1]) == {"data": prefixed_urdf(0)}
    finally:
        live.stop()
    live.stop()  # again: a no-op
    w.close()
    rec = read_record(path)
    assert rec.counts[fmt.SCENE] == 1 and rec.counts[fmt.robot_description(0)] == 1
    assert rec.counts[fmt.LOAD] == 21


def _subscribe(live, ws, topic: str) -> dict:
    """Subscribe `ws` to `topic` as subscription 1; returns once the server has the subscription
    (what is logged from then on goes to it)."""
    got: dict = {}
    advertised = lambda: {c["topic"]: c for a in got.get("advertise", []) for c in a["channels"]}  # noqa: E731
    _read_until(ws, lambda: topic in advertised(), got)
    sub = {"id": 1, "channelId": advertised()[topic]["id"]}
    ws.send(json.dumps({"op": "subscribe", "subscriptions": [sub]}))
    deadline = time.monotonic() + 10  # for the subscription to reach the server
    while not live.subscribed:
        assert time.monotonic() < deadline, "the server never had the subscription"
        time.sleep(0.01)
    return got


def test_at_the_end_a_client_gets_every_message_before_the_server_stops(tmp_path, monkeypatch):
    """The SDK's stop drops what it has not sent yet (here, without the drain, the last few
    hundred of 2000 messages logged just before it); the live server first lets its clients take
    the last messages and leave, and stops at once when they have. One that stays is cut after
    the linger."""
    import threading

    import foxglove

    from physics_server import foxglove_live

    _, w = _writer(tmp_path / fmt.RECORD_FILE)
    burst = foxglove.Channel("/burst", message_encoding="json", context=w.ctx)  # like the end's burst
    live = LiveServer(w, "127.0.0.1", 0, name="test")
    with connect(live.url, subprotocols=["foxglove.sdk.v1"]) as ws:
        got = _subscribe(live, ws, "/burst")
        for k in range(2000):
            burst.log(json.dumps({"k": k, "pad": "x" * 500}).encode(), log_time=k)

        def read_all_then_leave() -> None:
            _read_until(ws, lambda: len(got.get(1, [])) >= 2000, got)
            ws.close()

        # the server ends before this slow client has read anything
        reader = threading.Thread(target=read_all_then_leave)
        t0 = time.monotonic()
        later = threading.Timer(0.2, reader.start)
        later.start()
        live.stop()
        waited = time.monotonic() - t0
        later.join()
        reader.join(10)
    assert 0.2 <= waited < foxglove_live.LINGER_S  # it stopped once the client had left
    assert [t for t, _ in got[1]] == list(range(2000))  # every one, in order
    # a client that stays connected is cut after the linger
    monkeypatch.setattr(foxglove_live, "LINGER_S", 0.3)
    live = LiveServer(w, "127.0.0.1", 0, name="test")
    with connect(live.url, subprotocols=["foxglove.sdk.v1"]) as ws:
        _subscribe(live, ws, fmt.LOAD)
        t0 = time.monotonic()
        live.stop()
        assert time.monotonic() - t0 >= 0.3
    w.close()


def test_a_port_in_use_is_a_usage_error_and_the_writer_goes_on(tmp_path):
    path = tmp_path / fmt.RECORD_FILE
    sim, w = _writer(path)
    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        port = held.getsockname()[1]
        with pytest.raises(UsageError, match=f"cannot listen on 127.0.0.1:{port}: the port is taken"):
            LiveServer(w, "127.0.0.1", port)
    sim.step()
    w.discard()
    assert not path.exists()
