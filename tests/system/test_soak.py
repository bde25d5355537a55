"""Soak (issue 11): `swarm launch hold --robots 4` kept running for a stretch of wall time under
random bounded leader pushes, then stopped with Ctrl-C; memory stays flat and the run's files are
whole.

One code path, `soak(duration_s, warmup_s)`, three lengths: 600 s of wall time with a 60 s
warm-up and 60 s with a 15 s warm-up (both marked `slow`), and 30 s with a 10 s warm-up (the
default run, about 40 s in all: five samples from the warm-up on, which keeps the default test run
under its 10 minutes). Wall time
counts from the launcher's "N robots running on" line (every agent has answered, the world steps).

- Leader: a plan drawn up front from a seeded RNG (`SEED`), so the same messages go out in the
  same order every run (their arrival in sim time follows the machine's speed): every 1–3 s of
  wall time either a push (70 %: a uniformly random direction, |F| ≤ 20 N, and independently
  |T| ≤ 2 N·m, duration 0.3–1.5 s, ramp 0.05–0.2 s and never below `leader.min_ramp`, at the load's
  centre, in the world or the load frame) or a release (30 %, same ramp range), each built with
  `launch.clients.leader.push_message` / `release_message` against the scenario's own limits and
  put with the run's `leader.json5` credentials. That is at most one message a second, far
  inside every server limit (200 N, 50 N·m, 100 messages/s, 16 pending), so every one must be
  accepted: each appears as a `leader` event in the record and the server counts no leader error.
- Memory: VmRSS of /proc/PID/status of every process (the launcher, the server,
  each agent; PIDs from pids.json) every `SAMPLE_EVERY_S` = 5 s from 0 to the duration, the last
  sample at the duration itself. The rule, per process:

      max(RSS(t) for warmup ≤ t ≤ duration) ≤ 1.10 × RSS(warmup)

  i.e. no sample after the warm-up, the last included, may exceed the warm-up value by more than
  10 % (stricter than comparing the last sample alone: a transient peak fails it too). RSS at 0 s
  is recorded and printed, not checked: the first seconds hold one-off growth (the server's record
  writer reaching its steady chunk buffers, the first pushes' code paths; measured: the server
  +1 MB in the first 5 s, then flat to 0.1 MB over 2 min). The warm-up is 60 s for the 10-minute
  run (the issue's "after the first minute"); 15 s for the 60-s run: three samples past the point
  where the curve flattens and after the first several pushes and releases (the first comes after
  1–3 s), leaving three quarters of the run to show growth.
- After the clean stop (SIGINT to the launcher, which must exit 0 with every PID gone):
  server.json has no failure, no non-finite state, no physics warnings, no stopped robot
  (`stopped_robots` empty) and no missed command; the record is complete (it ends with its
  footer) and readable, every array of its trajectory finite and no robot's `stopped` flag set;
  its /load count is within 1 % of sim_time × 100 + 1 (ground truth at 100 Hz from t = 0) and
  every /robot/{i}/state has exactly the /load count; the load is held (within 1 cm of where it
  started, at every recorded sample).

It prints (`pytest -s`) each process's RSS at 0 s, at the warm-up and at the end, the largest
after the warm-up, growth in % and a least-squares slope (MB/min) over the samples after the
warm-up, and every process's RSS at each multiple of the warm-up; then the sim time reached,
the RTF, pushes and releases sent and accepted, and the record's size, in all and per simulated
minute. Every sample goes to RUN_DIR/rss.json.

Cleanup always happens: SIGINT to the launcher and a wait for it, then SIGKILL by PID of anything
in pids.json still alive (the `started` fixture kills the launcher by PID as a last resort).
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
import zenoh
from conftest import alive, free_port, read_pids, wait_dead, wait_for

from launch.clients.leader import push_message, release_message
from launch.run.record import read_record, trajectory
from launch.scenarios.scenario import load_scenario
from swarm import keys, transport
from swarm import record_format as fmt
from swarm.config import LeaderLimits

ROBOTS = 4
SEED = 11  # the leader plan's RNG (issue 11)
SAMPLE_EVERY_S = 5.0  # s of wall time between RSS samples
RSS_GROWTH = 0.10  # the largest RSS after the warm-up may exceed the warm-up value by this fraction
MAX_FORCE, MAX_TORQUE = 20.0, 2.0  # N, N·m: 1/10 and 1/25 of the server's limits
DURATION_S, RAMP_S, GAP_S = (0.3, 1.5), (0.05, 0.2), (1.0, 3.0)  # s
RELEASE_SHARE = 0.3  # of the leader's messages
STATE_HZ = 100.0  # the record's ground truth rate (server.state_rate_hz)
HELD_M = 0.01  # m: the load stays this close to where it started


@dataclass(frozen=True)
class Action:
    at_s: float  # s of wall time after the world runs
    kind: str  # "push" or "release"
    payload: bytes


def leader_plan(duration_s: float, limits: LeaderLimits, seed: int = SEED) -> list[Action]:
    """Every leader message of a run of `duration_s` s, reproducible from `seed`; none in the last
    second, so that each has arrived before the stop."""
    rng = np.random.default_rng(seed)
    ramp_lo = max(RAMP_S[0], limits.min_ramp)
    ramp_hi = max(RAMP_S[1], ramp_lo)

    def direction() -> list[float]:
        v = rng.normal(size=3)
        return (v / np.linalg.norm(v)).tolist()

    plan, t = [], 0.0
    while (t := t + rng.uniform(*GAP_S)) <= duration_s - 1.0:
        ramp = float(rng.uniform(ramp_lo, ramp_hi))
        if rng.uniform() < RELEASE_SHARE:
            plan.append(Action(t, "release", release_message(ramp)))
            continue
        f = rng.uniform(0, MAX_FORCE)
        force = [f * c for c in direction()]
        tq = rng.uniform(0, MAX_TORQUE)
        torque = [tq * c for c in direction()]
        frame = "world" if rng.uniform() < 0.5 else "load"
        duration = float(rng.uniform(*DURATION_S))
        msg = push_message(force, torque, (0.0, 0.0, 0.0), frame, duration, ramp, limits)
        plan.append(Action(t, "push", msg))
    return plan


def rss_kb(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise AssertionError(f"pid {pid} has no VmRSS (a zombie?)")


@dataclass
class Memory:
    """RSS samples (kB) of each named process at each nominal time (s of wall time)."""

    pids: dict[str, int]
    times: list[float] = field(default_factory=list)
    kb: dict[str, list[int]] = field(default_factory=dict)

    def sample(self, t: float) -> None:
        values = {}
        for name, pid in self.pids.items():
            try:
                values[name] = rss_kb(pid)
            except FileNotFoundError:
                raise AssertionError(f"{name} (pid {pid}) is gone at {t:.0f} s of the soak") from None
        self.times.append(t)
        for name, v in values.items():
            self.kb.setdefault(name, []).append(v)

    def at(self, name: str, t: float) -> int:
        return self.kb[name][self.times.index(t)]

    def after(self, name: str, t: float) -> np.ndarray:
        """(times, kB) of the samples at or after `t`."""
        times = np.array(self.times)
        keep = times >= t
        return np.stack([times[keep], np.array(self.kb[name])[keep]])


def stop_launch(p: subprocess.Popen, pids: dict[str, int], timeout: float = 90.0) -> int | None:
    """Ctrl-C the launcher and wait for it; then SIGKILL, by PID, whatever of pids.json (and the
    launcher) is still alive. Returns the launcher's exit code (None if it had to be killed)."""
    if p.poll() is None:
        p.send_signal(signal.SIGINT)
    try:
        code: int | None = p.wait(timeout)
    except subprocess.TimeoutExpired:
        code = None
    for pid in wait_dead(pids.values()) + ([p.pid] if code is None else []):
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    if code is None:
        p.wait(10)
    return code


