"""No communication, enforced by the transport: through the real router, with its access control
and per-run credentials, each robot sees its own sensors and writes its own command, nothing else;
every other user has only its role's rights (least privilege): the server puts sensors and the
world state and receives commands, the leader's and the operator's messages; the monitor only
reads; the leader and the operator each put their own topic only."""

from __future__ import annotations

import json
import threading
import time

import pytest
import zenoh
from conftest import free_port, wait_for
from conftest import swarm as run_swarm

from swarm import keys, protocol, transport
from swarm.acl import write_configs

W = "default"


# behind a separate router (`swarm run --router`): slow; the default run has it in test_faults
@pytest.fixture(params=["embedded", pytest.param("router", marks=pytest.mark.slow)])
def router(request, started, tmp_path):
    """The access-controlled node of a two-robot world, both ways a run can have it: `embedded`,
    the server's own session is the router (what `swarm run` does); `router`, a separate
    `swarm router` process, with the server connecting as a client (`swarm run --router`). Yields
    the configs and `session(user)`; `session.mode` says which."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    paths = write_configs(tmp_path / "zenoh", W, 2, endpoint)
    sessions = {}
    if request.param == "embedded":
        sessions[("server", "")] = transport.open_from_file(paths["router"])
    else:
        p = started.swarm("router", "--config", str(paths["router"]))
        wait_for(
            lambda: any("swarm-router: up" in ln for ln in p.lines) or p.poll() is not None, 60, "the router"
        )
        assert p.poll() is None, "".join(p.lines)

    def session(user, name=""):
        """`user`'s session (one per `name`: a second session of the same user is another client)."""
        if (user, name) not in sessions:
            sessions[(user, name)] = transport.open_from_file(paths[user])
        return sessions[(user, name)]

    session.mode = request.param
    yield paths, session
    for key in sorted(sessions, key=lambda k: k == ("server", "")):  # the clients first
        sessions[key].close()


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

    def count(self, key=None, payload=None):
        """Samples received, on `key` and with `payload` when given."""
        with self.lock:
            return sum((key is None or k == key) and (payload is None or p == payload) for k, p in self.got)


def settle():
    time.sleep(0.4)


def put(session, key, payload):
    """A put that is never dropped. A session's own `put` drops a message under congestion (Zenoh's
    default for puts); on a loaded machine that lost one in five back-to-back puts, behind a
    separate router. These tests count what access control lets through, so every put must arrive."""
    session.put(key, payload, congestion_control=zenoh.CongestionControl.BLOCK)


N = 5  # puts of each message in a test
SPOOF = b"spoof"
ALL_KEYS = [
    keys.sensors(W, 0),
    keys.sensors(W, 1),
    keys.cmd(W, 0),
    keys.cmd(W, 1),
    keys.leader_wrench(W),
    keys.operator(W),
    keys.world_state(W),
]


def test_a_robot_receives_only_its_own_sensors(router):
    _, session = router
    own = Inbox(session("robot0"), keys.sensors(W, 0))
    other = Inbox(session("robot0"), keys.sensors(W, 1))
    state = Inbox(session("robot0"), keys.world_state(W))
    wildcard = Inbox(session("robot0"), f"swarm/{W}/**")
    control = Inbox(session("robot1"), keys.sensors(W, 1))
    settle()
    server = session("server")
    for _ in range(N):
        put(server, keys.sensors(W, 0), b"s0")
        put(server, keys.sensors(W, 1), b"s1")
        put(server, keys.world_state(W), b"w")
    wait_for(lambda: own.keys() and control.keys(), 10, "the allowed deliveries")
    settle()
    assert own.keys() == [keys.sensors(W, 0)]
    assert control.keys() == [keys.sensors(W, 1)]
    assert other.keys() == [] and state.keys() == []
    # a wildcard in robot0's own session sees nothing beyond what robot0 may receive anyway
    assert set(wildcard.keys()) <= {keys.sensors(W, 0)}
    assert own.count(payload=b"s0") == N and control.count(payload=b"s1") == N


