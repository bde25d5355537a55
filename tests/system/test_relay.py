"""The delaying relay as a process (`python -m launch.bench.relay`): it says where it listens, and
ends on SIGTERM and when its parent dies, its PID gone; and `swarm run --link-delay`: the agents
reach the server through it (access control on), the others directly. In lockstep the run is the
same as without it, only slower; in real time no command meets its 1 ms tick any more."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading

import numpy as np
from conftest import ROOT, alive, swarm, wait_dead

from launch.run.inprocess import run_inprocess
from launch.run.record import read_record, trajectory
from launch.scenarios.scenario import load_scenario

EPS_MS = 0.01  # the clocks' own rounding: a hold is never shorter than D − J
SLACK_MS = 3.0  # scheduling of a whole run's processes on a shared machine, for the p50's bound


def echo_once(server: socket.socket) -> None:
    conn, _ = server.accept()
    with conn:
        while data := conn.recv(65536):
            conn.sendall(data)


def test_the_process_says_where_it_listens_and_ends_on_sigterm_with_its_holds(tmp_path):
    target = socket.create_server(("127.0.0.1", 0))
    threading.Thread(target=echo_once, args=(target,), daemon=True).start()
    stats, to = tmp_path / "relay.json", f"127.0.0.1:{target.getsockname()[1]}"
    p = subprocess.Popen(
        [sys.executable, "-m", "launch.bench.relay", "--listen", "0", "--to", to, "--delay-ms", "1",
         "--jitter-ms", "0.5", "--seed", "3", "--stats", str(stats)],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, text=True,
    )  # fmt: skip
    try:
        first = p.stdout.readline().strip()  # its first line is its readiness
        assert first.startswith("relay: listening on 127.0.0.1:"), first
        assert first.endswith(f"→ {to}, delay 1 ± 0.5 ms"), first
        port = int(first.split("127.0.0.1:", 1)[1].split(" ", 1)[0])
        with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
            s.sendall(b"through a process")
            got = b""
            while len(got) < 17 and (data := s.recv(64)):
                got += data
            assert got == b"through a process"
        os.kill(p.pid, signal.SIGTERM)
        rest = p.communicate(timeout=20)[0].strip().splitlines()
        assert p.returncode == 0, rest
        assert len(rest) == 1 and rest[0].startswith("relay: stopped after 1 connection(s); up 1 chunks")
        assert wait_dead([p.pid]) == []
        held = json.loads(stats.read_text())
        assert held["chunks"] == 2 and held["hold_min_ms"] >= 0.5 - EPS_MS, held
    finally:
        if p.poll() is None:
            os.kill(p.pid, signal.SIGKILL)
            p.wait(5)
        target.close()


PARENT = """
import subprocess, sys, time
relay = subprocess.Popen([sys.executable, "-m", "launch.bench.relay", "--to", sys.argv[1], "--delay", "1"])
print(relay.pid, flush=True)
time.sleep(600)
"""


def test_the_process_ends_when_its_parent_dies():
    """Started by a parent that is then killed (no signal reaches the relay): it sees it has
    been re-parented, stops, logs its holds and exits."""
    target = socket.create_server(("127.0.0.1", 0))
    to = f"127.0.0.1:{target.getsockname()[1]}"
    parent = subprocess.Popen(
        [sys.executable, "-c", PARENT, to], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL, text=True,
    )  # fmt: skip
    relay_pid = None
    try:
        relay_pid = int(parent.stdout.readline())
        first = parent.stderr.readline()  # the relay's log goes to the parent's stderr: this pipe
        assert first.startswith("relay: listening on 127.0.0.1:"), first
        assert alive(relay_pid)
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait(10)
        assert wait_dead([relay_pid], 10) == []
        rest = parent.stderr.read().splitlines()  # to the end: the relay has closed it too
        assert rest[0] == f"relay: its parent (pid {parent.pid}) has exited; stopping", rest
        assert rest[1].startswith("relay: stopped after 0 connection(s)"), rest
    finally:
        for pid in (parent.pid, relay_pid):
            if pid is not None and alive(pid):
                os.kill(pid, signal.SIGKILL)
        parent.wait(5)
        target.close()


def test_a_run_through_a_delayed_link_passes_and_reports_the_holds(tmp_path):
    """The agents' Zenoh configs point at the relay, everyone else's at the server; a lockstep
    run through it ends at the same load pose as in-process, only later."""
    out = tmp_path / "run"
    args = ("run", "hold", "--robots", "1", "--duration", "1.5", "--link-delay", "1±0.5", "--quiet")
    r = swarm(*args, "--out", str(out))
    pids = json.loads((out / "pids.json").read_text())
    assert wait_dead(pids.values()) == []
    assert r.returncode == 0, r.stdout + r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["passed"] is True and set(pids) == {"server", "relay", "agent0"}
    link = summary["link"]["run"]
    assert link["delay_ms"] == 1.0 and link["jitter_ms"] == 0.5 and link["connections"] >= 1
    # a message each way per tick at least (TCP may carry two in one chunk): commands of about
    # 110 bytes up, sensors of about 420 down
    assert link["up"]["bytes"] >= 1500 * 80 and link["down"]["bytes"] >= 1500 * 300, link
    assert link["hold_min_ms"] >= 0.5 - EPS_MS, link
    assert 0.5 <= link["hold_p50_ms"] <= 1.5 + SLACK_MS, link
    assert "relay: stopped after" in (out / "logs" / "relay.log").read_text()
    assert "  link 1 ± 0.5 ms one way, " in r.stdout  # the holds, printed with the checks
    endpoints = {
        name: json.loads((out / "zenoh" / f"{name}.json5").read_text())["connect"]["endpoints"]
        for name in ("robot0", "leader", "monitor")
    }
    relay_port = (out / "logs" / "relay.log").read_text().split("127.0.0.1:", 1)[1].split(" ", 1)[0]
    assert endpoints["robot0"] == [f"tcp/127.0.0.1:{relay_port}"]
    assert endpoints["leader"] == endpoints["monitor"] != endpoints["robot0"]
    sim, _, _ = run_inprocess(load_scenario("hold", robots=1, duration=1.5), seed=0)
    pose = trajectory(read_record(out))["load_pose"][-1]
    assert np.abs(sim.world.load_pose() - pose).max() <= 1e-9


def test_in_real_time_through_1_ms_each_way_commands_two_ticks_old_and_more_are_applied(tmp_path):
    """Real time through 1 ± 0.5 ms one way: a round trip is at least 1 ms, one tick, so after
    the lockstep warm-up (0.1 s) no command can be applied a tick after its reading. The server
    applies the newest young enough (here up to 10 ticks, so a busy test machine does not stop
    the robot), counts each one's age, and the robot is held throughout (docs/latency.md)."""
    out = tmp_path / "rt"
    sets = ("server.mode=realtime", "server.max_command_age=10", "server.overrun_limit=1")
    args = ("run", "hold", "--robots", "1", "--duration", "1", *(a for k in sets for a in ("--set", k)))
    swarm(*args, "--link-delay", "1+-0.5", "--quiet", "--out", str(out))
    assert wait_dead(json.loads((out / "pids.json").read_text()).values()) == []
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is True and summary["failure"] is None, summary["failures"]
    assert summary["mode"] == "realtime" and summary["stopped_robots"]["run"] == []
    (ages,) = summary["command_ages"]["run"]
    # two ticks old or more: what a server that applied only the previous tick's answer dropped
    # (how many depends on how far this machine's ticks overran their millisecond)
    older = sum(ages[str(a)] for a in range(2, 11))
    assert older > 0, ages
    assert sum(ages.values()) == 1000  # every tick either applied a command or held
    print(f"real time through 1 ± 0.5 ms: command ages {ages}, overruns {summary['overruns']}")
    link = summary["link"]["run"]
    assert link["delay_ms"] == 1.0 and link["jitter_ms"] == 0.5 and link["hold_min_ms"] >= 0.5 - EPS_MS
