"""The leader's wrench on the load: ramped pushes at a point, turned into `xfrc_applied`.

`xfrc_applied` acts about the body's centre of mass, so a force F at point p adds (p − c) × F
to the torque. A new push or a release blends linearly from the wrench applied at that moment
over its ramp, so the wrench never steps (a step makes controller torques jump past the
1 N·m/tick limit, NOTES §2).
"""

from __future__ import annotations

import numpy as np

from physics_server.world import World


class LeaderWrench:
    def __init__(self, world: World):
        self.world = world
        self.pending: list[dict] = []   # pushes scheduled for a later sim time
        self.push: dict | None = None   # the active target
        self.t0 = 0.0
        self.from_wrench = np.zeros(6)
        self.applied = np.zeros(6)      # [force, torque about the CoM], world frame

    def submit(self, msg: dict, now: float) -> None:
        """Accept a decoded leader message; it takes effect at `start` (or now)."""
        start = msg["start"] if msg["start"] >= 0 else now
        self.pending.append(dict(msg, start=max(start, now)))
        self.pending.sort(key=lambda m: m["start"])

    def _target(self, msg: dict) -> np.ndarray:
        """The full wrench of `msg` about the load's CoM in the world frame, right now."""
        d, b = self.world.data, self.world.load_body
        if msg["action"] == "release":
            return np.zeros(6)
        R = d.xmat[b].reshape(3, 3)
        f, tq = msg["force"], msg["torque"]
        if msg["frame"] == "load":
            f, tq = R @ f, R @ tq
        point = d.xpos[b] + R @ msg["point"]
        return np.concatenate([f, tq + np.cross(point - d.xipos[b], f)])

    def update(self, t: float) -> None:
        """Set the load's `xfrc_applied` for sim time t."""
        while self.pending and self.pending[0]["start"] <= t + 1e-12:
            self.from_wrench = self.applied.copy()
            self.push = self.pending.pop(0)
            self.t0 = self.push["start"]
        p = self.push
        if p is not None and t - self.t0 >= p["duration"]:
            # the push is over: release from whatever is applied now (it may still be ramping)
            self.from_wrench = self.applied.copy()
            self.t0 += p["duration"]
            p = self.push = dict(p, action="release", duration=float("inf"))
        w = np.zeros(6)
        if p is not None:
            s = min(1.0, (t - self.t0) / max(p["ramp"], 1e-9))
            w = (1 - s) * self.from_wrench + s * self._target(p)
            if s >= 1.0 and p["action"] == "release":
                self.push = None
        self.applied = w
        self.world.data.xfrc_applied[self.world.load_body] = w
