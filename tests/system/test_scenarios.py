"""The paper's experiments end to end over real processes, as `swarm run` runs them: fig2, and,
slow, fig5 and fig5 with four different arms through the access-controlled router. Every
scenario's checks run in-process in tests/scenarios/."""

from __future__ import annotations

import json

import pytest
from conftest import swarm


def run(tmp_path, scenario, *extra):
    out = tmp_path / scenario
    r = swarm("run", scenario, "--out", str(out), *extra, timeout=400)
    summary = json.loads((out / "summary.json").read_text())
    failed = [c for c in summary["checks"] if not c["passed"]]
    assert r.returncode == 0 and not failed, (failed, r.stdout[-2000:], r.stderr[-2000:])
    png = out / f"{scenario}.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    return summary


def test_fig2_rejects_null_pushes_and_follows_task_pushes(tmp_path):
    s = run(tmp_path, "fig2")
    m = s["metrics"]
    assert m["pitch_remaining_frac"] <= 0.1 and m["z_remaining_frac"] <= 0.1
    assert m["yaw_remaining_frac"] >= 0.8 and m["y_remaining_frac"] >= 0.8
    assert m["follow_to_reject_ratio"] >= 10
    assert m["cross_drift_max_m"] <= 0.005 and m["cross_drift_max_rad"] <= 0.02
    assert 0.1 < m["yaw_peak_rad"] < 1.0 and 0.05 < m["y_peak_m"] < 0.5
    assert s["switches"] == {"run": []}
    # the wrist F/T estimate tracks the leader's true wrench during the pushes
    assert m["estimate_rms_force_n"] < 1.0 and m["estimate_rms_torque_nm"] < 0.1
    assert s["access_control"] and s["missed_commands"] == 0 and s["failure"] is None


@pytest.mark.slow  # 17 s of four robots; in-process in tests/scenarios, and the quick start's demo
def test_fig5_over_processes_carries_then_every_robot_switches_alone(tmp_path):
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


def test_course_fixed_a_robot_leads_along_a_course_only_its_own_file_holds(tmp_path):
    """Issue 28 over real processes: robot 0's agent reads the course from its own file (the
    launcher writes it there alone), pushes the plate along the S-bend through its own hand and
    signals the turn; the helper, whose file holds nothing of the course, switches by its own
    rule at the signal, and nowhere else."""
    s = run(tmp_path, "course_fixed")
    m = s["metrics"]
    assert m["reached"] == 1 and m["goal_error_m"] <= 0.01 and m["path_error_max_m"] <= 0.05
    assert m["signals"] == 1 and m["switches_at_signals"] == 1 and m["switches_elsewhere"] == 0
    assert 0 < m["leader_peak_force_n"] <= 200 and 0 < m["leader_peak_torque_nm"] <= 50
    agents = tmp_path / "course_fixed" / "agents"
    leader, helper = (json.loads((agents / f"agent{i}.json").read_text()) for i in (0, 1))
    assert leader["course"]["waypoints"] and "course" not in helper
    assert "waypoints" not in (agents / "agent1.json").read_text()
    assert s["failure"] is None and s["missed_commands"] == 0
