"""The distributed path: real server and agent processes over real Zenoh sessions on loopback."""

from __future__ import annotations

import json
import os
import signal
import threading

import numpy as np
import pytest
from conftest import free_port, read_pids, swarm, wait_dead, wait_for

from launch.inprocess import run_inprocess
from launch.scenario import load_scenario
from swarm import keys, protocol, transport

SUMMARY_KEYS = {
    "scenario",
    "robots",
    "mode",
    "seed",
    "sim_time_s",
    "wall_time_s",
    "rtf",
    "ticks",
    "missed_commands",
    "clamped_commands",
    "rejected_messages",
    "metrics",
    "checks",
    "passed",
}


def run_hold(tmp_path, n, seed=1, duration=1.5, name="run"):
    out = tmp_path / name
    r = swarm(
        "run", "hold", "--robots", str(n), "--duration", str(duration), "--seed", str(seed), "--out", str(out)
    )
    assert r.returncode == 0, r.stdout + r.stderr
    summary = json.loads((out / "summary.json").read_text())
    with np.load(out / "trajectory.npz") as f:
        traj = {k: f[k] for k in f.files}
    pids = json.loads((out / "pids.json").read_text())
    return summary, traj, pids


@pytest.mark.parametrize("n", [1, 4])
def test_run_hold_over_zenoh(tmp_path, n):
    summary, traj, pids = run_hold(tmp_path, n)
    assert SUMMARY_KEYS <= set(summary)
    assert summary["robots"] == n and summary["passed"] is True
    assert summary["ticks"] == 1500 and summary["missed_commands"] == 0
    assert abs(summary["sim_time_s"] - 1.5) < 1e-6 and summary["rtf"] > 0
    assert summary["metrics"]["load_drift_m"] <= 0.005
    assert {c["name"] for c in summary["checks"]} >= {"load_drift_m", "finite", "missed_commands"}
    agents = summary["runs"][0]["agents"]
    assert len(agents) == n and all(a["ticks"] >= 1500 for a in agents)
    # the scripted push moved the load while it was held
    assert summary["metrics"]["push_peak_m"] > 0.3e-3
    assert set(pids) == {"router", "server"} | {f"agent{i}" for i in range(n)}
    assert summary["access_control"] is True
    assert wait_dead(pids.values()) == []


def test_lockstep_is_deterministic_and_matches_in_process(tmp_path):
    a = run_hold(tmp_path, 4, seed=7, duration=1.0, name="a")[1]["load_pose"][-1]
    b = run_hold(tmp_path, 4, seed=7, duration=1.0, name="b")[1]["load_pose"][-1]
    assert np.abs(a - b).max() <= 1e-9
    sim, _, _ = run_inprocess(load_scenario("hold", robots=4, duration=1.0), seed=7)
    assert np.abs(sim.world.load_pose() - a).max() <= 1e-9


class WorldWatch:
    """A monitor's view of the ground truth (monitors may read the world state; agents may not)."""

    def __init__(self, out):
        self.session = transport.open_from_file(out / "zenoh" / "monitor.json5")
        self.states = []
        self.lock = threading.Lock()
        self.sub = self.session.declare_subscriber(keys.world_state("default"), self._on)

    def _on(self, sample):
        with self.lock:
            self.states.append(protocol.decode_world_state(sample.payload.to_bytes()))

    def latest(self):
        with self.lock:
            return self.states[-1] if self.states else None

    def close(self):
        self.sub.undeclare()
        self.session.close()


def start_launch(started, tmp_path, n=2, *extra):
    port = free_port()
    out = tmp_path / "live"
    p = started.swarm("launch", "--robots", str(n), "--port", str(port), "--out", str(out), *extra, out=out)
    wait_for(
        lambda: any("robots running" in ln for ln in p.lines) or p.poll() is not None,
        120,
        "swarm launch to come up",
    )
    assert p.poll() is None, "".join(p.lines)
    return p, out, f"tcp/127.0.0.1:{port}", read_pids(out)


def cmdline(pid: int) -> list[str]:
    with open(f"/proc/{pid}/cmdline", "rb") as f:
        return [a.decode() for a in f.read().split(b"\0") if a]


def test_launch_leader_push_then_ctrl_c_leaves_no_process(started, tmp_path):
    p, out, ep, pids = start_launch(started, tmp_path)
    # each side runs as its own module: the server, the agents, the router through the CLI
    server = cmdline(pids["server"])
    assert server[1:4] == ["-m", "physics_server", "--config"], server
    for i in range(2):
        agent = cmdline(pids[f"agent{i}"])
        assert agent[1:5] == ["-m", "agents", "--id", str(i)], agent
    router = cmdline(pids["router"])
    assert router[1:5] == ["-m", "launch.cli", "router", "--config"], router
    watch = WorldWatch(out)
    try:
        s0 = wait_for(watch.latest, 30, "world state")
        leader = str(out / "zenoh" / "leader.json5")
        r = swarm("leader", "push", "--force", "30", "0", "0", "--duration", "0.4", "--zenoh-config", leader)
        assert r.returncode == 0, r.stderr
        moved = wait_for(
            lambda: (s := watch.latest()) and abs(s.leader_wrench[0] - 30) < 1e-6 and s,
            60,
            "the push to be applied",
        )
        wait_for(
            lambda: watch.latest().load_pose[0] - s0.load_pose[0] > 2e-3, 60, "the load to move along +x"
        )
        assert moved.t > s0.t
        r = swarm("leader", "release", "--zenoh-config", leader)
        assert r.returncode == 0, r.stderr
        wait_for(lambda: np.allclose(watch.latest().leader_wrench, 0), 60, "the release")
        with watch.lock:
            times = np.array([s.t for s in watch.states])
        assert np.allclose(np.diff(times), 0.01, atol=1e-9)  # ground truth at 100 Hz of sim time
    finally:
        watch.close()
    p.send_signal(signal.SIGINT)
    assert p.wait(60) == 0, "".join(p.lines)
    status = "".join(p.lines)
    assert "robots 2/2" in status and "rtf" in status and "leader F=" in status
    assert wait_dead(pids.values()) == []
    server = json.loads((out / "server.json").read_text())
    assert server["ticks"] > 0


