"""Faults on the distributed path (docs/safety.md): a killed agent mid-carry, a killed router or
server with the pieces started by hand, and a live fuzz of the command and leader keys."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, free_port, read_pids, swarm, wait_dead, wait_for

from launch.run.record import read_record, trajectory
from launch.scenarios.scenario import SCENARIO_DIR
from swarm import keys, protocol, transport


def carry_without_variants(tmp_path: Path) -> Path:
    """The carry scenario's decoupled team alone (its report-only variants cut)."""
    text = (SCENARIO_DIR / "carry.toml").read_text()
    path = tmp_path / "carry_team.toml"
    path.write_text(text.split("[[variants]]")[0])
    return path


@pytest.mark.slow  # 13 s; the real-time kill is in the default run
def test_an_agent_killed_mid_carry_in_lockstep_is_stopped_and_the_load_does_not_fall(started, tmp_path):
    out = tmp_path / "lockstep"
    p = started.swarm(
        "run", str(carry_without_variants(tmp_path)), "--robots", "2", "--duration", "4", "--out", str(out),
        out=out,
    )  # fmt: skip
    wait_for(lambda: any(" ready (" in ln for ln in p.lines) or p.poll() is not None, 120, "the run")
    pids = read_pids(out)
    time.sleep(1.0)  # into the carry
    log = out / "logs" / "server.log"
    assert "stopped at" not in log.read_text()  # nothing stopped before the kill
    t_kill = time.monotonic()
    os.kill(pids["agent1"], signal.SIGKILL)
    wait_for(lambda: "robot 1 stopped" in log.read_text(), 30, "the watchdog to stop robot 1")
    to_stop = time.monotonic() - t_kill
    assert p.wait(180) == 1, "".join(p.lines)  # the run ends, and fails: the stop was not expected
    summary = json.loads((out / "summary.json").read_text())
    stops = summary["stopped_robots"]["run"]
    assert [s["robot"] for s in stops] == [1] and stops[0]["reason"] == "no answer for 2 s"
    assert 1.9 < to_stop < 6.0  # watchdog_s of wall time (plus polling)
    assert summary["agents_lost"]["run"] == [1]
    assert summary["sim_time_s"] == pytest.approx(4.0)  # the world ran to its end
    assert summary["metrics"]["height_change_max_m"] < 0.05  # the load did not fall
    check = next(c for c in summary["checks"] if c["name"] == "stopped_robots")
    assert check["value"] == 1 and not check["passed"]
    print(f"lockstep: robot 1 stopped {to_stop:.2f} s after the kill at t={stops[0]['t']:.3f} s; "
          f"height change {summary['metrics']['height_change_max_m'] * 1e3:.2f} mm")  # fmt: skip
    assert wait_dead(pids.values()) == []


def test_an_agent_killed_mid_carry_in_real_time_ends_safe_and_reported(started, tmp_path):
    """Real time with the defaults, one robot on embedded peers (the fastest path). Whether this
    machine holds real time is not the test's business: either the kill is caught by the
    watchdog (20 ticks without a command, as FCI), or the run ends because real time was not
    held. Either way the robot ends braked or the world stops stepping, the load does not fall,
    and the summary says what happened."""
    out = tmp_path / "realtime"
    p = started.swarm(
        "run", str(carry_without_variants(tmp_path)), "--robots", "1", "--duration", "4", "--out", str(out),
        "--no-acl", "--set", "server.mode=realtime", out=out,
    )  # fmt: skip
    wait_for(lambda: any(" ready (" in ln for ln in p.lines) or p.poll() is not None, 120, "the run")
    pids = read_pids(out)
    time.sleep(1.0)  # into the carry
    if p.poll() is None:
        os.kill(pids["agent0"], signal.SIGKILL)
    assert p.wait(180) == 1, "".join(p.lines)
    summary = json.loads((out / "summary.json").read_text())
    stops = summary["stopped_robots"]["run"]
    watchdog = [s for s in stops if s["reason"] == "20 consecutive ticks without a command"]
    not_held = [f for f in summary["failures"] if f.startswith("real time not held")]
    assert watchdog or not_held, summary
    assert summary["metrics"]["height_change_max_m"] < 0.05  # the load did not fall
    what = f"watchdog stop at t={watchdog[0]['t']:.3f} s" if watchdog else not_held[0]
    print(f"realtime: {what}; "
          f"overruns {summary['overruns']}, missed {summary['missed_commands']}, "
          f"height change {summary['metrics']['height_change_max_m'] * 1e3:.2f} mm")  # fmt: skip
    assert wait_dead(pids.values()) == []


