"""No communication, enforced by the transport: through the real router, with its access control
and per-run credentials, each robot sees its own sensors and writes its own command, nothing else."""

from __future__ import annotations

import json
import threading
import time

import pytest
import zenoh
from conftest import free_port, wait_for

from swarm import keys, transport
from swarm.acl import write_configs

W = "default"


@pytest.fixture
def router(started, tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    paths = write_configs(tmp_path / "zenoh", W, 2, endpoint)
    p = started.swarm("router", "--config", str(paths["router"]))
    wait_for(
        lambda: any("swarm-router: up" in ln for ln in p.lines) or p.poll() is not None, 60, "the router"
    )
    assert p.poll() is None, "".join(p.lines)
    sessions = {}

    def session(user):
        if user not in sessions:
            sessions[user] = transport.open_from_file(paths[user])
        return sessions[user]

    yield paths, session
    for s in sessions.values():
        s.close()


class Inbox:
    def __init__(self, session, key):
        self.got, self.lock = [], threading.Lock()
        self.sub = session.declare_subscriber(key, self._on, allowed_origin=zenoh.Locality.REMOTE)

    def _on(self, sample):
        with self.lock:
            self.got.append((str(sample.key_expr), sample.payload.to_bytes()))

    def keys(self):
        with self.lock:
            return sorted({k for k, _ in self.got})


def settle():
    time.sleep(0.4)


def test_a_robot_receives_only_its_own_sensors(router):
    _, session = router
    own = Inbox(session("robot0"), keys.sensors(W, 0))
    other = Inbox(session("robot0"), keys.sensors(W, 1))
    state = Inbox(session("robot0"), keys.world_state(W))
    wildcard = Inbox(session("robot0"), f"swarm/{W}/**")
    control = Inbox(session("robot1"), keys.sensors(W, 1))
    settle()
    server = session("server")
    for _ in range(5):
        server.put(keys.sensors(W, 0), b"s0")
        server.put(keys.sensors(W, 1), b"s1")
        server.put(keys.world_state(W), b"w")
    wait_for(lambda: own.keys() and control.keys(), 10, "the allowed deliveries")
    settle()
    assert own.keys() == [keys.sensors(W, 0)]
    assert control.keys() == [keys.sensors(W, 1)]
    assert other.keys() == [] and state.keys() == []
    # a wildcard in robot0's own session sees nothing beyond what robot0 may receive anyway
    assert set(wildcard.keys()) <= {keys.sensors(W, 0)}


def test_a_robot_writes_only_its_own_command(router):
    _, session = router
    server = session("server")
    inbox = {
        k: Inbox(server, k)
        for k in (keys.cmd(W, 0), keys.cmd(W, 1), keys.sensors(W, 0), keys.leader_wrench(W))
    }
    settle()
    robot0 = session("robot0")
    for _ in range(5):
        robot0.put(keys.cmd(W, 0), b"mine")
        robot0.put(keys.cmd(W, 1), b"spoof")
        robot0.put(keys.sensors(W, 0), b"spoof")
        robot0.put(keys.leader_wrench(W), b"spoof")
    wait_for(lambda: inbox[keys.cmd(W, 0)].keys(), 10, "robot0's own command")
    settle()
    assert {k for k, box in inbox.items() if box.keys()} == {keys.cmd(W, 0)}


def test_the_leader_may_only_push(router):
    _, session = router
    server = session("server")
    leader_box, cmd_box = Inbox(server, keys.leader_wrench(W)), Inbox(server, keys.cmd(W, 0))
    spy = Inbox(session("leader"), keys.sensors(W, 0))
    settle()
    leader = session("leader")
    for _ in range(5):
        leader.put(keys.leader_wrench(W), b"push")
        leader.put(keys.cmd(W, 0), b"spoof")
        server.put(keys.sensors(W, 0), b"s0")
    wait_for(lambda: leader_box.keys(), 10, "the leader's push")
    settle()
    assert cmd_box.keys() == [] and spy.keys() == []


def test_a_wrong_password_cannot_connect(router, tmp_path):
    paths, _ = router
    cfg = json.loads(paths["robot0"].read_text())
    cfg["transport"]["auth"]["usrpwd"]["password"] = "not-the-password"
    cfg["connect"]["timeout_ms"] = 2000
    bad = tmp_path / "bad.json5"
    bad.write_text(json.dumps(cfg))
    with pytest.raises(zenoh.ZError):
        transport.open_from_file(bad)
