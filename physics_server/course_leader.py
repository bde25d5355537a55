"""The external course leader (issue 28, `team.leader = "external"`): the same path follower as a
leader robot's (swarm/path_follower.py), run on the ground truth, its wrench applied to the load
at the leader robot's grasp, which is then a helper like the others. It is the comparison for a
robot that leads through its own arm: the same forces, without an arm between them and the load.

It keeps the team's context as a leader robot keeps its own: the first of `agent.contexts` at
the start, and after each signal (held `signal_s`) the next context that follows the signalled
dimension, as the helpers' rule picks it.
"""

from __future__ import annotations

import numpy as np

from swarm.config import CONTROL_PERIOD_S, SwarmConfig
from swarm.config_agent import DIMENSIONS, next_context
from swarm.path_follower import Lead, PathFollower, yaw_change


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
        self.contexts = cfg.agent.switch.context_vectors
        self.context = 0  # the team's context, as a leader robot's own law would have it
        self.signals_done = 0
        self.applied = np.zeros(6)  # [F; τ about the CoM], world: what it adds to xfrc_applied
        self.peak = np.zeros(2)  # |F| N and |τ| N·m at the reference point
        self.lead: Lead | None = None

    def update(self, t: float) -> np.ndarray:
        """Add this tick's course wrench to the load's `xfrc_applied`; returns it (about the CoM)."""
        if t < self.start_s:
            return self.applied
        d, b = self.world.data, self.world.load_body
        yaw = yaw_change(d.xmat[b].reshape(3, 3), self.R0)
        twist = self.world.load_twist()  # the reference point's velocity, world
        f = self.follower
        if (
            f.signal_t0 is not None
            and t - f.signal_t0 >= self.signal_s
            and len(f.signals) > self.signals_done
        ):
            self.signals_done = len(f.signals)  # its signal is done: the team's next context
            target = next_context(self.contexts, self.context, DIMENSIONS.index(f.signals[-1][1]))
            self.context = self.context if target is None else target
        ctx = self.contexts[self.context]
        lead = f.step(
            t,
            d.xpos[b] - self.p0,
            yaw,
            twist[:3],
            float(twist[5]),
            holds_yaw=ctx[5] == 0,
            holds_z=ctx[2] == 0,
        )
        self.lead = lead
        force, torque = lead.wrench[:3], lead.wrench[3:]
        self.peak = np.maximum(self.peak, [np.linalg.norm(force), np.linalg.norm(torque)])
        about_com = torque + np.cross(d.xpos[b] - d.xipos[b], force)
        self.applied = np.concatenate([force, about_com])
        d.xfrc_applied[b] += self.applied
        return self.applied

    def report(self) -> dict:
        """Its account, as a leader robot gives its own: its signals and its peak push."""
        return self.follower.account(self.peak) | {"done": bool(self.lead.done) if self.lead else False}
