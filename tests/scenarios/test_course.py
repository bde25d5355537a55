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
