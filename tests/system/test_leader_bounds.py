"""A bounded leader through the real router (issue 10): a run with access control on, a leader
session with the run's own `leader.json5` credentials, and each way a push used to get past the
limits. Every one is refused (or would be clamped) and counted, and the load never feels a wrench
beyond `max_force` and `max_torque`, at any recorded tick."""

from __future__ import annotations

import json
import signal
import threading
import time

import numpy as np
import zenoh
from conftest import free_port, read_pids, wait_dead, wait_for

from launch.run.record import read_record, trajectory
from swarm import keys, messages, protocol, transport

W = "default"
MAX_FORCE, MAX_TORQUE = 40.0, 6.0  # lowered, so that a push at both limits is harmless to hold
HALF = 0.2931  # m: the two-robot plate's half-size along x and y
FLOOD = 300  # messages in one burst, far above the rate limit (100/s, bursts of 20)


class Watch:
    """A monitor's view of the world state (sim time, applied leader wrench)."""

    def __init__(self, out):
        self.session = transport.open_from_file(out / "zenoh" / "monitor.json5")
        self.states: list[messages.WorldState] = []
        self.lock = threading.Lock()
        self.sub = self.session.declare_subscriber(keys.world_state(W), self._on)

    def _on(self, sample):
        with self.lock:
            self.states.append(protocol.decode_world_state(sample.payload.to_bytes()))

    def t(self) -> float:
        with self.lock:
            return self.states[-1].t if self.states else -1.0

    def after(self, dt: float) -> None:
        """Wait until `dt` more seconds of sim time have passed (the rate limit runs in sim time)."""
        t0 = self.t()
        wait_for(lambda: self.t() >= t0 + dt, 30, f"{dt} s of sim time")

    def close(self):
        self.sub.undeclare()
        self.session.close()


def test_leader_bypasses_are_refused_and_counted_and_the_load_stays_within_limits(started, tmp_path):
    out = tmp_path / "bounded"
    p = started.swarm(
        "launch",
        "hold",
        "--robots",
        "2",
        "--port",
        str(free_port()),
        "--out",
        str(out),
        "--set",
        f"leader.max_force={MAX_FORCE}",
        "--set",
        f"leader.max_torque={MAX_TORQUE}",
        out=out,
    )
    wait_for(lambda: any(" running on " in ln for ln in p.lines) or p.poll() is not None, 60, "swarm launch")
    assert p.poll() is None, "".join(p.lines)
    assert "access control on" in "".join(p.lines)
    pids = read_pids(out)
    watch = Watch(out)
    leader = transport.open_from_file(out / "zenoh" / "leader.json5")
    try:
        pub = leader.declare_publisher(
            keys.leader_wrench(W), congestion_control=zenoh.CongestionControl.BLOCK
        )
        wait_for(lambda: pub.matching_status.matching, 20, "the server's leader subscription")
        wait_for(lambda: watch.t() > 0, 30, "the world to step")

        def paced(msg: bytes) -> None:  # well within the rate limit
            pub.put(msg)
            watch.after(0.03)

        # at both limits: |force| + |wobble| = 40 N, its moment 0.15 m × 40 N = 6 N·m; accepted
        paced(
            protocol.encode_leader(
                force=(25.0, 0, 0), wobble=(15.0, 0, 0), wobble_period=0.5, point=(0, 0.15, 0), duration=1.5
            )
        )
        bypasses = [
            protocol.encode_leader(wobble=(5000.0, 0, 0), duration=1.0),  # 0 N push + 5000 N wobble
            protocol.encode_leader(force=(30.0, 0, 0), wobble=(0, 0, 15.0)),  # 45 N with its wobble
            protocol.encode_leader(force=(0, 35.0, 0), point=(HALF - 0.01, 0, 0)),  # 10 N·m by the lever
            protocol.encode_leader(force=(0, 1.0, 0), point=(9.9, 0, 0)),  # nowhere on the load
            protocol.encode_leader(force=(1.0, 0, 0), start=1e6),  # far future
            protocol.encode_leader(force=(1.0, 0, 0), start=1e6),
        ]
        for msg in bypasses:
            paced(msg)
        soon = watch.t() + 30.0  # within max_lead_s, after the end of the test
        for _ in range(24):  # more than max_pending (16) scheduled pushes
            paced(protocol.encode_leader(force=(1.0, 0, 0), start=soon, duration=0.1))
        watch.after(0.3)  # the bucket refills to its burst
        t_flood = time.perf_counter()
        for _ in range(FLOOD):  # undecodable: whatever passes the rate limit counts as malformed
            pub.put(b"\xc1 flood")
        flood_s = time.perf_counter() - t_flood
        watch.after(0.5)
        wait_for(lambda: watch.t() > 2.5, 60, "the bounded push to end")
        with watch.lock:
            seen = np.array([s.leader_wrench for s in watch.states])
        pub.undeclare()
    finally:
        leader.close()
        watch.close()
    p.send_signal(signal.SIGINT)
    assert p.wait(60) == 0, "".join(p.lines)
    assert wait_dead(pids.values()) == []

    server = json.loads((out / "server.json").read_text())
    rejected = server["rejected_messages"]
    print(f"flood of {FLOOD} in {flood_s * 1e3:.1f} ms; rejected {rejected}")
    assert flood_s < 0.5
    assert rejected.get("range") == len(bypasses)
    assert rejected.get("pending") == 24 - 16
    assert rejected.get("rate", 0) + rejected.get("malformed", 0) == FLOOD  # every one counted
    assert rejected["rate"] >= FLOOD - 60  # the burst of 20, and 0.1 per ms of sim time the drain took
    assert set(rejected) == {"range", "pending", "rate", "malformed"}
    if "leader_errors_total" in server:  # the server keeps only the first few lines
        assert len(server["leader_errors"]) <= 10
        assert server["leader_errors_total"] == sum(rejected.values())
    if "leader_clamps" in server:
        assert server["leader_clamps"] == 0  # nothing that was accepted needed the guard

    recorded = trajectory(read_record(out))["leader_wrench"]
    for name, w in (("record", recorded), ("world state", seen)):
        force, moment = np.linalg.norm(w[:, :3], axis=1), np.linalg.norm(w[:, 3:], axis=1)
        print(f"{name}: {len(w)} samples, max |F| {force.max():.4f} N, max |M| {moment.max():.4f} N·m")
        assert force.max() <= MAX_FORCE * (1 + 1e-9) and moment.max() <= MAX_TORQUE * (1 + 1e-9), name
    # the accepted push reached both limits (sampled at 100 Hz near the wobble's crest)
    assert np.linalg.norm(recorded[:, :3], axis=1).max() > 0.99 * MAX_FORCE
    assert np.linalg.norm(recorded[:, 3:], axis=1).max() > 0.99 * MAX_TORQUE