def by_hand(started, tmp_path: Path, router: bool = False):
    """A server and two agents started by hand, as README "More than one machine" says; with
    `router`, a separate router between them (the server then connects as a client)."""
    out, port = tmp_path / "hand", free_port()
    r = subprocess.run(
        [sys.executable, "-m", "launch.hosts", "prepare", "--scenario", "hold", "--robots", "2",
         "--host", "127.0.0.1", "--listen-host", "127.0.0.1", "--port", str(port), "--out", str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    z = out / "zenoh"
    proc = None
    if router:
        proc = started.swarm("router", "--config", str(z / "router.json5"))
        wait_for(lambda: any("swarm-router: up" in ln for ln in proc.lines), 60, "the router")
    own = "server" if router else "router"  # a client of the router, or the router itself
    server = started.swarm("server", "--config", str(out / "config.json"), "--zenoh-config",
                           str(z / f"{own}.json5"), "--out", str(out))  # fmt: skip
    agents = [
        started.swarm(
            "agent",
            "--id",
            str(i),
            "--config",
            str(out / "agents" / f"agent{i}.json"),
            "--zenoh-config",
            str(z / f"robot{i}.json5"),
        )  # fmt: skip
        for i in range(2)
    ]
    wait_for(lambda: any("ready, 2 agents" in ln for ln in server.lines), 120, "the server to step")
    time.sleep(0.5)
    return out, proc, server, agents


def ended_within(procs, seconds: float) -> float:
    t0 = time.monotonic()
    for p in procs:
        p.wait(max(seconds - (time.monotonic() - t0), 0.01))
    return time.monotonic() - t0


def test_a_killed_router_ends_every_process_within_5_s(started, tmp_path):
    out, router, server, agents = by_hand(started, tmp_path, router=True)
    router.kill()
    took = ended_within([server, *agents], 5.0)
    assert server.returncode == 1 and any("the router is gone" in ln for ln in server.lines)
    gone = ("no sensor message for 2 s", "the server no longer listens for this robot")
    for a in agents:  # whichever it noticed first: the silence, or the subscription gone
        assert a.returncode == 1 and any(g in ln for ln in a.lines for g in gone), a.lines
        assert not any("Traceback" in ln for ln in a.lines)
    assert json.loads((out / "server.json").read_text())["failure"] == "the router is gone"
    print(f"router killed: every process ended within {took:.2f} s")


@pytest.mark.parametrize("router", [pytest.param(False, marks=pytest.mark.slow), True])
def test_a_killed_server_ends_every_process_within_5_s(started, tmp_path, router):
    out, proc, server, agents = by_hand(started, tmp_path, router)
    server.kill()
    took = ended_within([*([proc] if router else []), *agents], 5.0)
    for a in agents:
        assert a.returncode == 1 and any("the server is gone" in ln for ln in a.lines)
    if router:
        assert proc.returncode == 0 and any("every client has left" in ln for ln in proc.lines)
    print(f"server killed: every process ended within {took:.2f} s")


def fuzz_messages(rng: np.random.Generator, n: int) -> list[tuple[str, bytes]]:
    """Malformed and wrong-tick messages for robot 0's command key and the leader key."""
    good = protocol.encode_command(0, np.zeros(7))
    out = []
    for k in range(n):
        kind = k % 5
        if kind == 0:
            payload = rng.bytes(int(rng.integers(0, 64)))
        elif kind == 1:
            payload = protocol.encode_command(int(rng.integers(10**6, 10**9)), np.zeros(7))  # a future tick
        elif kind == 2:
            payload = good[: int(rng.integers(1, len(good)))]  # truncated
        elif kind == 3:
            payload = protocol.encode_command(0, np.full(7, np.nan))
        else:
            payload = rng.bytes(int(rng.integers(1, 40)))
        key = keys.cmd("default", 0) if k % 2 == 0 else keys.leader_wrench("default")
        out.append((key, payload))
    return out


@pytest.mark.slow  # 16 s of fuzzing a live server; test_processes counts bad messages by default
def test_a_live_fuzz_changes_nothing_and_every_rejection_is_counted(started, tmp_path):
    """10,000 malformed and wrong-tick messages on the command and leader keys during a lockstep
    run without access control: the final load pose equals a clean run's to 1e-9."""
    args = ["run", "hold", "--robots", "2", "--duration", "3", "--no-acl", "--seed", "3"]
    clean = tmp_path / "clean"
    r = swarm(*args, "--out", str(clean))
    assert r.returncode == 0, r.stdout + r.stderr
    fuzzed = tmp_path / "fuzzed"
    p = started.swarm(*args, "--out", str(fuzzed), out=fuzzed)
    log = fuzzed / "logs" / "server.log"
    wait_for(lambda: log.is_file() and "ready, 2 agents" in log.read_text(), 120, "the fuzzed run")
    endpoint = log.read_text().split("listening on ")[1].split()[0]
    messages = fuzz_messages(np.random.default_rng(0), 10_000)
    with transport.open_session(connect=[endpoint]) as session:
        # blocking publishers: a default one drops messages when its queue is full
        pubs = {k: transport.fast_publisher(session, k) for k in {m[0] for m in messages}}
        for key, payload in messages:
            pubs[key].put(payload)
        time.sleep(0.5)
    assert p.wait(180) == 0, "".join(p.lines)
    a, b = (trajectory(read_record(d)) for d in (clean, fuzzed))
    np.testing.assert_allclose(b["load_pose"][-1], a["load_pose"][-1], rtol=0, atol=1e-9)
    server = json.loads((fuzzed / "server.json").read_text())
    rejected = server["rejected_messages"]
    assert sum(rejected.values()) == len(messages), rejected
    assert rejected["foreign_source"] == len(messages) // 2  # every command: not robot 0's agent
    assert server["stopped_robots"] == []
    print(f"live fuzz: {len(messages)} messages, rejected by reason {rejected}")
