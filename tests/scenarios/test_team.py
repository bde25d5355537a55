"""The paper's team experiments (§6.3: the share estimate, Fig. 5) and the team scenarios beyond
it (leave and join, a bump, a mixed carry), in-process with their checks. fig5 over real
processes, through the access-controlled router, is tests/system/test_scenarios.py's."""

from __future__ import annotations

import pytest
from conftest import passed, play

from launch.experiments import Run, evaluate
from launch.run.inprocess import run_inprocess, trajectory
from launch.scenarios.scenario import load_scenario


def test_share_a_team_takes_over_an_unknown_load(tmp_path):
    s = passed(play(tmp_path, "share", robots=4))
    m = s["metrics"]
    assert m["share_sum_error_frac"] <= 0.05 and m["share_error_max_frac"] <= 0.05
    assert m["settle_time_s"] <= 5.0 and m["max_torque_step_nm"] <= 1.0 + 1e-9
    assert m["load_final_offset_m"] < 0.002
    assert all(abs(a["estimate"]["mass"] - 2.0) < 0.1 for a in s["runs"][0]["agents"])


def test_fig5_carries_then_every_robot_switches_alone_and_turns_the_load(tmp_path):
    s = passed(play(tmp_path, "fig5"))
    m = s["metrics"]
    assert m["stage1_travel_m"] >= 0.5 and m["stage1_offaxis_m"] <= 0.03
    assert m["stage2_rotation_deg"] >= 20 and m["stage2_drift_m"] <= 0.03
    assert m["robots_switched"] == 4 and m["switch_spread_s"] < 0.5
    assert m["internal_force_rms_n"] <= 20 and m["internal_moment_rms_nm"] > 0
    for a in s["runs"][0]["agents"]:
        assert abs(a["estimate"]["mass"] - 2.0) < 0.1  # each agent's own share estimate
    assert sorted(sw["robot"] for sw in s["switches"]["run"]) == [0, 1, 2, 3]
    assert {(sw["from"], sw["to"]) for sw in s["switches"]["run"]} == {(0, 1)}


@pytest.mark.slow  # 17 s of three robots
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


@pytest.mark.slow  # two 20 s runs of four robots
@pytest.mark.parametrize("scenario", ["leave_join", "leave_join_fixed"])
def test_leave_join_a_helper_leaves_and_joins_and_the_shares_follow(tmp_path, scenario):
    s = passed(play(tmp_path, scenario))
    m = s["metrics"]
    assert m["leave_drop_m"] <= 0.03 and m["reshare_time_s"] <= 3.0 and m["reshare_error_max_frac"] <= 0.05
    assert m["join_time_s"] <= 5.0 and m["join_reshare_error_max_frac"] <= 0.05 and m["joined_share_kg"] > 0.5
    assert m["reshare_error_max_frac_frozen"] > 0.3  # the frozen team, measured beside it, is off
    assert [r["name"] for r in s["runs"]] == ["adaptive", "frozen"]
    assert s["switches"] == {"adaptive": [], "frozen": []}


@pytest.mark.slow  # three 7 s runs of four robots
@pytest.mark.parametrize("scenario", ["bump", "bump_fixed"])
def test_bump_the_team_rides_out_a_hit_on_a_post(tmp_path, scenario):
    s = passed(play(tmp_path, scenario))
    m = s["metrics"]
    assert m["context_switches"] == 0 and m["torque_step_max_nm"] <= 1.0 and m["agent_limit_clamps"] == 0
    assert m["drift_after_release_m"] <= 0.01 and 0.15 <= m["speed_at_contact_mps"] <= 0.25
    assert m["contact_force_peak_n_free"] > m["contact_force_peak_n"]  # the free team hits harder
    assert [r["name"] for r in s["runs"]] == ["decoupled", "free", "amplify"]


MIXED = "panda,xarm7,ur5,kinova"


@pytest.mark.slow  # three 8-robot runs (the carry's variants)
def test_carry_with_eight_robots_of_four_arms(tmp_path):
    s = passed(play(tmp_path, "carry", f"robots.models={MIXED}", robots=8))
    assert [t["model"] for t in s["team"]] == MIXED.split(",") * 2