def test_a_robot_writes_only_its_own_command(router):
    _, session = router
    server = session("server")
    inbox = {
        k: Inbox(server, k)
        for k in (
            keys.cmd(W, 0),
            keys.cmd(W, 1),
            keys.sensors(W, 0),
            keys.leader_wrench(W),
            keys.operator(W),
        )
    }
    twin = Inbox(session("robot0", "twin"), keys.sensors(W, 0))  # robot0's own sensor reader
    watch = Inbox(session("monitor"), keys.everything(W))  # whatever the router lets in
    settle()
    robot0 = session("robot0")
    for _ in range(N):
        put(robot0, keys.cmd(W, 0), b"mine")
        put(robot0, keys.cmd(W, 1), SPOOF)
        put(robot0, keys.sensors(W, 0), SPOOF)
        put(robot0, keys.leader_wrench(W), SPOOF)
        put(robot0, keys.operator(W), SPOOF)
        put(robot0, keys.world_state(W), SPOOF)
    wait_for(lambda: inbox[keys.cmd(W, 0)].keys(), 10, "robot0's own command")
    settle()
    assert {k for k, box in inbox.items() if box.keys()} == {keys.cmd(W, 0)}
    assert inbox[keys.cmd(W, 0)].count(payload=b"mine") == N
    assert twin.count() == 0
    assert watch.count() == N and watch.keys() == [keys.cmd(W, 0)]


def test_the_leader_may_only_push(router):
    _, session = router
    server = session("server")
    leader_box, cmd_box = Inbox(server, keys.leader_wrench(W)), Inbox(server, keys.cmd(W, 0))
    operator_box = Inbox(server, keys.operator(W))
    spy = Inbox(session("leader"), keys.sensors(W, 0))
    spy_all = Inbox(session("leader"), keys.everything(W))
    robot0 = Inbox(session("robot0"), keys.sensors(W, 0))
    watch = Inbox(session("monitor"), keys.everything(W))
    settle()
    leader = session("leader")
    for _ in range(N):
        put(leader, keys.leader_wrench(W), b"push")
        put(leader, keys.cmd(W, 0), SPOOF)
        put(leader, keys.sensors(W, 0), SPOOF)
        put(leader, keys.operator(W), SPOOF)
        put(leader, keys.world_state(W), SPOOF)
        put(server, keys.sensors(W, 0), b"s0")
    wait_for(lambda: leader_box.keys(), 10, "the leader's push")
    wait_for(lambda: robot0.count() >= N, 10, "robot0's sensors")
    settle()
    assert cmd_box.keys() == [] and spy.keys() == []
    assert leader_box.count(payload=b"push") == N and operator_box.count() == 0
    assert spy_all.count() == 0  # the leader reads nothing, not even with a wildcard
    assert robot0.count() == robot0.count(payload=b"s0") == N
    assert watch.count(payload=SPOOF) == 0 and watch.count(keys.leader_wrench(W), b"push") == N


def test_the_operator_may_only_put_operator_commands(router):
    _, session = router
    server = session("server")
    boxes = {k: Inbox(server, k) for k in (keys.operator(W), keys.cmd(W, 0), keys.leader_wrench(W))}
    robot0 = Inbox(session("robot0"), keys.sensors(W, 0))
    spy_all = Inbox(session("operator"), keys.everything(W))
    watch = Inbox(session("monitor"), keys.everything(W))
    settle()
    operator = session("operator")
    reset = protocol.encode_operator("reset", 1)
    for _ in range(N):
        put(operator, keys.operator(W), reset)
        for k in ALL_KEYS:
            if k != keys.operator(W):
                put(operator, k, SPOOF)
        put(server, keys.sensors(W, 0), b"s0")
    wait_for(lambda: boxes[keys.operator(W)].count() >= N, 10, "the operator's commands")
    wait_for(lambda: robot0.count() >= N, 10, "robot0's sensors")
    settle()
    got = boxes[keys.operator(W)]
    assert got.count() == got.count(payload=reset) == N
    assert protocol.decode_operator(got.got[0][1]) == ("reset", 1)
    assert boxes[keys.cmd(W, 0)].count() == boxes[keys.leader_wrench(W)].count() == 0
    assert robot0.count(payload=SPOOF) == 0
    assert spy_all.count() == 0  # the operator reads nothing
    assert watch.count(payload=SPOOF) == 0 and watch.count(keys.operator(W), reset) == N


