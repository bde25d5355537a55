"""Issue 28's course, in-process with its checks: a robot of a team on mobile bases leads the
beam through a gate, turns it at a corner, signals a lift, and carries it along a corridor to
the goal; and the same course pushed from outside, at its grasp (the comparison)."""

from __future__ import annotations

import pytest
from conftest import passed, play


@pytest.mark.slow  # 80 s of sim time, four robots
def test_course_four_robots_reach_the_goal_between_the_posts(tmp_path):
    s = passed(play(tmp_path, "course", robots=4))
    m = s["metrics"]
    assert m["reached"] == 1 and m["goal_error_m"] <= 0.05 and m["goal_error_deg"] <= 5
    assert m["path_error_max_m"] <= 0.05 and m["clearance_min_m"] > 0 and m["contact_force_peak_n"] == 0
    assert m["time_ratio"] <= 1.5
    assert m["signals"] == 1 and m["switches_at_signals"] == 3 and m["switches_elsewhere"] == 0


@pytest.mark.slow  # 16 s of sim time; the robot-led course_fixed runs over processes by default
def test_course_fixed_pushed_from_outside_at_the_leaders_grasp(tmp_path):
    """The comparison: the same follower in the server, on the ground truth (issue 28). It
    keeps the team's context as a leader robot does: one signal for the turn, the helper (both
    robots, now) switching at it."""
    s = passed(play(tmp_path, "course_fixed", "team.leader=external"))
    m = s["metrics"]
    assert m["reached"] == 1 and m["path_error_max_m"] <= 0.01
    assert m["signals"] == 1 and m["switches_at_signals"] == 2 and m["switches_elsewhere"] == 0
    assert 0 < m["leader_peak_torque_nm"] <= 50 and 0 < m["leader_peak_force_n"] <= 200


@pytest.mark.slow  # 80 s of sim time, four different arms
def test_course_a_mixed_team_led_by_its_ur5(tmp_path):
    """Issue 28 with the mixed team: a UR5 leads a Panda, an xArm7 and a Kinova along the course."""
    sets = ("robots.models=panda,xarm7,ur5,kinova", "team.leader_robot=2")
    s = passed(play(tmp_path, "course", *sets, robots=4))
    m = s["metrics"]
    assert m["reached"] == 1 and m["path_error_max_m"] <= 0.05 and m["clearance_min_m"] > 0
    assert m["signals"] == 1 and m["switches_at_signals"] == 3 and m["switches_elsewhere"] == 0
