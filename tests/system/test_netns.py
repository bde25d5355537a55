"""More than one machine, tested on two Linux network namespaces joined by a veth pair: the
router and the physics server on host a, the agents on host b, every agent connection across the
veth. Skipped, with the reason, where namespaces cannot be created (not root, no CAP_NET_ADMIN,
no `ip`)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, run_module, wait_dead

from launch.hosts import NetnsUnavailable, TwoHosts, run_two_hosts
from launch.run.processes import Child
from launch.run.record import read_record, trajectory

SCENARIO = "fig5"  # the issue asks for fig5 across hosts: 17 s of sim time, ~45 s on 2 cores
ROBOTS = 4
TIMEOUT = 600.0  # wall seconds, a bound for a hung run only
CMD_BYTES = 7 * 8  # a command carries at least its seven float64 torques


@pytest.fixture
def net():
    hosts = TwoHosts()
    try:
        hosts.create()
    except NetnsUnavailable as exc:
        pytest.skip(f"cannot create network namespaces here: {exc}")
    try:
        yield hosts
    finally:
        hosts.delete()


def _endpoints(path, section):
    return json.loads(path.read_text())[section]["endpoints"]


def hosts_cli(*args: str) -> subprocess.CompletedProcess:
    return run_module("launch.hosts", *args, timeout=120)


@pytest.mark.slow  # fig5 across the namespaces; the by-hand test below crosses them in the default run
def test_a_scenario_with_its_agents_on_another_host(net, tmp_path):
    out = tmp_path / "run"
    r = run_two_hosts(net, out, scenario=SCENARIO, robots=ROBOTS, timeout=TIMEOUT)
    assert r.returncode == 0, "\n".join(r.lines[-20:])
    s = r.summary
    assert s["passed"] and all(c["passed"] for c in s["checks"]), s["checks"]
    assert s["robots"] == ROBOTS and s["missed_commands"] == 0 and s["ticks"] > 0
    for run in s["runs"]:
        assert len(run["agents"]) == ROBOTS and all(a["ticks"] >= run["ticks"] - 1 for a in run["agents"])
    # every client config points at host a's veth address; the router listens on all of a's
    ports = set()
    for router in out.rglob("zenoh/router.json5"):
        [listen] = _endpoints(router, "listen")
        port = int(listen.rsplit(":", 1)[1])
        assert listen == f"tcp/0.0.0.0:{port}"
        ports.add(port)
        for i in range(ROBOTS):
            robot = router.with_name(f"robot{i}.json5")
            assert _endpoints(robot, "connect") == [f"tcp/{net.a_addr}:{port}"]
    # the router saw each agent connect from host b, and the lockstep traffic crossed the veth
    assert len(r.peers) == ROBOTS and set(r.peers) <= {(p, net.b_addr) for p in ports}
    assert r.b_link["tx"]["bytes"] >= ROBOTS * s["ticks"] * CMD_BYTES
    assert r.b_link["rx"]["bytes"] >= ROBOTS * s["ticks"] * CMD_BYTES
    assert wait_dead(json.loads((out / "pids.json").read_text()).values()) == []


def test_by_hand_as_the_readme_says(net, tmp_path):
    """prepare; the server (its session the access-controlled router) on host a; the leader's
    push; the agents on host b."""
    out, n = tmp_path / "hosts", 2
    r = hosts_cli(
        "prepare", "--scenario", "hold", "--robots", str(n), "--host", net.a_addr, "--out", str(out)
    )
    assert r.returncode == 0, r.stderr
    z, a, b = out / "zenoh", net.prefix(net.a), net.prefix(net.b)
    children = []
    try:
        server = Child(
            "server",
            [
                "server",
                "--config",
                str(out / "config.json"),
                "--zenoh-config",
                str(z / "router.json5"),
                "--out",
                str(out),
                "--duration",
                "1",
            ],
            out / "server.log",
            prefix=a,
        )
        children.append(server)
        assert server.wait_line("swarm-server: listening", 60), server.last_lines()
        # pushed before the agents join, so that it lands at sim time 0 of a 1 s run
        push = Child(
            "leader",
            [
                "leader",
                "push",
                "--force",
                "10",
                "5",
                "0",
                "--duration",
                "0.5",
                "--zenoh-config",
                str(z / "leader.json5"),
            ],
            out / "leader.log",
            prefix=a,
        )
        children.append(push)
        assert push.proc.wait(60) == 0, push.last_lines()
        for i in range(n):
            children.append(
                Child(
                    f"agent{i}",
                    [
                        "agent",
                        "--id",
                        str(i),
                        "--config",
                        str(out / "agents" / f"agent{i}.json"),
                        "--zenoh-config",
                        str(z / f"robot{i}.json5"),
                    ],
                    out / f"agent{i}.log",
                    prefix=b,
                )
            )
        assert server.wait_line("swarm-server: ready", 60), server.last_lines()
        peers = net.peers(net.a, net.b_addr)
        assert server.proc.wait(60) == 0, server.last_lines()
        assert sorted(peers) == [(7447, net.b_addr)] * n
    finally:
        for c in reversed(children):
            c.stop()
    stats = json.loads((out / "server.json").read_text())
    assert stats["ticks"] == 1000 and stats["missed_commands"] == 0 and stats["leader_errors"] == []
    leader = trajectory(read_record(out))["leader_wrench"]
    assert np.isclose(leader[:, :3], [10, 5, 0]).all(axis=1).any()  # the push
    assert wait_dead([c.pid for c in children]) == []


def test_bad_host_input_is_one_line(tmp_path):
    for args, needle in (
        (["--host", "0.0.0.0"], "--listen-host"),
        (["--host", "a b"], "host name"),
        (["--host", "10.0.0.1", "--port", "0"], "--port"),
        (["--host", "10.0.0.1", "--robots", "99"], "robots"),
    ):
        r = hosts_cli("prepare", *args, "--out", str(tmp_path / "x"))
        assert r.returncode == 2 and needle in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr


def netem_run(net, tmp_path, scenario: str, robots: int, run_args: list[str]) -> tuple[dict, dict]:
    """The scenario on loopback, then across the namespaces with 2 ms ± 1 ms of delay and 1 %
    loss on the veth link; their summaries. Skipped, with the reason, where the kernel has no
    netem (as in this project's sandbox: "Specified qdisc kind is unknown")."""
    try:
        net.impair(2.0, 1.0, 1.0)
    except NetnsUnavailable as exc:
        pytest.skip(f"cannot impair the link here: {exc}")
    loop = tmp_path / "loopback"
    r = subprocess.run(
        [sys.executable, "-m", "launch.cli", "run", scenario, "--robots", str(robots), "--out", str(loop),
         *run_args],
        cwd=ROOT, capture_output=True, text=True, timeout=TIMEOUT,
    )  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr
    r = run_two_hosts(net, tmp_path / "netem", run_args, scenario, robots, timeout=TIMEOUT)
    assert r.returncode == 0, "\n".join(r.lines[-20:])
    return json.loads((loop / "summary.json").read_text()), r.summary


def _compare(a: dict, b: dict) -> float:
    from launch.bench.compare import compare_summaries

    d = compare_summaries("netem", a, b, {"rtf", "*_us"})
    assert not d.missing, d.missing
    return d.value


def test_lockstep_does_not_care_about_delay_and_loss(net, tmp_path):
    """hold across the namespaces with a delayed, lossy link: the same result as on loopback to
    1e-9 (Zenoh over TCP retransmits, so loss only costs time)."""
    a, b = netem_run(net, tmp_path, "hold", 2, ["--duration", "1.0", "--seed", "4"])
    assert _compare(a, b) <= 1e-9
    assert b["missed_commands"] == 0 and b["stopped_robots"]["run"] == []
    print(f"netem hold: wall {b['wall_time_s']:.1f} s against {a['wall_time_s']:.1f} s on loopback "
          f"(rtf {b['rtf']:.3f} against {a['rtf']:.3f})")  # fmt: skip


@pytest.mark.slow
def test_fig5_does_not_care_about_delay_and_loss(net, tmp_path):
    a, b = netem_run(net, tmp_path, "fig5", ROBOTS, ["--seed", "0"])
    assert _compare(a, b) <= 1e-9 and b["passed"]
    print(f"netem fig5: wall {b['wall_time_s']:.1f} s against {a['wall_time_s']:.1f} s on loopback")
