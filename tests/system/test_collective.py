"""Issue 5 end to end: the fig5 scenario over real processes, and fig5 on a ring of three (a
whole 17 s scenario in-process: too long for tests/unit)."""

from __future__ import annotations

import json

import pytest
from conftest import swarm

from launch.experiments import Run, evaluate
from launch.run.inprocess import run_inprocess, trajectory
from launch.scenarios.scenario import load_scenario

# --- fig5 over real processes, through the access-controlled router -----------------------------


def test_fig5_carries_then_every_robot_switches_alone_and_turns_the_load(tmp_path):
    out = tmp_path / "fig5"
    r = swarm("run", "fig5", "--out", str(out), timeout=600)
    s = json.loads((out / "summary.json").read_text())
    failed = [c for c in s["checks"] if not c["passed"]]
    assert r.returncode == 0 and not failed, (failed, r.stderr[-2000:])
    m = s["metrics"]
    assert m["stage1_travel_m"] >= 0.5 and m["stage1_offaxis_m"] <= 0.03
    assert m["stage2_rotation_deg"] >= 20 and m["stage2_drift_m"] <= 0.03
    assert m["robots_switched"] == 4 and m["switch_spread_s"] < 0.5
    assert m["internal_force_rms_n"] <= 20 and m["internal_moment_rms_nm"] > 0
    assert s["access_control"]
    for a in s["runs"][0]["agents"]:
        assert abs(a["estimate"]["mass"] - 2.0) < 0.1  # each agent's own share estimate
    assert (out / "fig5.png").stat().st_size > 20_000
    # each agent logs its own switch (through `logging`, in the child's captured output)
    for i in range(4):
        log = (out / "logs" / f"agent{i}.log").read_text()
        assert f"agent {i}: context 0 -> 1 at t=" in log, log[-2000:]


def test_fig5_on_a_ring_of_three_uses_rotated_task_rows_and_passes():
    """Headings 180°, 300°, 60°: d1 = 011100 (heading y, z, roll) is no set of base axes, so each
    agent follows a rotated subspace; the team still switches alone and turns the load."""
    scn = load_scenario("fig5", robots=3, sets=["robots.layout=ring"])
    sim, agents, telemetry = run_inprocess(scn)
    S = agents[1].law.S
    assert S.shape == (3, 6) and 0.4 < abs(S[0, 0]) < 0.9 and 0.4 < abs(S[0, 1]) < 0.9
    run = Run(
        "",
        scn,
        trajectory(sim),
        sim.stats() | {"wall_time_s": 1.0, "sim_time_s": sim.time},
        [t.stats() | {"logs": t.logs()} for t in telemetry],
    )
    metrics, checks = evaluate("fig5", [run])
    assert all(c.passed for c in checks), checks
    assert metrics["robots_switched"] == 3 and metrics["stage2_rotation_deg"] >= 20


# --- a team of different arms (issue 16) ------------------------------------------------------

MIXED = "panda,xarm7,ur5,kinova"


@pytest.mark.slow  # one 17 s run of four robots
def test_fig5_with_four_different_arms_each_knowing_only_itself(tmp_path):
    out = tmp_path / "fig5"
    r = swarm("run", "fig5", "--set", f"robots.models={MIXED}", "--out", str(out), timeout=900)
    s = json.loads((out / "summary.json").read_text())
    failed = [c for c in s["checks"] if not c["passed"]]
    assert r.returncode == 0 and not failed, (failed, r.stderr[-2000:])
    assert [t["model"] for t in s["team"]] == MIXED.split(",")
    for t in s["team"]:  # each carries about its share, believes what it carries, switches with the rest
        assert 1.0 < t["carried_kg"] < 3.0 and abs(t["believed_kg"] - t["carried_kg"]) < 0.3
        assert abs(t["switch_offset_s"]) < 0.5
    assert "robot  arm" in r.stdout and "ur5" in r.stdout  # the per-robot table of a mixed team
    for i, model in enumerate(MIXED.split(",")):  # each agent was told its own arm, and only that
        cfg = json.loads((out / "agents" / f"agent{i}.json").read_text())
        assert cfg["agent"]["model"] == model


@pytest.mark.slow  # three 8-robot runs (the carry's variants)
def test_carry_with_eight_robots_of_four_arms(tmp_path):
    out = tmp_path / "carry"
    r = swarm(
        "run", "carry", "--robots", "8", "--set", f"robots.models={MIXED}", "--out", str(out), timeout=1800
    )
    s = json.loads((out / "summary.json").read_text())
    failed = [c for c in s["checks"] if not c["passed"]]
    assert r.returncode == 0 and not failed, (failed, r.stderr[-2000:])
    assert [t["model"] for t in s["team"]] == MIXED.split(",") * 2