def test_the_monitor_only_reads(router):
    _, session = router
    server = session("server")
    boxes = {k: Inbox(server, k) for k in ALL_KEYS if k not in (keys.sensors(W, 0), keys.sensors(W, 1))}
    robots = [Inbox(session(f"robot{i}"), keys.sensors(W, i)) for i in range(2)]
    state = Inbox(session("monitor"), keys.world_state(W))
    other = Inbox(session("monitor", "other"), keys.everything(W))  # a second monitor
    settle()
    monitor = session("monitor")
    for _ in range(N):
        for k in ALL_KEYS:
            put(monitor, k, SPOOF)
        put(server, keys.world_state(W), b"w")
        put(server, keys.sensors(W, 0), b"s0")
        put(session("robot0"), keys.cmd(W, 0), b"c0")  # the server's inbox is live
    wait_for(lambda: state.count() >= N and boxes[keys.cmd(W, 0)].count() >= N, 10, "the allowed traffic")
    settle()
    # the monitor reads the world state, and observes the rest of the world's traffic
    assert state.count() == state.count(payload=b"w") == N
    assert other.count(keys.world_state(W), b"w") == other.count(keys.sensors(W, 0), b"s0") == N
    assert other.count(keys.cmd(W, 0), b"c0") == N
    # ...but none of its own puts reaches anyone
    assert {k: box.count() for k, box in boxes.items()} == {k: N if k == keys.cmd(W, 0) else 0 for k in boxes}
    assert boxes[keys.cmd(W, 0)].count(payload=SPOOF) == 0
    assert [r.count(payload=SPOOF) for r in robots] == [0, 0] and robots[0].count(payload=b"s0") == N
    assert other.count(payload=SPOOF) == 0


def test_a_monitors_wildcard_hears_the_servers_publishers(router):
    """A declared publisher drops its puts while it knows of no matching subscriber; the server
    learns of every subscription under the world, so a monitor's wildcard alone gets its data."""
    _, session = router
    watch = Inbox(session("monitor"), keys.everything(W))  # the only subscriber
    server = session("server")
    pubs = [  # the server's world-state publisher drops under congestion; here none may (see `put`)
        server.declare_publisher(keys.world_state(W), congestion_control=zenoh.CongestionControl.BLOCK),
        transport.fast_publisher(server, keys.sensors(W, 1)),
    ]
    wait_for(lambda: all(transport.matched(p) for p in pubs), 10, "the monitor's wildcard")
    for _ in range(N):
        for p in pubs:
            p.put(b"x")
    wait_for(lambda: watch.count() >= 2 * N, 10, "the world state and robot1's sensors")
    settle()
    assert watch.count(keys.world_state(W)) == watch.count(keys.sensors(W, 1)) == N


