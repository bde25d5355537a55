"""The distributed path: real server and agent processes over real Zenoh sessions on loopback."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import free_port, read_pids, swarm, wait_dead, wait_for

from launch.run.inprocess import run_inprocess
from launch.run.record import read_record, trajectory
from launch.scenarios.scenario import load_scenario
from swarm import keys, protocol, transport
from swarm import record_format as fmt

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


def run_hold(tmp_path, n, seed=1, duration=1.5, name="run", *extra):
    out = tmp_path / name
    r = swarm(
        "run", "hold", "--robots", str(n), "--duration", str(duration), "--seed", str(seed),
        "--out", str(out), *extra,
    )  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr
    summary = json.loads((out / "summary.json").read_text())
    traj = trajectory(read_record(out))
    pids = json.loads((out / "pids.json").read_text())
    return summary, traj, pids


@pytest.mark.slow  # hold over processes at 1, 4 and 2 robots (fig2 runs end to end by default)
@pytest.mark.parametrize("n, router", [(1, False), (4, False), (2, True)])
def test_run_hold_over_zenoh(tmp_path, n, router):
    """Access control in the server's own session (the default: no router process), or in a
    separate router with `--router`."""
    summary, traj, pids = run_hold(tmp_path, n, 1, 1.5, "run", *(["--router"] if router else []))
    assert SUMMARY_KEYS <= set(summary)
    assert summary["robots"] == n and summary["passed"] is True
    assert summary["ticks"] == 1500 and summary["missed_commands"] == 0
    assert abs(summary["sim_time_s"] - 1.5) < 1e-6 and summary["rtf"] > 0
    assert summary["metrics"]["load_drift_m"] <= 0.005
    assert {c["name"] for c in summary["checks"]} >= {"load_drift_m", "finite", "missed_commands"}
    agents = summary["runs"][0]["agents"]
    # every tick applied was answered; with one tick of latency the last one's answer is not
    # needed, and the run may end before it comes
    assert len(agents) == n and all(a["ticks"] >= 1500 - 1 for a in agents)
    # the scripted push moved the load while it was held
    assert summary["metrics"]["push_peak_m"] > 0.3e-3
    assert set(pids) == {"server", *(["router"] if router else [])} | {f"agent{i}" for i in range(n)}
    assert summary["access_control"] is True
    assert wait_dead(pids.values()) == []


def test_lockstep_is_deterministic_and_matches_in_process(tmp_path):
    """With one tick of latency (the default) the server steps while the agents compute, and
    the result is still the in-process one: every command applied a tick after its reading."""
    run_a, traj_a, _ = run_hold(tmp_path, 4, 7, 1.0, "a")
    a = traj_a["load_pose"][-1]
    b = run_hold(tmp_path, 4, 7, 1.0, "b")[1]["load_pose"][-1]
    assert np.abs(a - b).max() <= 1e-9
    sim, _, _ = run_inprocess(load_scenario("hold", robots=4, duration=1.0), seed=7)
    assert np.abs(sim.world.load_pose() - a).max() <= 1e-9
    server = json.loads((tmp_path / "a" / "server.json").read_text())
    # each robot: its first answer applied at steps 0 and 1 (age 0, then 1), every other at age 1
    assert server["command_ages"] == [{"0": 1, "1": 999, "2": 0, "3": 0, "held": 0}] * 4
    assert server["command_ages"] == sim.stats()["command_ages"]


@pytest.mark.slow  # two more runs over processes
def test_lockstep_without_latency_is_the_strict_chain_and_matches_in_process(tmp_path):
    sets = ["--set", "server.latency_ticks=0"]
    a = run_hold(tmp_path, 4, 7, 1.0, "a", *sets)[1]["load_pose"][-1]
    scn = load_scenario("hold", robots=4, duration=1.0, sets=["server.latency_ticks=0"])
    sim, _, _ = run_inprocess(scn, seed=7)
    assert np.abs(sim.world.load_pose() - a).max() <= 1e-9
    assert sim.stats()["command_ages"] == [{"0": 1000, "1": 0, "2": 0, "3": 0, "held": 0}] * 4
    latent, _, _ = run_inprocess(load_scenario("hold", robots=4, duration=1.0), seed=7)
    assert np.abs(latent.world.load_pose() - a).max() > 1e-9  # the latency is not a no-op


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

    def first(self, cond):
        """The first state seen that meets `cond` (its own sim time: no polling's lag)."""
        with self.lock:
            return next((s for s in self.states if cond(s)), None)

    def close(self):
        self.sub.undeclare()
        self.session.close()


def start_launch(started, tmp_path, n=2, *extra):
    port = free_port()
    out = tmp_path / "live"
    p = started.swarm("launch", "--robots", str(n), "--port", str(port), "--out", str(out), *extra, out=out)
    wait_for(
        lambda: any(" running on " in ln for ln in p.lines) or p.poll() is not None,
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
    # each side runs as its own module: the server (its session the router), the agents
    server = cmdline(pids["server"])
    assert server[1:4] == ["-m", "physics_server", "--config"], server
    for i in range(2):
        agent = cmdline(pids[f"agent{i}"])
        assert agent[1:5] == ["-m", "agents", "--id", str(i)], agent
    assert set(pids) == {"server", "agent0", "agent1"}
    assert server[server.index("--zenoh-config") + 1] == str(out / "zenoh" / "router.json5")
    watch = WorldWatch(out)
    try:
        s0 = wait_for(watch.latest, 30, "world state")
        # each robot's context, from its telemetry (hold has one context), and nobody stopped
        wait_for(lambda: watch.latest().contexts == (0, 0), 30, "each robot's context in the world state")
        assert watch.latest().stopped == ()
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


@pytest.mark.slow  # a launch and three leader commands
def test_the_leader_finds_the_one_world_running_from_this_folder(started, tmp_path):
    """With one access-controlled world running from the folder, `swarm leader` takes its
    credential by itself; with none there it says how to give one; with two it asks which."""
    out = tmp_path / "runs" / "launch"
    p = started.swarm("launch", "--robots", "1", "--port", str(free_port()), "--out", str(out), out=out)
    wait_for(lambda: any(" running on " in ln for ln in p.lines) or p.poll() is not None, 120, "a world")
    assert p.poll() is None, "".join(p.lines)
    assert json.loads((out / "world.json").read_text())["access_control"] is True

    def leader(cwd, *args):
        return subprocess.run(
            [sys.executable, "-m", "launch.cli", "leader", *args], cwd=cwd, capture_output=True, text=True,
            timeout=60, stdin=subprocess.DEVNULL,
        )  # fmt: skip

    watch = WorldWatch(out)
    try:
        s0 = wait_for(watch.latest, 30, "world state")
        r = leader(tmp_path, "push", "--force", "25", "0", "0", "--duration", "1.5")
        assert r.returncode == 0, r.stderr
        sent = f"swarm: leader push sent to {Path('runs') / 'launch' / 'zenoh' / 'leader.json5'}"
        assert r.stdout.strip() == sent
        pushed = lambda s: abs(s.leader_wrench[0] - 25) < 1e-6  # noqa: E731
        wait_for(lambda: watch.first(pushed), 60, "the push")
        first = watch.first(pushed)
        assert first.t > s0.t
        # a queued push waits for the first to end (1.5 s after its onset), then takes over
        r = leader(tmp_path, "push", "--force", "0", "15", "0", "--duration", "0.5", "--queue")
        assert r.returncode == 0, r.stderr
        queued = lambda s: abs(s.leader_wrench[1] - 15) < 1e-6  # noqa: E731
        wait_for(lambda: watch.first(queued), 60, "the queued push")
        second = watch.first(queued)
        assert second.t - first.t >= 1.5 - 0.1
    finally:
        watch.close()
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    r = leader(
        elsewhere, "push", "--force", "5", "0", "0", "--duration", "0.5", "--connect", "tcp/127.0.0.1:1",
        "--wait", "0.5",
    )  # fmt: skip
    assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 2, r.stderr
    assert "swarm leader: error: nobody answered at tcp/127.0.0.1:1 within 0.5 s" in r.stderr
    # a second world from the same folder (its files, with the same live server): ambiguous
    twin = tmp_path / "runs" / "twin"
    twin.mkdir()
    for name in ("world.json", "pids.json"):
        (twin / name).write_text((out / name).read_text())
    r = leader(tmp_path, "release")
    assert r.returncode == 2 and "2 worlds are running from this folder" in r.stderr, r.stderr
    assert "say which, e.g. --zenoh-config" in r.stderr
    p.send_signal(signal.SIGINT)
    assert p.wait(60) == 0, "".join(p.lines)


@pytest.mark.slow  # the watchdog; test_faults has a killed agent by default
def test_an_agent_killed_in_a_launch_is_stopped_by_the_watchdog_and_the_world_goes_on(started, tmp_path):
    p, out, ep, pids = start_launch(started, tmp_path)
    watch = WorldWatch(out)
    try:
        s0 = wait_for(watch.latest, 30, "world state")
        os.kill(pids["agent1"], signal.SIGKILL)
        log = out / "logs" / "server.log"
        wait_for(lambda: "robot 1 stopped" in log.read_text(), 30, "the watchdog to stop robot 1")
        t_stop = watch.latest().t
        wait_for(lambda: watch.latest().t > t_stop + 0.5, 60, "the world to go on with robot 0")
        assert abs(watch.latest().load_pose[2] - s0.load_pose[2]) < 0.01  # the load is held
    finally:
        watch.close()
    assert p.poll() is None, "".join(p.lines)  # an agent's death no longer ends the world
    p.send_signal(signal.SIGINT)
    assert p.wait(60) == 0
    lines = "".join(p.lines)
    assert "agent1" in lines and "watchdog stops its robot" in lines and "Traceback" not in lines
    server = json.loads((out / "server.json").read_text())
    (stop,) = server["stopped_robots"]
    assert stop["robot"] == 1 and stop["reason"] == "no answer for 2 s"
    assert wait_dead(pids.values()) == []


def test_server_counts_bad_messages_and_carries_on(started, tmp_path):
    p, out, ep, pids = start_launch(started, tmp_path)
    watch = WorldWatch(out)
    robot0 = transport.open_from_file(out / "zenoh" / "robot0.json5")
    leader = transport.open_from_file(out / "zenoh" / "leader.json5")
    try:
        wait_for(watch.latest, 30, "world state")
        good = protocol.encode_command(0, np.zeros(7))
        bad_cmds = [
            b"\xc1garbage",
            protocol.encode_command(0, np.full(7, np.nan)),
            good.replace(b"\xa1v\x01", b"\xa1v\x09"),
        ]
        for payload in bad_cmds:  # robot 0's own credential, but not its agent's session
            robot0.put(keys.cmd("default", 0), payload)
        leader.put(keys.leader_wrench("default"), b"not msgpack \xc1")
        leader.put(keys.leader_wrench("default"), protocol.encode_leader(force=[5000.0, 0, 0], duration=1.0))
        t_before = watch.latest().t
        wait_for(lambda: watch.latest().t > t_before + 0.5, 60, "the world to keep stepping")
        assert np.allclose(watch.latest().leader_wrench, 0)  # the over-limit push was refused
    finally:
        watch.close()
        robot0.close()
        leader.close()
    p.send_signal(signal.SIGINT)
    assert p.wait(60) == 0
    server = json.loads((out / "server.json").read_text())
    rejected = server["rejected_messages"]
    assert rejected.get("foreign_source", 0) == 3  # a second source for robot 0: refused unread
    assert rejected.get("malformed", 0) == 1
    assert rejected.get("range", 0) == 1
    assert server["stopped_robots"] == []  # the foreign NaN command did not reach robot 0
    assert wait_dead(pids.values()) == []


@pytest.mark.parametrize("sig", [signal.SIGINT, pytest.param(signal.SIGTERM, marks=pytest.mark.slow)])
def test_interrupted_run_stops_everything_and_keeps_the_data(started, tmp_path, sig):
    out = tmp_path / "interrupted"
    p = started.swarm("run", "fig2", "--out", str(out), out=out)
    wait_for(lambda: any(" ready (" in ln for ln in p.lines) or p.poll() is not None, 120, "the run to start")
    pids = read_pids(out)
    time.sleep(0.5)  # into the run, so that some ticks were stepped (a busy machine may lag)
    p.send_signal(sig)
    assert p.wait(60) == 1  # a run cut short: it failed, and says so in its summary
    text = "".join(p.lines)
    assert "FAILED user: interrupted (Ctrl-C or SIGTERM)" in text and "Traceback" not in text
    assert wait_dead(pids.values()) == []
    server = json.loads((out / "server.json").read_text())
    assert 0 < server["ticks"] < 14000
    rec = read_record(out)
    assert rec.complete  # the server closed its record
    assert len(trajectory(rec)["t"]) >= server["ticks"] // 10
    summary = json.loads((out / "summary.json").read_text())
    assert summary["failure"]["who"] == "user" and summary["complete"] is False and not summary["passed"]
    assert all(c["incomplete"] for c in summary["checks"])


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
    # never faster than the wall clock; slower only by the ticks that overran their period (the
    # schedule slips instead of catching up), each by under a period on this one-robot run
    assert summary["rtf"] <= 1.01
    ticks, overruns = summary["ticks"], summary["overruns"]
    assert 0 <= overruns <= ticks
    assert summary["rtf"] >= 1 / (1 + 2 * overruns / ticks) - 0.05
    # in real time a tick without a command young enough holds the torque: counted, and
    # checked as a fraction of the robot-ticks (checks.held_max_frac)
    (ages,) = summary["command_ages"]["run"]
    held = next(c for c in summary["checks"] if c["name"] == "held_ticks_frac")
    assert held["value"] == pytest.approx(ages["held"] / sum(ages.values())) and held["limit"] == 0.001
    assert ages["held"] == summary["missed_commands"] == sum(summary["missed_by_robot"]["run"])
    assert r.returncode == (0 if summary["passed"] else 1)


@pytest.mark.slow  # the watchdog and a reset
def test_a_stalled_agent_is_latched_by_the_watchdog_and_an_operator_reset_brings_it_back(started, tmp_path):
    """SIGSTOP of an agent for 3 s in lockstep: the world waits 2 s, then the watchdog latches
    the robot into a safe stop and the world goes on; after SIGCONT its commands are ignored
    until an operator resets it; then it drives its arm again, with no torque step above 1 N·m."""
    p, out, ep, pids = start_launch(started, tmp_path)
    log = out / "logs" / "server.log"
    watch = WorldWatch(out)
    try:
        s0 = wait_for(watch.latest, 30, "world state")
        os.kill(pids["agent1"], signal.SIGSTOP)
        wait_for(lambda: "robot 1 stopped" in log.read_text(), 30, "the watchdog to latch robot 1")
        t_stop = watch.latest().t
        wait_for(lambda: watch.latest().t > t_stop + 0.5, 60, "the world to go on without robot 1")
        os.kill(pids["agent1"], signal.SIGCONT)
        t_cont = watch.latest().t
        wait_for(lambda: watch.latest().t > t_cont + 0.3, 60, "the world to go on")
        r = swarm("robot", "reset", "1", "--zenoh-config", str(out / "zenoh" / "operator.json5"))
        assert r.returncode == 0, r.stdout + r.stderr
        wait_for(lambda: "reset by the operator" in log.read_text(), 30, "the reset")
        t_reset = watch.latest().t
        wait_for(lambda: watch.latest().t > t_reset + 1.0, 60, "robot 1 to drive again")
        wait_for(lambda: watch.latest().answering == 2, 30, "both robots answering")
        assert abs(watch.latest().load_pose[2] - s0.load_pose[2]) < 0.01
    finally:
        watch.close()
        os.kill(pids["agent1"], signal.SIGCONT)
    p.send_signal(signal.SIGINT)
    assert p.wait(60) == 0
    server = json.loads((out / "server.json").read_text())
    assert [s["robot"] for s in server["stopped_robots"]] == [1]
    assert server["stopped_robots"][0]["reason"] == "no answer for 2 s"
    assert [s["robot"] for s in server["resets"]] == [1]
    assert server["ignored_while_stopped"] > 0
    traj = trajectory(read_record(out))
    t, tau = traj["t"], traj["tau"]
    reset_t = server["resets"][0]["t"]
    stopped = (t > server["stopped_robots"][0]["t"] + 0.01) & (t < reset_t)
    assert np.abs(tau[stopped, 1]).max() == 0.0  # motors off while braked
    after = t > reset_t + 0.5
    assert np.abs(tau[after, 1]).max() > 5.0  # driving its arm again
    # the motors go off at once at the stop (the brakes hold); the handover after the reset ramps
    steps = np.abs(np.diff(tau[t >= reset_t - 0.01, 1], axis=0)).max(axis=1)
    assert steps.max() <= 10.0 + 1e-9  # ≤ 1 N·m per tick over the 10 ticks between records
    assert wait_dead(pids.values()) == []


@pytest.mark.slow  # the peer setup
def test_no_acl_runs_embedded_peers(tmp_path):
    out = tmp_path / "noacl"
    r = swarm("run", "hold", "--robots", "2", "--duration", "1.0", "--no-acl", "--out", str(out))
    assert r.returncode == 0, r.stdout + r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["access_control"] is False and summary["missed_commands"] == 0
    assert set(json.loads((out / "pids.json").read_text())) == {"server", "agent0", "agent1"}
    assert not (out / "zenoh").exists()


def test_an_agent_started_by_hand_exits_when_its_server_ends_even_before_a_first_message(started, tmp_path):
    """A server by hand waits for two agents; one starts. When the server is stopped before the
    world ever ran, the agent sees the server's subscription to its commands go and exits
    within seconds (not after its 60 s first-message timeout), saying why."""
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    server = started.swarm(
        "server", "hold", "--robots", "2", "--listen", endpoint, "--out", str(tmp_path / "s")
    )
    wait_for(lambda: any("swarm-server: listening" in ln for ln in server.lines), 60, "the server")
    agent = started.swarm("agent", "--id", "0", "--connect", endpoint)
    wait_for(lambda: any(": up," in ln for ln in agent.lines) or agent.poll() is not None, 60, "the agent")
    time.sleep(1.0)  # the agent has seen the server's subscription by now
    assert agent.poll() is None, "".join(agent.lines)
    server.send_signal(signal.SIGTERM)
    t0 = time.monotonic()
    assert agent.wait(15) == 1
    took = time.monotonic() - t0
    assert took < 10, took
    gone = "the server no longer listens for this robot; the server is gone"
    assert any(gone in ln for ln in agent.lines), agent.lines


@pytest.mark.slow  # a launch, a release and a grasp; tests/scenarios has leave and join
def test_the_operator_takes_a_helper_out_of_the_team_and_back(started, tmp_path):
    """`swarm robot release I` opens robot I's grasp in a running world: its agent backs off.
    `swarm robot grasp I` asks it back: it sees its handle, comes back, tares and closes its own
    gripper (issue 15). Each is sent with the operator's credential, the world records it, and
    what the world cannot do is refused in one line of the server's log."""
    p, out, _, pids = start_launch(started, tmp_path, 4, "hold")
    op = str(out / "zenoh" / "operator.json5")

    def robot(*args):
        r = swarm("robot", *args, "--zenoh-config", op, timeout=60)
        assert r.returncode == 0 and r.stdout.strip() == f"swarm: robot {args[1]} {args[0]} sent to {op}", r
        return r

    log = out / "logs" / "server.log"
    robot("release", "3")
    robot("release", "3")  # it holds nothing: refused by the world
    wait_for(
        lambda: "operator release refused: robot 3 holds nothing to let go of" in log.read_text(),
        30,
        "refusal",
    )
    time.sleep(1.0)
    robot("grasp", "3")  # 5 cm off, where its agent backed off to: asked to join, it comes back

    def back() -> bool:  # once it holds again, another grasp is refused
        robot("grasp", "3")
        time.sleep(0.5)
        return "operator grasp refused: robot 3 holds the load already" in log.read_text()

    wait_for(back, 60, "robot 3 to take hold again")
    p.send_signal(signal.SIGINT)
    assert p.wait(60) == 0
    assert not wait_dead(pids.values())
    stats = json.loads((out / "server.json").read_text())
    assert stats["releases"] == [0, 0, 0, 1] and stats["grasps"] == [0, 0, 0, 1]
    assert not stats["stopped_robots"]
    events = [(e["kind"], e["robot"]) for e in read_record(out).messages[fmt.EVENTS]]
    assert events.count((fmt.RELEASE, 3)) == 1 and events.count((fmt.GRASP, 3)) == 1
