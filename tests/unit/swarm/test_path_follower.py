"""swarm/path_follower.py alone, on a model team: a load of mass m whose helpers resist with a
viscous damping b (the steady push for a speed v is b v: what the follower must learn), and
hold its yaw with a stiffness until they switch (paper §4.4: a wrench above w_th held past t_th).
A straight line, a turn with its signal, the end, and the bound."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm.config_course import CourseConfig
from swarm.path_follower import PathFollower

DT = 1e-3


class ModelTeam:
    """A planar load: m v̇ = F − b v, I ω̇ = τ − b_w ω − k_hold ψ_held (while yaw is held; the
    held yaw springs back to where the hold began). Helpers switch when the torque they share
    (their `share` of the resisted moment) stays above `w_th` for `t_th`."""

    def __init__(
        self, m=20.0, b=120.0, inertia=4.0, b_w=20.0, k_hold=300.0, share=0.25, w_th=0.5, t_th=1.5, lever=0.0
    ):
        self.m, self.b, self.inertia, self.b_w, self.k_hold = m, b, inertia, b_w, k_hold
        self.lever = lever  # m: a push off the centre leaves a moment lever × |F| on the load
        self.share, self.w_th, self.t_th = share, w_th, t_th
        self.p, self.v = np.zeros(3), np.zeros(3)
        self.yaw = self.w = 0.0
        self.held, self.yaw_hold = True, 0.0
        self.timer = 0.0
        self.switched_at: list[float] = []

    def step(self, t: float, wrench: np.ndarray) -> None:
        f, tz = wrench[:3], float(wrench[5])
        self.v += DT * (f - self.b * self.v) / self.m
        self.p += DT * self.v
        resisted = self.k_hold * (self.yaw - self.yaw_hold) if self.held else 0.0
        moment = tz + self.lever * float(np.linalg.norm(f[:2]))
        self.w += DT * (moment - self.b_w * self.w - resisted) / self.inertia
        self.yaw += DT * self.w
        felt = abs(resisted) * self.share if self.held else 0.0  # each helper's share of the hold
        self.timer = self.timer + DT if felt > self.w_th else 0.0
        if self.held and self.timer > self.t_th:
            self.held = False
            self.switched_at.append(t)


def run(course: CourseConfig, team: ModelTeam, seconds: float, leader_holds=None):
    """Follow `course` for `seconds`; the follower believes yaw is held while `leader_holds(t)`
    (default: while the team holds it). Returns the leads and the team's path."""
    f = PathFollower(course, DT)
    leads, path = [], []
    for k in range(int(seconds / DT)):
        t = k * DT
        holds = team.held if leader_holds is None else leader_holds(t, f)
        lead = f.step(t, team.p.copy(), team.yaw, team.v.copy(), team.w, holds)
        team.step(t, lead.wrench)
        leads.append(lead)
        path.append(np.r_[team.p[:2], team.yaw])
    return f, leads, np.array(path)


def test_a_straight_line_at_cruise_speed_and_a_stop_at_its_end():
    course = CourseConfig(waypoints=(1.0, 0.0, 0.0, 0.0), cruise_speed=0.1, accel=0.1)
    team = ModelTeam()
    f, leads, path = run(course, team, 16.0)
    speed = np.linalg.norm(np.diff(path[:, :2], axis=0), axis=1) / DT
    cruising = speed[int(5 / DT) : int(8 / DT)]
    assert abs(cruising.mean() - 0.1) < 0.01  # the team's damping learnt: it cruises at 0.1 m/s
    assert np.abs(path[:, 1]).max() < 0.005  # on the line
    assert leads[-1].done and leads[-1].phase == "goal"
    assert abs(path[-1, 0] - 1.0) < course.goal_tol_m
    assert f.b_move == pytest.approx(team.b, rel=0.25)  # what it learnt is the team's damping


def test_a_turn_on_the_spot_is_signalled_first_then_turned():
    """The team holds yaw: the follower holds the signal torque past t_th, the model team
    switches, and only then does the load turn, to its waypoint's heading."""
    course = CourseConfig(
        waypoints=(0.3, 0.0, 0.0, 0.0, 0.3, 0.0, 90.0, 0.0), signal_torque=3.0, signal_s=2.2,
        turn_rate_deg_s=15.0, cruise_speed=0.1,
    )  # fmt: skip
    team = ModelTeam()
    f, leads, path = run(course, team, 25.0)
    [(t_sig, dim)] = f.signals
    assert dim == "yaw"
    [t_switch] = team.switched_at
    assert t_sig + team.t_th <= t_switch <= t_sig + team.t_th + 0.5  # the ramp, then t_th
    k = int(t_sig / DT)
    before = path[k + int(1.0 / DT), 2]
    assert abs(before) < math.radians(2)  # held: the signal does not turn it
    assert abs(path[-1, 2] - math.pi / 2) < math.radians(course.goal_tol_deg)
    assert leads[-1].done
    assert np.linalg.norm(path[-1, :2] - [0.3, 0.0]) < course.goal_tol_m


def test_no_signal_where_yaw_is_followed_already():
    course = CourseConfig(waypoints=(0.0, 0.0, 30.0, 0.0), turn_rate_deg_s=15.0)
    team = ModelTeam()
    team.held = False
    f, leads, path = run(course, team, 8.0)
    assert f.signals == [] and team.switched_at == []
    assert abs(path[-1, 2] - math.radians(30)) < math.radians(course.goal_tol_deg)


def test_the_heading_hold_keeps_a_moving_team_below_its_threshold():
    """A push off the load's centre leaves a moment on it (here 0.5 m × |F|, as the leader at a
    beam's side): the leader's heading hold takes it up, so the helpers, who resist what is
    left, never switch on a straight line. Without the hold (a bound near zero) they do."""
    course = CourseConfig(waypoints=(1.0, 0.0, 0.0, 0.0), cruise_speed=0.1)
    team = ModelTeam(lever=0.5)
    _, leads, path = run(course, team, 14.0)
    assert team.switched_at == []
    assert all(lead.signal is None for lead in leads)
    assert np.abs(path[:, 2]).max() < math.radians(1.0)
    weak = ModelTeam(lever=0.5)
    run(CourseConfig(waypoints=(1.0, 0.0, 0.0, 0.0), cruise_speed=0.1, heading_torque_max=0.01), weak, 14.0)
    assert len(weak.switched_at) == 1


def test_the_wrench_stays_within_its_bounds():
    course = CourseConfig(
        waypoints=(5.0, 0.0, 0.0, 0.0, 5.0, 0.0, 180.0, 0.0), max_force=7.0, max_torque=2.0, signal_torque=5.0
    )
    team = ModelTeam(b=400.0)  # a heavy team: the follower asks more than it may give
    _, leads, _ = run(course, team, 20.0)
    w = np.array([lead.wrench for lead in leads])
    assert np.linalg.norm(w[:, :3], axis=1).max() <= 7.0 + 1e-9
    assert np.linalg.norm(w[:, 3:], axis=1).max() <= 2.0 + 1e-9
    assert np.linalg.norm(w[:, :3], axis=1).max() > 6.9  # it did need the bound