def test_crashed_agent_stops_the_launch(started, tmp_path):
    p, out, ep, pids = start_launch(started, tmp_path)
    os.kill(pids["agent1"], signal.SIGKILL)
    assert p.wait(60) == 1
    errors = [ln for ln in p.lines if "error" in ln]
    assert len(errors) == 1 and "agent1" in errors[0], "".join(p.lines)
    assert "Traceback" not in "".join(p.lines)
    assert wait_dead(pids.values()) == []


def test_server_counts_bad_messages_and_carries_on(started, tmp_path):
    p, out, ep, pids = start_launch(started, tmp_path)
    watch = WorldWatch(out)
    try:
        wait_for(watch.latest, 30, "world state")
        good = protocol.encode_command(0, np.zeros(7))
        bad_cmds = [
            b"\xc1garbage",
            protocol.encode_command(0, np.full(7, np.nan)),
            good.replace(b"\xa1v\x01", b"\xa1v\x09"),
        ]
        for payload in bad_cmds:
            watch.session.put(keys.cmd("default", 0), payload)
        watch.session.put(keys.leader_wrench("default"), b"not msgpack \xc1")
        watch.session.put(
            keys.leader_wrench("default"), protocol.encode_leader(force=[5000.0, 0, 0], duration=1.0)
        )
        t_before = watch.latest().t
        wait_for(lambda: watch.latest().t > t_before + 0.5, 60, "the world to keep stepping")
        assert np.allclose(watch.latest().leader_wrench, 0)  # the over-limit push was refused
    finally:
        watch.close()
    p.send_signal(signal.SIGINT)
    assert p.wait(60) == 0
    rejected = json.loads((out / "server.json").read_text())["rejected_messages"]
    assert rejected.get("malformed", 0) == 2
    assert rejected.get("nonfinite", 0) == 1
    assert rejected.get("version", 0) == 1
    assert rejected.get("range", 0) == 1
    assert wait_dead(pids.values()) == []


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupted_run_stops_everything_and_keeps_the_data(started, tmp_path, sig):
    out = tmp_path / "interrupted"
    p = started.swarm("run", "fig2", "--out", str(out), out=out)
    wait_for(
        lambda: any("agents ready" in ln for ln in p.lines) or p.poll() is not None, 120, "the run to start"
    )
    pids = read_pids(out)
    p.send_signal(sig)
    assert p.wait(60) == 130
    assert "swarm: interrupted" in "".join(p.lines) and "Traceback" not in "".join(p.lines)
    assert wait_dead(pids.values()) == []
    server = json.loads((out / "server.json").read_text())
    assert 0 < server["ticks"] < 14000
    with np.load(out / "trajectory.npz") as f:
        assert len(f["t"]) >= server["ticks"] // 10


def test_realtime_mode_paces_at_wall_clock_and_counts_misses(tmp_path):
    out = tmp_path / "rt"
    r = swarm(
        "run",
        "hold",
        "--robots",
        "1",
        "--duration",
        "1.5",
        "--set",
        "server.mode=realtime",
        "--out",
        str(out),
    )
    summary = json.loads((out / "summary.json").read_text())
    assert summary["mode"] == "realtime"
    assert 0.97 <= summary["rtf"] <= 1.01
    missed = next(c for c in summary["checks"] if c["name"] == "missed_commands")
    assert missed["value"] == summary["missed_commands"] >= 0
    assert r.returncode == (0 if summary["passed"] else 1)


def test_a_stalled_agent_is_counted_and_its_last_torque_reused(started, tmp_path):
    """A frozen agent process (SIGSTOP): the server times out each tick, counts the missed
    command, reuses the last torque, and the world keeps stepping and holding the load."""
    p, out, ep, pids = start_launch(started, tmp_path, 2, "--set", "server.command_timeout_s=0.002")
    watch = WorldWatch(out)
    try:
        s0 = wait_for(watch.latest, 30, "world state")
        os.kill(pids["agent1"], signal.SIGSTOP)
        t_stop = watch.latest().t
        wait_for(lambda: watch.latest().t > t_stop + 0.3, 60, "the world to step without agent1")
        os.kill(pids["agent1"], signal.SIGCONT)
        t_cont = watch.latest().t
        wait_for(lambda: watch.latest().t > t_cont + 0.5, 60, "the world to go on")
        drop = s0.load_pose[2] - watch.latest().load_pose[2]
        assert abs(drop) < 0.01  # the stalled robot's last torque kept holding its share
    finally:
        watch.close()
    p.send_signal(signal.SIGINT)
    assert p.wait(60) == 0
    server = json.loads((out / "server.json").read_text())
    assert server["missed_commands"] >= 250
    assert wait_dead(pids.values()) == []


def test_no_acl_runs_embedded_peers(tmp_path):
    out = tmp_path / "noacl"
    r = swarm("run", "hold", "--robots", "2", "--duration", "1.0", "--no-acl", "--out", str(out))
    assert r.returncode == 0, r.stdout + r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["access_control"] is False and summary["missed_commands"] == 0
    assert set(json.loads((out / "pids.json").read_text())) == {"server", "agent0", "agent1"}
    assert not (out / "zenoh").exists()
