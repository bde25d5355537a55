"""The external course leader (issue 28, `team.leader = "external"`): the same path follower as a
leader robot's (swarm/path_follower.py), run on the ground truth, its wrench applied to the load
at the leader robot's grasp, which is then a helper like the others. It is the comparison for a
robot that leads through its own arm: the same forces, without an arm between them and the load.

Not knowing the team's context, it signals a turn (or a lift) for `signal_s` and then takes
that dimension as followed, as the robot leader does once its own switch is made.
"""

from __future__ import annotations

import math

import numpy as np

from swarm.config import CONTROL_PERIOD_S, SwarmConfig
from swarm.path_follower import Lead, PathFollower


class ExternalCourse:
    """The course's wrench on the load, tick by tick, from the ground truth."""

    def __init__(self, world, cfg: SwarmConfig):
        """Args:
        world: the server's world (physics_server/world.py).
        cfg: the run's configuration ([course], [team]).
        """
        self.world = world
        self.follower = PathFollower(cfg.course, CONTROL_PERIOD_S)
        self.start_s, self.signal_s = cfg.course.start_s, cfg.course.signal_s
        d, b = world.data, world.load_body
        self.p0 = d.xpos[b].copy()
        self.R0 = d.xmat[b].reshape(3, 3).copy()
        self.followed: set[str] = set()  # the dimensions it has signalled: followed from then on
        self.applied = np.zeros(6)  # [F; τ about the CoM], world: what it adds to xfrc_applied
        self.peak = np.zeros(2)  # |F| N and |τ| N·m at the reference point
        self.lead: Lead | None = None

    def update(self, t: float) -> np.ndarray:
        """Add this tick's course wrench to the load's `xfrc_applied`; returns it (about the CoM)."""
        if t < self.start_s:
            return self.applied
        d, b = self.world.data, self.world.load_body
        R = d.xmat[b].reshape(3, 3)
        R_rel = R @ self.R0.T
        yaw = math.atan2(R_rel[1, 0], R_rel[0, 0])
        twist = self.world.load_twist()  # the reference point's velocity, world
        f = self.follower
        if f.signal_t0 is not None and t - f.signal_t0 >= self.signal_s and f.signals:
            self.followed.add(f.signals[-1][1])  # its signal is done: the team follows it from here
        holds = {"holds_yaw": "yaw" not in self.followed, "holds_z": "z" not in self.followed}
        lead = f.step(t, d.xpos[b] - self.p0, yaw, twist[:3], float(twist[5]), **holds)
        self.lead = lead
        force, torque = lead.wrench[:3], lead.wrench[3:]
        self.peak = np.maximum(self.peak, [np.linalg.norm(force), np.linalg.norm(torque)])
        about_com = torque + np.cross(d.xpos[b] - d.xipos[b], force)
        self.applied = np.concatenate([force, about_com])
        d.xfrc_applied[b] += self.applied
        return self.applied
