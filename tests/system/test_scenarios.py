"""The paper's single-robot experiments as scenarios, over real processes, with their checks."""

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


def test_fig3_decoupled_rolls_without_moving_off_axis(tmp_path):
    s = run(tmp_path, "fig3")
    m = s["metrics"]
    assert m["roll_decoupled_deg"] >= 80
    assert m["offaxis_decoupled_m"] <= 0.01
    assert m["offaxis_decoupled_m"] <= m["offaxis_free_m"] / 5
    assert [r["name"] for r in s["runs"]] == ["decoupled", "free"]


def test_fig4_switches_once_on_the_signal(tmp_path):
    s = run(tmp_path, "fig4")
    m = s["metrics"]
    assert m["false_switches"] == 0 and m["robots_switched"] == 1
    assert 1.5 <= m["switch_delay_s"] <= 2.0
    assert m["roll_rejected_max_deg"] <= 2 and m["max_torque_step_nm"] <= 1
    assert m["key_turn_deg"] >= 80
    (switch,) = s["switches"]["run"]
    assert switch["cause"] == "roll" and (switch["from"], switch["to"]) == (0, 1)
    assert switch["robot"] == 0 and switch["t"] > 14.0
    log = (tmp_path / "fig4" / "logs" / "agent0.log").read_text()
    assert f"agent 0: context 0 -> 1 at t={switch['t']:.3f} s (roll" in log, log[-2000:]


@pytest.mark.slow  # fig2 again, with the other wrench source
@pytest.mark.parametrize("source", ["joint"])
def test_fig2_with_the_momentum_observer(tmp_path, source):
    m = run(tmp_path, "fig2", "--set", f"agent.wrench_source={source}")["metrics"]
    assert m["estimate_rms_force_n"] < 2.0 and m["estimate_rms_torque_nm"] < 0.2


@pytest.mark.parametrize(
    "mass,com",
    [("2.0", "0.03,-0.02,0.04"), pytest.param("3.0", "0.10,0.05,0.08", marks=pytest.mark.slow)],
)
def test_estimate_learns_an_unknown_load(tmp_path, mass, com):
    s = run(tmp_path, "estimate", "--set", f"load.mass={mass}", "--set", f"load.com={com}")
    m = s["metrics"]
    assert m["mass_error_frac"] <= 0.05 and m["com_error_frac"] <= 0.10
    assert m["converge_time_s"] <= 5.0
    assert abs(m["mass_estimated_kg"] - float(mass)) <= 0.05 * float(mass)


@pytest.mark.slow  # four 14 s runs
def test_mismatch_keeps_fig2_checks_and_ke_reduces_the_leak(tmp_path):
    s = run(tmp_path, "mismatch")
    m = s["metrics"]
    checked = {c["name"].split("/")[0] for c in s["checks"] if "/" in c["name"]}
    assert checked == {"minus20", "plus20"}  # the K_e-off runs are measured, not checked
    assert m["cross_drift_with_ke_m"] <= 0.005
    assert m["cross_drift_without_ke_m"] > 2 * m["cross_drift_with_ke_m"]
    assert [r["name"] for r in s["runs"]] == ["minus20", "plus20", "minus20_noke", "plus20_noke"]
    # its figure compares the four runs (a bar per run per push), not fig2's plot of the first
    import matplotlib.image

    image = matplotlib.image.imread(s["figure"])
    assert image.shape[1] > 1400 and s["figure"].endswith("mismatch.png")  # fig2's is 1210 px wide


def test_share_a_team_takes_over_an_unknown_load(tmp_path):
    s = run(tmp_path, "share", "--robots", "4")
    m = s["metrics"]
    assert m["share_sum_error_frac"] <= 0.05 and m["share_error_max_frac"] <= 0.05
    assert m["settle_time_s"] <= 5.0 and m["max_torque_step_nm"] <= 1.0
    assert m["load_final_offset_m"] < 0.002
    assert all(abs(a["estimate"]["mass"] - 2.0) < 0.1 for a in s["runs"][0]["agents"])


@pytest.mark.slow  # two 20 s runs of four robots
@pytest.mark.parametrize("scenario", ["leave_join", "leave_join_fixed"])
def test_leave_join_a_helper_leaves_and_joins_and_the_shares_follow(tmp_path, scenario):
    s = run(tmp_path, scenario)
    m = s["metrics"]
    assert m["leave_drop_m"] <= 0.03 and m["reshare_time_s"] <= 3.0 and m["reshare_error_max_frac"] <= 0.05
    assert m["join_time_s"] <= 5.0 and m["join_reshare_error_max_frac"] <= 0.05 and m["joined_share_kg"] > 0.5
    assert m["reshare_error_max_frac_frozen"] > 0.3  # the frozen team, measured beside it, is off
    assert [r["name"] for r in s["runs"]] == ["adaptive", "frozen"]
    assert s["switches"] == {"adaptive": [], "frozen": []}


@pytest.mark.slow  # three 7 s runs of four robots
@pytest.mark.parametrize("scenario", ["bump", "bump_fixed"])
def test_bump_the_team_rides_out_a_hit_on_a_post(tmp_path, scenario):
    s = run(tmp_path, scenario)
    m = s["metrics"]
    assert m["context_switches"] == 0 and m["torque_step_max_nm"] <= 1.0 and m["agent_limit_clamps"] == 0
    assert m["drift_after_release_m"] <= 0.01 and 0.15 <= m["speed_at_contact_mps"] <= 0.25
    assert m["contact_force_peak_n_free"] > m["contact_force_peak_n"]  # the free team hits harder
    assert [r["name"] for r in s["runs"]] == ["decoupled", "free", "amplify"]


@pytest.mark.slow  # a 14 s and a 7 s run per arm
@pytest.mark.parametrize("model", ["xarm7", "ur5", "kinova"])
def test_fig2_and_estimate_pass_on_each_arm(tmp_path, model):
    s = run(tmp_path, "fig2", "--set", f"robot.model={model}")
    assert s["team"][0]["model"] == model
    m = s["metrics"]
    assert m["yaw_remaining_frac"] >= 0.8 and m["pitch_remaining_frac"] <= 0.1
    e = run(tmp_path, "estimate", "--set", f"robot.model={model}")["metrics"]
    assert e["mass_error_frac"] <= 0.05 and e["com_error_frac"] <= 0.1
