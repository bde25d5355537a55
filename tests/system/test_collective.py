"""Issue 5 end to end: the fig5 scenario over real processes, and fig5 on a ring of three (a
whole 17 s scenario in-process: too long for tests/unit)."""

from __future__ import annotations

import json

from conftest import swarm

from launch.experiments import Run, evaluate
from launch.inprocess import run_inprocess, trajectory
from launch.scenario import load_scenario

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
