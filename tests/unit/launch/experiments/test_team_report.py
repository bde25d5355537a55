"""Each robot's own figures after a run (`experiments.team_report`) and the table a mixed team
prints (`text.team_lines`)."""

from __future__ import annotations

import json

import pytest

from launch.experiments import team_report
from launch.run.inprocess import run_inprocess
from launch.run.runner import load_run
from launch.run.text import team_lines
from launch.scenarios.scenario import load_scenario
from swarm import record_format as fmt

MIXED = "panda,xarm7,ur5,kinova"


@pytest.fixture(scope="module")
def carried(tmp_path_factory):
    out = tmp_path_factory.mktemp("carry")
    scn = load_scenario("carry", sets=[f"robots.models={MIXED}", "scenario.duration=1.0"])
    sim, _, telemetry = run_inprocess(scn, 0, record=out / fmt.RECORD_FILE)
    (out / "server.json").write_text(json.dumps(sim.stats() | {"wall_time_s": 1.0, "rtf": 1.0}))
    (out / "agents").mkdir()
    for i, t in enumerate(telemetry):
        (out / "agents" / f"agent{i}.stats.json").write_text(json.dumps(t.stats()))
    return load_run(out, scn)


def test_each_robot_reports_its_arm_what_it_carried_and_its_internal_force(carried):
    team = team_report([carried])
    assert [r["model"] for r in team] == MIXED.split(",")
    for r in team:  # an 8 kg beam on four grasps, each given its share (agent.share = known)
        assert r["carried_kg"] == pytest.approx(2.0, abs=0.1)
        assert r["believed_kg"] is None
        assert 0 <= r["internal_force_rms_n"] < 5.0
        assert r["first_switch_s"] is None and r["switch_offset_s"] is None


def test_a_mixed_team_prints_a_line_per_robot_and_one_arm_nothing(carried):
    team = team_report([carried])
    lines = team_lines(team)
    assert len(lines) == 5 and "robot  arm" in lines[0]
    assert "kinova" in lines[4] and "given" in lines[4] and "—" in lines[4]
    assert team_lines([dict(r, model="panda") for r in team]) == []
    estimated = [dict(r, believed_kg=1.5, first_switch_s=12.0, switch_offset_s=0.02) for r in team]
    assert "1.50 kg" in team_lines(estimated)[1] and "12.000 s (+0.020 s)" in team_lines(estimated)[1]
