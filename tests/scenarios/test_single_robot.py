"""The paper's single-robot experiments (§6.1–6.2: Figs. 2–4, the load estimate) and their
variants as scenarios, in-process (the same messages as over processes), with their checks.
tests/system/test_scenarios.py runs fig2 over real processes end to end."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import passed, play


def test_fig4_switches_once_on_the_signal(tmp_path):
    s = passed(play(tmp_path, "fig4"))
    m = s["metrics"]
    assert m["false_switches"] == 0 and m["robots_switched"] == 1
    assert 1.5 <= m["switch_delay_s"] <= 2.0
    assert m["roll_rejected_max_deg"] <= 2 and m["max_torque_step_nm"] <= 1 + 1e-9
    assert m["key_turn_deg"] >= 80
    (switch,) = s["switches"]["run"]
    assert switch["cause"] == "roll" and (switch["from"], switch["to"]) == (0, 1)
    assert switch["robot"] == 0 and switch["t"] > 14.0


def test_fig3_decoupled_rolls_without_moving_off_axis(tmp_path):
    s = passed(play(tmp_path, "fig3"))
    m = s["metrics"]
    assert m["roll_decoupled_deg"] >= 80
    assert m["offaxis_decoupled_m"] <= 0.01
    assert m["offaxis_decoupled_m"] <= m["offaxis_free_m"] / 5
    assert [r["name"] for r in s["runs"]] == ["decoupled", "free"]


@pytest.mark.slow  # fig2 again, with the other wrench source
def test_fig2_with_the_momentum_observer(tmp_path):
    m = passed(play(tmp_path, "fig2", "agent.wrench_source=joint"))["metrics"]
    assert m["estimate_rms_force_n"] < 2.0 and m["estimate_rms_torque_nm"] < 0.2


@pytest.mark.parametrize(
    "mass,com",
    [("2.0", "0.03,-0.02,0.04"), pytest.param("3.0", "0.10,0.05,0.08", marks=pytest.mark.slow)],
)
def test_estimate_learns_an_unknown_load(tmp_path, mass, com):
    m = passed(play(tmp_path, "estimate", f"load.mass={mass}", f"load.com={com}"))["metrics"]
    assert m["mass_error_frac"] <= 0.05 and m["com_error_frac"] <= 0.10
    assert m["converge_time_s"] <= 5.0
    assert abs(m["mass_estimated_kg"] - float(mass)) <= 0.05 * float(mass)


@pytest.mark.slow  # four 14 s runs
def test_mismatch_keeps_fig2_checks_and_ke_reduces_the_leak(tmp_path):
    s = passed(play(tmp_path, "mismatch"))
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


@pytest.mark.slow  # a 14 s and a 7 s run per arm
@pytest.mark.parametrize("model", ["xarm7", "ur5", "kinova"])
def test_fig2_and_estimate_pass_on_each_arm(tmp_path, model):
    s = passed(play(tmp_path, "fig2", f"robot.model={model}"))
    assert s["team"][0]["model"] == model
    m = s["metrics"]
    assert m["yaw_remaining_frac"] >= 0.8 and m["pitch_remaining_frac"] <= 0.1
    e = passed(play(tmp_path / "e", "estimate", f"robot.model={model}"))["metrics"]
    assert e["mass_error_frac"] <= 0.05 and e["com_error_frac"] <= 0.1


@pytest.mark.slow  # a whole fig4 recorded, then replayed tick by tick
def test_fig4s_null_basis_is_smooth_between_switches_and_rechosen_at_one():
    """Along a real fig4 run (replayed), Z changes by a small amount per tick except at the
    context switch, where it is re-chosen for the new task."""
    from agents.agent import Agent
    from launch.bench.controller import record_messages
    from swarm import protocol

    config, messages = record_messages("fig4")
    agent = Agent(0, config)
    prev, steps, switched_at = None, [], []
    for k, payload in enumerate(messages):
        agent.step(protocol.decode_sensors(payload))
        Z = agent.law.basis.Z.copy()
        if prev is not None:
            if Z.shape != prev.shape:
                switched_at.append(k)
            else:
                steps.append(np.abs(Z - prev).max())
        prev = Z
    assert len(switched_at) == 1 and len(agent.law.switches) == 1
    assert max(steps) < 0.01  # per 1 ms tick
    assert np.percentile(steps, 99) < 1e-3
