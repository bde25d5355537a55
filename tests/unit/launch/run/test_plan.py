"""What the launcher hands out before a run: each agent's own configuration and the leader
script as wire messages."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from agents.process import read_config
from launch.run.plan import agent_configs, script_messages, write_agent_configs
from launch.scenarios.scenario import load_scenario
from physics_server.build import build_world
from swarm import protocol
from swarm.config_agent import AgentConfig
from swarm.config_tables import to_table


def configs(name: str, robots: int | None = None, sets=()):
    scn = load_scenario(name, robots=robots, sets=list(sets))
    world = build_world(scn.config)
    return scn, world, agent_configs(scn.config, world)


def test_each_agent_believes_its_share_of_the_load():
    scn, _, out = configs("hold", 4)
    assert [i for i, _ in out] == [0, 1, 2, 3]
    for _, a in out:
        assert isinstance(a, AgentConfig) and a.controller == "hold" and not a.mobile
        assert a.load.share_mass == pytest.approx(scn.config.load_mass / 4)
        np.testing.assert_allclose(a.load.share_com, 0.0, atol=1e-9)  # a symmetric team


def test_one_robot_believes_the_true_centre_of_mass():
    _, world, [(_, a)] = configs("hold", 1, ["load.com=0.03,-0.02,0.04"])
    lever = world.load_com() - world.hand_poses()[0, :3]
    assert np.linalg.norm(a.load.share_com) == pytest.approx(np.linalg.norm(lever))
    assert a.load.share_mass == pytest.approx(2.0)


def test_a_configured_share_and_the_share_modes_are_kept():
    _, _, out = configs("hold", 2, ["agent.share_mass=1.25", "agent.share_com=0,0,0.1"])
    assert all(a.load.share_mass == 1.25 and a.load.share_com == (0.0, 0.0, 0.1) for _, a in out)
    _, _, known = configs("carry", 2)
    assert all(a.load.estimation == "none" and a.load.share == "known" and a.mobile for _, a in known)
    _, _, estimate = configs("hold", 2, ["agent.share=estimate"])
    assert all(a.load.estimation == "share" for _, a in estimate)


def test_written_agent_configs_are_what_an_agent_reads(tmp_path):
    scn, _, out = configs("fig5", 4)
    paths = write_agent_configs(scn.config, tmp_path / "agents")
    assert sorted(paths) == [0, 1, 2, 3]
    for i, a in out:
        assert paths[i] == tmp_path / "agents" / f"agent{i}.json"
        data = json.loads(paths[i].read_text())
        assert data["id"] == i and data["world"] == scn.config.scenario.world
        assert data["agent"] == to_table(a)
        cfg, world, course = read_config(paths[i], [])
        assert cfg == a and world == scn.config.scenario.world and course is None
        tweaked, _, _ = read_config(paths[i], ["agent.t_th=2.0"])
        assert tweaked.switch.t_th == 2.0 and tweaked.load == a.load


def test_only_the_leaders_file_holds_the_course(tmp_path):
    """Issue 28: the course is the leader's alone. A helper's file has no course key, and no
    number of the course's waypoints or speed appears in it; the leader's file has the course,
    with where the load's reference point sits in its own TCP frame."""
    scn = load_scenario("course_fixed", 2, None, ["team.leader_robot=1"])
    paths = write_agent_configs(scn.config, tmp_path / "agents")
    course = scn.config.course
    leader = json.loads(paths[1].read_text())
    assert leader["course"]["waypoints"] == list(course.waypoints)
    _, _, read = read_config(paths[1], [])
    assert read is not None and read.waypoints == course.waypoints
    assert np.linalg.norm(read.ref_in_tcp) > 0.05  # the plate's centre, away from its grasp
    helper_text = paths[0].read_text()
    assert "course" not in json.loads(helper_text) and "course" not in helper_text
    assert "waypoints" not in helper_text and "cruise" not in helper_text
    assert read_config(paths[0], [])[2] is None


def test_script_messages_are_scheduled_leader_pushes():
    [msg] = script_messages(load_scenario("hold"))
    m = protocol.decode_leader(msg)
    assert (m.action, m.frame, m.start, m.duration, m.ramp) == ("push", "world", 0.5, 0.5, 0.05)
    np.testing.assert_array_equal(m.force, [10.0, 5.0, 0.0])
    [roll] = [protocol.decode_leader(x) for x in script_messages(load_scenario("fig3"))]
    assert roll.until_angle == pytest.approx(math.pi / 2) and roll.wobble_period == 4.0
    np.testing.assert_array_equal(roll.wobble, [0.0, 3.0, 3.0])
    assert script_messages(load_scenario("hold").without_script()) == []


@pytest.mark.parametrize("robots", [2, 6])
def test_per_robot_pushes_scale_with_the_team(robots):
    straight, turn = [
        protocol.decode_leader(x) for x in script_messages(load_scenario("carry", robots=robots))
    ]
    np.testing.assert_allclose(straight.force, [5.0 * robots, 0.0, 0.0])
    np.testing.assert_allclose(turn.torque, [0.0, 0.0, 1.0 * robots])
    assert turn.frame == "load" and turn.start == 5.0