def test_the_server_puts_only_sensors_and_the_world_state(router):
    """Behind a separate router, the router refuses the server's puts beyond its rights. When
    the server's session is the router, its own puts are not filtered (Zenoh filters what
    crosses a link, not a session's own traffic): the monitor, which may receive everything,
    then hears them all, and the robots, the leader and the operator still receive nothing
    beyond their rights."""
    _, session = router
    server = session("server")
    watch = Inbox(session("monitor"), keys.everything(W))  # the server hears of this subscriber
    robots = [{k: Inbox(session(f"robot{i}"), k) for k in ALL_KEYS} for i in range(2)]
    others = [Inbox(session(u), k) for u in ("leader", "operator") for k in ALL_KEYS]
    twin = Inbox(session("server", "twin"), keys.sensors(W, 0)) if session.mode == "router" else None
    settle()
    for _ in range(N):
        for k in ALL_KEYS:
            put(server, k, b"x")
    wait_for(lambda: watch.count() >= 3 * N, 10, "the server's sensors and world state")
    settle()
    allowed = {keys.sensors(W, 0), keys.sensors(W, 1), keys.world_state(W)}
    if session.mode == "embedded":
        assert {k: watch.count(k) for k in ALL_KEYS} == dict.fromkeys(ALL_KEYS, N)
    else:
        assert {k: watch.count(k) for k in ALL_KEYS} == {k: N if k in allowed else 0 for k in ALL_KEYS}
        assert twin is not None and twin.count() == 0  # the server reads no sensors
    for i, boxes in enumerate(robots):
        own = {k: N * (k == keys.sensors(W, i)) for k in ALL_KEYS}
        assert {k: b.count() for k, b in boxes.items()} == own
    assert [b.count() for b in others] == [0] * len(others)


def test_the_server_receives_every_allowed_message(router):
    _, session = router
    server = session("server")
    boxes = {
        k: Inbox(server, k) for k in (keys.cmd(W, 0), keys.cmd(W, 1), keys.leader_wrench(W), keys.operator(W))
    }
    settle()
    senders = {
        keys.cmd(W, 0): session("robot0"),
        keys.cmd(W, 1): session("robot1"),
        keys.leader_wrench(W): session("leader"),
        keys.operator(W): session("operator"),
    }
    for _ in range(N):
        for k, sender in senders.items():
            put(sender, k, b"ok")
    wait_for(lambda: all(b.count() >= N for b in boxes.values()), 10, "every allowed message")
    settle()
    assert {k: b.count(k, b"ok") for k, b in boxes.items()} == {k: N for k in boxes}


def test_every_publisher_hears_of_its_subscribers(router):
    """matching_status, which the launcher and `swarm leader`/`swarm robot` wait on, works for each
    user that may put, and only on its own keys."""
    _, session = router
    server = session("server")
    subs = [  # the subscribers each publisher should hear of
        Inbox(server, k) for k in (keys.cmd(W, 0), keys.cmd(W, 1), keys.leader_wrench(W), keys.operator(W))
    ]
    subs += [Inbox(session("robot0"), keys.sensors(W, 0)), Inbox(session("monitor"), keys.world_state(W))]
    settle()
    own = {
        "robot0": keys.cmd(W, 0),
        "robot1": keys.cmd(W, 1),
        "leader": keys.leader_wrench(W),
        "operator": keys.operator(W),
    }
    pubs = {u: session(u).declare_publisher(k) for u, k in own.items()}
    pubs["server sensors"] = server.declare_publisher(keys.sensors(W, 0))
    pubs["server state"] = server.declare_publisher(keys.world_state(W))
    foreign = {
        "robot0": session("robot0").declare_publisher(keys.cmd(W, 1)),
        "leader": session("leader").declare_publisher(keys.operator(W)),
        "operator": session("operator").declare_publisher(keys.leader_wrench(W)),
        "monitor": session("monitor").declare_publisher(keys.cmd(W, 0)),
    }
    wait_for(lambda: all(transport.matched(p) for p in pubs.values()), 10, "every match")
    settle()
    assert {u: transport.matched(p) for u, p in pubs.items()} == dict.fromkeys(pubs, True)
    assert {u: transport.matched(p) for u, p in foreign.items()} == dict.fromkeys(foreign, False)


