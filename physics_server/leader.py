"""The leader's wrench on the load: ramped pushes at a point, turned into `xfrc_applied`.

`xfrc_applied` acts about the body's centre of mass, so a force F at point p adds (p − c) × F
to the torque. A new push or a release blends linearly from the wrench applied at that moment
over its ramp, so the wrench never steps (a step makes controller torques jump past the
1 N·m/tick limit, docs/control-law.md).
"""

from __future__ import annotations

import mujoco
import numpy as np

from physics_server.world import World
from swarm.protocol import LeaderPush

WOBBLE_PHASES = np.array([0.0, np.pi / 2, np.pi])


class LeaderWrench:
    def __init__(self, world: World):
        self.world = world
        self.pending: list[LeaderPush] = []  # pushes scheduled for a later sim time
        self.push: LeaderPush | None = None  # the active target
        self.t0 = 0.0
        self.from_wrench = np.zeros(6)
        self.applied = np.zeros(6)  # [force, torque about the CoM], world frame
        self.onset_quat = np.array([1.0, 0, 0, 0])

    def submit(self, msg: LeaderPush, now: float) -> None:
        """Accept a decoded leader message; it takes effect at `start` (or now)."""
        start = msg.start if msg.start >= 0 else now
        self.pending.append(msg._replace(start=max(start, now)))
        self.pending.sort(key=lambda m: m.start)

    def _target(self, msg: LeaderPush, t: float) -> np.ndarray:
        """The full wrench of `msg` about the load's CoM in the world frame, right now."""
        d, b = self.world.data, self.world.load_body
        if msg.action == "release":
            return np.zeros(6)
        R = d.xmat[b].reshape(3, 3)
        f, tq = msg.force, msg.torque
        if msg.wobble.any():
            phase = 2 * np.pi * (t - msg.start) / msg.wobble_period + WOBBLE_PHASES
            f = f + msg.wobble * np.sin(phase)
        if msg.frame == "load":
            f, tq = R @ f, R @ tq
        point = d.xpos[b] + R @ msg.point
        return np.concatenate([f, tq + np.cross(point - d.xipos[b], f)])

    def _turned(self, p: LeaderPush) -> bool:
        """Has the load turned `until_angle` about the push's torque axis since its onset?"""
        axis = p.torque / (np.linalg.norm(p.torque) or 1.0)
        if p.frame == "load":
            R0 = np.empty(9)
            mujoco.mju_quat2Mat(R0, self.onset_quat)
            axis = R0.reshape(3, 3) @ axis
        dq = np.empty(4)
        mujoco.mju_mulQuat(
            dq, self.world.data.xquat[self.world.load_body], self.onset_quat * np.array([1, -1, -1, -1])
        )
        rot = np.empty(3)
        mujoco.mju_quat2Vel(rot, dq, 1.0)  # rotation vector of R_now R_onsetᵀ (world frame)
        return float(rot @ axis) >= p.until_angle

    def update(self, t: float) -> None:
        """Set the load's `xfrc_applied` for sim time t."""
        while self.pending and self.pending[0].start <= t + 1e-12:
            self.from_wrench = self.applied.copy()
            self.push = self.pending.pop(0)
            self.t0 = self.push.start
            self.onset_quat = self.world.data.xquat[self.world.load_body].copy()
        p = self.push
        if p is not None and p.action == "push" and p.until_angle > 0 and self._turned(p):
            p = self.push = p._replace(duration=t - self.t0)  # turned far enough: release now
        if p is not None and t - self.t0 >= p.duration:
            # the push is over: release from whatever is applied now (it may still be ramping)
            self.from_wrench = self.applied.copy()
            self.t0 += p.duration
            p = self.push = p._replace(action="release", duration=float("inf"))
        w = np.zeros(6)
        if p is not None:
            s = min(1.0, (t - self.t0) / max(p.ramp, 1e-9))
            w = (1 - s) * self.from_wrench + s * self._target(p, t)
            if s >= 1.0 and p.action == "release":
                self.push = None
        self.applied = w
        self.world.data.xfrc_applied[self.world.load_body] = w
