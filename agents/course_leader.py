"""A robot that leads (issue 28): it knows the course, and pushes the load along it through its
own hand, knowing only what its own sensors tell it.

The load is rigidly held, so the leader knows its reference point from its own TCP pose: the
point sits at `course.ref_in_tcp` in the TCP frame. Its TCP in the shared heading frame comes
from its arm's kinematics, its base's odometry (counted in its start frame) and its heading
(the compass): with h the heading and h0 = h − odometry yaw the heading at the start,

    p_tcp = Rz(h0) [x, y, 0]_odom + Rz(h) base_p_tcp,    R_tcp = Rz(h) base_R_tcp.

The path follower (swarm/path_follower.py) turns that into a wrench at the reference point,
which is moved to the TCP (τ_tcp = τ + (p_ref − p_tcp) × F) and turned into base axes. The
agent adds Jᵀ of it to its law's torque, and adds the same wrench to the estimate its law and
its switch rule read: its hand feels its own push back from the load (ŵ ≈ −F), and without the
correction it would follow that reaction and cancel its own push. With it, the leader is a
helper whose hand is pushed by the course: it damps and assists as its helpers do, and its
switch rule would see its own push's residuals, so it does not switch by that rule: when its
signal has lasted `signal_s`, it switches itself (it knows the team will).
"""

from __future__ import annotations

import math

import numpy as np

from agents.model import RobotModel
from swarm.config_course import CourseConfig
from swarm.messages import SensorReading
from swarm.path_follower import Lead, PathFollower, yaw_change


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class CourseLeader:
    """The course's wrench at this robot's TCP, tick by tick."""

    def __init__(self, course: CourseConfig, dt: float):
        """Args:
        course: the course (only the leader's config holds one).
        dt: the control period (s).
        """
        self.follower = PathFollower(course, dt)
        self.signal_s = course.signal_s
        self.r = np.asarray(course.ref_in_tcp, dtype=float)
        self.p0: np.ndarray | None = None  # the reference point's start (shared axes)
        self.R0: np.ndarray | None = None  # the TCP's start orientation (shared axes)
        self.base_wrench = np.zeros(6)  # the last wrench at the TCP, base axes (what the arm adds)
        self.lead: Lead | None = None
        self.applied_peak = np.zeros(2)  # |force| N and |torque| N·m at the reference point, peaks
        self.done_t: float | None = None  # when it first stood at the goal, within its tolerances
        self.start_s = course.start_s  # s of sim time: it sets off
        self.R_h = np.eye(3)  # this tick's heading rotation, base → shared axes

    def reference(
        self, model: RobotModel, s: SensorReading
    ) -> tuple[np.ndarray, float, np.ndarray, float, np.ndarray]:
        """The reference point now: position and yaw relative to its start, velocity and yaw
        rate (shared axes), and the TCP's position (shared axes, for the moment's lever). Keeps
        this tick's heading rotation for `update`."""
        h = float(s.heading)
        h0 = h - float(s.base[2])
        self.R_h = R_h = _rz(h)
        p_tcp = _rz(h0) @ np.array([s.base[0], s.base[1], 0.0]) + R_h @ model.base_p_tcp
        R_tcp = R_h @ model.base_R_tcp
        lever = R_tcp @ self.r
        p_ref = p_tcp + lever
        if self.p0 is None:
            self.p0, self.R0 = p_ref.copy(), R_tcp.copy()
        assert self.R0 is not None
        yaw = yaw_change(R_tcp, self.R0)
        twist = model.world_v_tcp
        w = R_h @ twist[3:]
        v = R_h @ twist[:3] + np.cross(w, lever)
        return p_ref - self.p0, yaw, v, float(w[2]), p_tcp

    def update(
        self, model: RobotModel, s: SensorReading, holds_yaw: bool, holds_z: bool = True
    ) -> np.ndarray:
        """The course's wrench at the TCP this tick, [F; τ] in base axes (the arm applies it)."""
        p, yaw, v, wz, p_tcp = self.reference(model, s)
        assert self.p0 is not None
        lead = self.follower.step(s.t, p, yaw, v, wz, holds_yaw, holds_z)
        self.lead = lead
        if lead.done and self.done_t is None:
            self.done_t = float(s.t)
        f, tq = lead.wrench[:3], lead.wrench[3:]
        self.applied_peak = np.maximum(self.applied_peak, [np.linalg.norm(f), np.linalg.norm(tq)])
        lever = (p + self.p0) - p_tcp  # from the TCP to the reference point
        tq_tcp = tq + np.cross(lever, f)
        R_bh = self.R_h.T
        self.base_wrench = np.concatenate([R_bh @ f, R_bh @ tq_tcp])
        return self.base_wrench

    def report(self) -> dict[str, object]:
        """Its own account: when it signalled, the peak of its push (at the reference point),
        and where the course stood at the end."""
        lead = self.lead
        return self.follower.account(self.applied_peak) | {
            "segment": lead.segment if lead is not None else 0,
            "phase": lead.phase if lead is not None else "start",
            "done": bool(lead.done) if lead is not None else False,
            "done_t": self.done_t,
        }

    def wants_switch(self, t: float) -> str | None:
        """The dimension to switch its own law to follow: its signal has lasted `signal_s`."""
        lead, f = self.lead, self.follower
        if lead is None or lead.signal is None or f.signal_t0 is None:
            return None
        return lead.signal if t - f.signal_t0 >= self.signal_s else None