def test_swarm_robot_reset_reaches_the_server(router):
    paths, session = router
    box = Inbox(session("server"), keys.operator(W))
    settle()
    r = run_swarm("robot", "reset", "1", "--zenoh-config", str(paths["operator"]), timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines() == [f"swarm: robot 1 reset sent to {paths['operator']}"]
    wait_for(lambda: box.count(), 10, "the reset")
    settle()
    assert box.count() == 1 and protocol.decode_operator(box.got[0][1]) == ("reset", 1)


@pytest.mark.slow  # six CLI runs; test_cli has the usage errors
def test_swarm_robot_reset_refuses_in_one_line(router):
    paths, session = router
    box = Inbox(session("server"), keys.operator(W))
    settle()
    # a bad request is a usage error (exit 2); a server that is not there, or does not hear this
    # credential on that key, is a failure to reach it (exit 1), told as the client's own line
    operator, leader = str(paths["operator"]), str(paths["leader"])
    no_one = f"tcp/127.0.0.1:{free_port()}"
    unheard, unreached, usage = (
        "swarm robot: error: no physics server",
        "swarm robot: error: nobody",
        "swarm: error:",
    )
    runs = {
        "leader's credential": (1, unheard, ("0", "--zenoh-config", leader)),
        "another world": (1, unheard, ("0", "--world", "elsewhere", "--zenoh-config", operator)),
        "no server": (1, unreached, ("0", "--connect", no_one, "--wait", "0.5")),
        "id too large": (2, usage, ("16", "--zenoh-config", operator)),
        "negative id": (2, usage, ("-1", "--zenoh-config", operator)),
        "not an id": (2, usage, ("one",)),
    }
    for what, (code, begins, args) in runs.items():
        r = run_swarm("robot", "reset", *args, timeout=60)
        assert r.returncode == code, (what, r.stdout, r.stderr)
        last = r.stderr.splitlines()[-1]
        assert last.startswith(begins), (what, r.stderr)
        assert len(r.stderr.splitlines()) == (2 if what == "no server" else 1), (what, r.stderr)
        assert r.stdout == "", what
    settle()
    assert box.count() == 0


def test_a_wrong_password_cannot_connect(router, tmp_path):
    paths, _ = router
    cfg = json.loads(paths["robot0"].read_text())
    cfg["transport"]["auth"]["usrpwd"]["password"] = "not-the-password"
    cfg["connect"]["timeout_ms"] = 2000
    bad = tmp_path / "bad.json5"
    bad.write_text(json.dumps(cfg))
    with pytest.raises(zenoh.ZError):
        transport.open_from_file(bad)


def test_an_agents_telemetry_reaches_the_server_and_no_other_agent(router):
    _, session = router
    server = Inbox(session("server"), keys.telemetry(W, 0))
    server_other = Inbox(session("server"), keys.telemetry(W, 1))
    peer = Inbox(session("robot1"), keys.telemetry(W, 0))  # another agent listening in
    peer_wild = Inbox(session("robot1"), f"swarm/{W}/**")
    settle()
    robot0 = session("robot0")
    for _ in range(N):
        put(robot0, keys.telemetry(W, 0), b"t0")
        put(robot0, keys.telemetry(W, 1), SPOOF)  # robot0 may not report for robot1
    wait_for(lambda: server.count() == N, 10, "the server's telemetry")
    settle()
    assert server.count(payload=b"t0") == N and server_other.count() == 0
    assert peer.count() == 0 and peer_wild.count(payload=b"t0") == 0 and peer_wild.count(payload=SPOOF) == 0


def test_only_a_monitor_may_ask_for_the_worlds_description(router):
    """`swarm view` rebuilds the world from the server's description (its resolved config); a
    robot, the leader or the operator asking for it gets no answer, and nobody else may answer."""
    _, session = router
    server = session("server")
    answer = protocol.encode_description(W, {"scenario": {"name": "team"}})
    queryable = server.declare_queryable(keys.world_description(W), lambda q: q.reply(q.key_expr, answer))
    impostor = session("robot1", "impostor").declare_queryable(
        keys.world_description(W), lambda q: q.reply(q.key_expr, SPOOF)
    )
    settle()

    def ask(user):
        return [
            r.ok.payload.to_bytes() for r in session(user).get(keys.world_description(W), timeout=2.0) if r.ok
        ]

    try:
        assert ask("monitor") == [answer]  # the server's answer, not the robot's
        for user in ("robot0", "robot1", "leader", "operator"):
            assert ask(user) == [], user
    finally:
        queryable.undeclare()
        impostor.undeclare()
