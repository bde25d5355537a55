"""CLI errors: exit code 2 and exactly one line, never a traceback."""

from __future__ import annotations

import pytest
from conftest import free_port, swarm


def one_line_error(r, *needles):
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    lines = [ln for ln in (r.stdout + r.stderr).splitlines() if ln.strip()]
    assert len(lines) == 1, lines
    assert lines[0].startswith("swarm: error:"), lines[0]
    for n in needles:
        assert n in lines[0], lines[0]


@pytest.mark.parametrize(
    "args,needles",
    [
        (["run", "nosuch"], ["unknown scenario", "hold"]),
        (["run", "hold", "--set", "load.mas=3"], ["unknown key", "load.mas"]),
        (["run", "hold", "--set", "load.mass=heavy"], ["load.mass"]),
        (["run", "hold", "--set", "load.mass=nan"], ["finite"]),
        (["run", "hold", "--set", "load.com=1,2"], ["load.com", "3"]),
        (["run", "hold", "--set", "novalue"], ["KEY=VALUE"]),
        (["run", "hold", "--robots", "17"], ["between 1 and 16"]),
        (["run", "hold", "--robots", "many"], ["--robots"]),
        (["run", "hold", "--duration", "-1"], ["duration"]),
        (["run"], ["scenario"]),
        (["frobnicate"], ["frobnicate"]),
        (["leader", "push", "--force", "nan", "0", "0"], ["finite"]),
        (["leader", "push", "--force", "1", "inf", "0"], ["finite"]),
        (["leader", "push", "--force", "500", "0", "0"], ["500.0 N", "max-force"]),
        (["leader", "push", "--force", "5", "0", "0", "--torque", "0", "0", "80"], ["max-torque"]),
        (["leader", "push", "--force", "5", "0", "0", "--max-force", "2"], ["max-force 2"]),
        (["leader", "push", "--force", "5", "0", "0", "--ramp", "-1"], ["ramp"]),
        (["leader", "push", "--force", "5", "0", "0", "--frame", "base"], ["frame"]),
        (["leader", "push", "--force", "5", "0"], ["force"]),
        (["agent", "--id", "0", "--config", "/nonexistent/agent0.json"], ["not found"]),
        (["agent", "--id", "0", "--set", "load.mass=3"], ["agent.*"]),
        (["agent", "--id", "99"], ["--id"]),
        (["server", "--config", "/nonexistent/config.json"], ["config /nonexistent/config.json not found"]),
        (["run", "hold", "--out", "/proc/no/such/dir"], ["cannot write the run folder", "--out"]),
        (["run", "hold", "--set", "agent.contexts=12"], ["agent.contexts"]),
        (["run", "hold", "--set", "agent.controller=pid"], ["agent.controller"]),
        (["bench", "controller", "--scenario", "nosuch"], ["unknown scenario"]),
        (["run", "hold", "--router", "--no-acl"], ["--router", "--no-acl"]),
        (["launch", "--router", "--no-acl"], ["--router", "--no-acl"]),
    ],
)
def test_usage_errors(args, needles):
    one_line_error(swarm(*args, timeout=60), *needles)


def test_leader_without_a_server():
    """It waits, saying so, for --wait s, then names the endpoint (exit 1)."""
    port = free_port()
    r = swarm("leader", "push", "--force", "5", "0", "0", "--connect", f"tcp/127.0.0.1:{port}", "--wait", "1")
    lines = (r.stdout + r.stderr).strip().splitlines()
    assert r.returncode == 1 and len(lines) == 2, lines
    assert lines[0].startswith(f"swarm leader: waiting for the server at tcp/127.0.0.1:{port} … (up to 1 s")
    assert lines[1] == (
        f"swarm leader: error: nobody answered at tcp/127.0.0.1:{port} within 1 s; check that the server is "
        "running, its address and port"
    )


def test_bad_agent_config_file(tmp_path):
    bad = tmp_path / "agent.json"
    bad.write_text('{"id": 0, "world": "default", "agent": {"controller": "hold", "k_pos": "stiff"}}')
    one_line_error(swarm("agent", "--id", "0", "--config", str(bad), timeout=60), "k_pos")
    bad.write_text("{not json")
    one_line_error(
        swarm("agent", "--id", "0", "--config", str(bad), timeout=60), "is not valid JSON at line 1"
    )


def test_unknown_scenario_kind(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[scenario]\nkind = "nope"\n')
    one_line_error(swarm("run", str(bad), timeout=60), "scenario.kind")


def test_bench_spine_prints_its_table_and_refuses_bad_sizes(tmp_path):
    import json

    out = tmp_path / "spine.json"
    r = swarm("bench", "spine", "--robots", "1,2", "--duration", "0.05", "--json", str(out), timeout=120)
    assert r.returncode == 0, r.stderr
    rows = json.loads(out.read_text())["rows"]
    assert [row["robots"] for row in rows] == [1, 2] and all(row["ticks"] == 50 for row in rows)
    assert "mj_step" in r.stdout and "sensors" in r.stdout
    bad = swarm("bench", "spine", "--robots", "1,99")
    assert bad.returncode == 2 and bad.stderr.strip().startswith("swarm: error: --robots")


def test_bench_controller_writes_json(tmp_path):
    import json

    out = tmp_path / "bench.json"
    r = swarm(
        "bench", "controller", "--scenario", "fig2", "--duration", "0.5", "--json", str(out),
        "--kernel-off-ticks", "100", timeout=180,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    result = json.loads(out.read_text())
    assert set(result) == {"p50_us", "p99_us", "samples", "floors", "machine", "scenarios"}
    assert result["samples"] == 500
    assert 0 < result["p50_us"] <= result["p99_us"]
    fig2 = result["scenarios"]["fig2"]  # one scenario: its own figures are the whole run's
    assert list(result["scenarios"]) == ["fig2"] and fig2["samples"] == 500
    assert fig2["p50_us"] == result["p50_us"] and fig2["p99_us"] == result["p99_us"]
    assert "p50" in r.stdout and "p99" in r.stdout
    # the same first 100 ticks as plain Python (NUMBA_DISABLE_JIT=1, in a child process)
    off = fig2["kernel_off"]
    assert off["ticks"] == 100 and 0 < off["on_p50_us"] and off["p50_us"] <= off["p99_us"]
    assert off["ratio"] == off["p50_us"] / off["on_p50_us"]
    assert "kernels off (first 100)" in r.stdout
    # its floors, interleaved with the steps in the same run, and the step's ratio to the main one
    floor = fig2["floors"]
    assert floor["main_floor"] == "computeAllTerms" and floor["step"]["p50_us"] == fig2["p50_us"]
    assert floor["ratio"]["p50"] == fig2["p50_us"] / floor["floor"]["computeAllTerms"]["p50_us"]
    assert r.stdout.startswith("machine: ") and "step / computeAllTerms (the main floor)" in r.stdout
    bad = swarm("bench", "controller", "--kernel-off-ticks", "-1")
    assert bad.returncode == 2 and "--kernel-off-ticks must be ≥ 0" in bad.stderr