def soak(started, out: Path, duration_s: float, warmup_s: float) -> None:
    t_test = time.monotonic()
    assert warmup_s % SAMPLE_EVERY_S == 0 and duration_s % SAMPLE_EVERY_S == 0
    scn = load_scenario("hold", robots=ROBOTS)
    world, limits = scn.config.scenario.world, scn.config.leader
    plan = leader_plan(duration_s, limits)
    p = started.swarm(
        "launch", "hold", "--robots", str(ROBOTS), "--port", str(free_port()), "--out", str(out), out=out
    )
    pids: dict[str, int] = {}
    sent = {"push": 0, "release": 0}
    try:
        wait_for(
            lambda: any(" running on " in ln for ln in p.lines) or p.poll() is not None,
            120,
            "swarm launch to come up",
        )
        assert p.poll() is None, "".join(p.lines)
        pids = read_pids(out)
        assert set(pids) == {"server"} | {f"agent{i}" for i in range(ROBOTS)}
        memory = Memory({"launcher": p.pid} | pids)
        leader = transport.open_from_file(out / "zenoh" / "leader.json5")
        try:
            pub = leader.declare_publisher(
                keys.leader_wrench(world), congestion_control=zenoh.CongestionControl.BLOCK
            )
            wait_for(lambda: transport.matched(pub), 30, "the server's leader subscription")
            t0 = time.monotonic()
            sample_times = list(np.arange(0.0, duration_s + SAMPLE_EVERY_S / 2, SAMPLE_EVERY_S))
            todo = list(plan)
            while sample_times:
                now = time.monotonic() - t0
                if sample_times[0] <= now:
                    memory.sample(float(sample_times.pop(0)))
                while todo and todo[0].at_s <= now:
                    action = todo.pop(0)
                    pub.put(action.payload)
                    sent[action.kind] += 1
                assert p.poll() is None, f"the launcher exited at {now:.0f} s: {''.join(p.lines[-5:])}"
                dead = [name for name, pid in pids.items() if not alive(pid)]
                assert not dead, f"{dead} died at {now:.0f} s of the soak"
                upcoming = sample_times[:1] + [a.at_s for a in todo[:1]]
                if upcoming:
                    time.sleep(min(0.05, max(0.0, min(upcoming) - (time.monotonic() - t0))))
            assert not todo, f"{len(todo)} leader messages were never sent"
            pub.undeclare()
        finally:
            leader.close()
    finally:
        code = stop_launch(p, pids)
    t_stopped = time.monotonic()
    lines = "".join(p.lines)
    assert code == 0, lines[-2000:]
    assert wait_dead(pids.values()) == []
    assert "Traceback" not in lines and "exited with code" not in lines, lines[-2000:]

    server = json.loads((out / "server.json").read_text())
    sim_time = server["sim_time_s"]
    rec = read_record(out)
    traj = trajectory(rec)
    t_read = time.monotonic()
    accepted = {"push": 0, "release": 0}
    for e in rec.messages.get(fmt.EVENTS, []):
        if e["kind"] == fmt.LEADER_PUSH:
            accepted[e["data"]["action"]] += 1
    size = (out / fmt.RECORD_FILE).stat().st_size
    loads = rec.counts.get(fmt.LOAD, 0)
    expected = sim_time * STATE_HZ + 1
    drift = np.linalg.norm(traj["load_pose"][:, :3] - traj["load_pose"][0, :3], axis=1).max()

    # --- the report ---
    rows = []
    for name in memory.pids:
        t_after, kb_after = memory.after(name, warmup_s)
        warm = memory.at(name, warmup_s)
        slope = np.polyfit(t_after / 60, kb_after / 1024, 1)[0] if len(t_after) > 1 else 0.0
        rows.append((name, memory.at(name, 0.0), warm, memory.kb[name][-1], int(kb_after.max()), slope))
    print(
        f"\nsoak: hold, {ROBOTS} robots, {duration_s:g} s of wall time, warm-up {warmup_s:g} s, "
        f"leader seed {SEED}, {len(memory.times)} RSS samples every {SAMPLE_EVERY_S:g} s"
    )
    print(
        f"{'process':<9} {'pid':>7} {'RSS 0 s':>9} {f'at {warmup_s:g} s':>9} {'at end':>9} "
        f"{'max after':>9} {'end/warm':>9} {'max/warm':>9} {'MB/min':>8}"
    )
    for name, r0, rw, rend, rmax, slope in rows:
        print(
            f"{name:<9} {memory.pids[name]:>7} {r0 / 1024:>6.1f} MB {rw / 1024:>6.1f} MB "
            f"{rend / 1024:>6.1f} MB {rmax / 1024:>6.1f} MB {100 * (rend / rw - 1):>+8.2f}% "
            f"{100 * (rmax / rw - 1):>+8.2f}% {slope:>+8.3f}"
        )
    marks = [t for t in memory.times if t % warmup_s == 0]
    head = f"RSS (MB) every {warmup_s:g} s:"
    print(head + "".join(f"{t:>7.0f}" for t in marks) + " s")
    for name in memory.pids:
        print(f"{name:<{len(head)}}" + "".join(f"{memory.at(name, t) / 1024:>7.1f}" for t in marks))
    (out / "rss.json").write_text(json.dumps({"t": memory.times, "pids": memory.pids, "kb": memory.kb}))
    print(
        f"sim time {sim_time:.2f} s in {server['wall_time_s']:.1f} s of the server's wall time: "
        f"RTF {server['rtf']:.3f}; ticks {server['ticks']}, missed {server['missed_commands']}, "
        f"late {server['late_commands']}, clamped {server['clamped_commands']}"
    )
    print(
        f"leader: pushes sent {sent['push']}, accepted {accepted['push']}; releases sent "
        f"{sent['release']}, accepted {accepted['release']}; leader errors "
        f"{server['leader_errors_total']}, rejected messages {server['rejected_messages']}"
    )
    per_min = size / 1e6 / (sim_time / 60) if sim_time > 0 else math.nan
    print(
        f"record: {size / 1e6:.2f} MB, {per_min:.2f} MB per simulated minute; /load {loads} "
        f"(sim_time × 100 + 1 = {expected:.1f}), complete {rec.complete}; load drift max "
        f"{drift * 1e3:.2f} mm"
    )
    print(
        f"wall: {t_stopped - t_test:.1f} s to the stop, record read in {t_read - t_stopped:.1f} s, "
        f"{time.monotonic() - t_test:.1f} s in all"
    )

    # --- the checks ---
    for name, _, rw, _, rmax, _ in rows:
        assert rmax <= (1 + RSS_GROWTH) * rw, (
            f"{name}: RSS {rmax / 1024:.1f} MB after the warm-up, "
            f"more than {100 * RSS_GROWTH:g} % above {rw / 1024:.1f} MB at {warmup_s:g} s"
        )
    assert server["failure"] is None
    assert server["nonfinite_state"] is False and server["physics_warnings"] == {}
    assert server["stopped_robots"] == []
    assert server["missed_commands"] == 0
    assert server["leader_errors_total"] == 0
    assert accepted == sent and sent["push"] > 0 and sent["release"] > 0
    assert sim_time > 0
    assert rec.complete
    for key, a in traj.items():
        assert np.isfinite(a).all(), f"non-finite values in the trajectory's {key}"
    assert not traj["stopped"].any()
    assert abs(loads - expected) <= 0.01 * expected, (loads, expected)
    for i in range(ROBOTS):
        assert rec.counts.get(fmt.robot_state(i)) == loads, (i, rec.counts)
    assert len(traj["t"]) == loads
    assert drift <= HELD_M


@pytest.mark.parametrize(
    "duration_s, warmup_s",
    [
        pytest.param(30.0, 10.0, id="30s", marks=pytest.mark.slow),
        pytest.param(60.0, 15.0, id="60s", marks=pytest.mark.slow),
        pytest.param(600.0, 60.0, id="10min", marks=pytest.mark.slow),
    ],
)
def test_soak_hold_under_random_pushes_stays_flat_and_stops_cleanly(started, tmp_path, duration_s, warmup_s):
    soak(started, tmp_path / "soak", duration_s, warmup_s)
