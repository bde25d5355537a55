"""The leader's wrench on the load: ramped pushes at a point, turned into `xfrc_applied`.

`xfrc_applied` acts about the body's centre of mass, so a force F at point p adds (p − c) × F
to the torque. A new push or a release blends linearly from the wrench applied at that moment
over its ramp, so the wrench never steps (a step makes controller torques jump past the
1 N·m/tick limit, docs/control-law.md).

The server checks each push's worst case against `LeaderLimits` before it is scheduled
(`physics_server/leader_limits.py::check_leader_limits`). As a last guard, `update` scales the
applied wrench down whenever its force or its moment about the CoM would still exceed
`max_force` or `max_torque`, and counts it (`clamps`). A blend of two wrenches within the limits
is within them too, so the guard only acts on a push that was not checked, or on a load whose
geometry changed after the check. Leader messages are also rate-limited (`TokenBucket`), and the
first `ERROR_LINES` rejections are kept as lines (`errors`), the rest only counted.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import mujoco
import numpy as np

from physics_server.world import World
from swarm.config import LeaderLimits
from swarm.messages import LeaderPush

WOBBLE_PHASES = np.array([0.0, np.pi / 2, np.pi])
ERROR_LINES = 10  # rejected leader messages whose one-line error is kept; the rest are counted
GUARD_TOLERANCE = 1e-9  # relative: rounding-level excess over a limit that the guard lets pass


def _norms(w: np.ndarray) -> tuple[float, float]:
    """|force| and |moment| of a wrench (plain floats: this runs every tick)."""
    a = w.tolist()
    return math.hypot(a[0], a[1], a[2]), math.hypot(a[3], a[4], a[5])


def _guard_scale(f: float, m: float, max_force: float, max_torque: float) -> float:
    """The factor (≤ 1) that brings |force| `f` and |moment| `m` within the limits; 0 if either
    is not finite."""
    if not (math.isfinite(f) and math.isfinite(m)):
        return 0.0
    s = 1.0
    if f > max_force * (1 + GUARD_TOLERANCE):
        s = max_force / f
    if m > max_torque * (1 + GUARD_TOLERANCE):
        s = min(s, max_torque / m)
    return s


def clamp_wrench(w: np.ndarray, max_force: float, max_torque: float) -> tuple[np.ndarray, bool]:
    """`w` ([force, moment about the CoM]) scaled down as a whole, so that |force| ≤ `max_force`
    and |moment| ≤ `max_torque` (to `GUARD_TOLERANCE`); a non-finite wrench becomes zero.
    Returns the wrench and whether it was changed. Scaling both parts by one factor keeps the
    direction and the point of the push."""
    s = _guard_scale(*_norms(w), max_force, max_torque)
    if s >= 1.0:
        return w, False
    return (w * s if s > 0 else np.zeros(6)), True


class TokenBucket:
    """Admits on average `rate` events per second of `clock` time, in bursts of up to `burst`:
    over any span of T seconds at most `burst + rate·T`. It starts full; a clock that goes back
    (a world reset) refills nothing."""

    def __init__(self, clock: Callable[[], float]):
        self.clock = clock
        self.tokens = 0.0
        self.last: float | None = None  # clock time of the last call

    def take(self, rate: float, burst: float) -> bool:
        """Take one token if there is one."""
        now = self.clock()
        if self.last is None:
            tokens = float(burst)
        else:
            tokens = min(float(burst), self.tokens + max(0.0, now - self.last) * rate)
        self.last = now
        ok = tokens >= 1.0
        self.tokens = tokens - 1.0 if ok else tokens
        return ok


class LeaderWrench:
    def __init__(
        self, world: World, limits: LeaderLimits | None = None, clock: Callable[[], float] | None = None
    ):
        """Args:
        world: the world whose load is pushed.
        limits: the per-tick guard's limits until a push is submitted with its own.
        clock: the rate limit's clock (default: sim time, `world.data.time`).
        """
        self.world = world
        self.limits = LeaderLimits() if limits is None else limits
        self.pending: list[LeaderPush] = []  # pushes scheduled for a later sim time
        self.push: LeaderPush | None = None  # the active target
        self.t0 = 0.0
        self.from_wrench = np.zeros(6)
        self.applied = np.zeros(6)  # [force, torque about the CoM], world frame
        self.onset_quat = np.array([1.0, 0, 0, 0])
        self.rate = TokenBucket(clock if clock is not None else (lambda: float(world.data.time)))
        self.clamps = 0  # ticks at which the guard scaled the applied wrench down
        self.peak = (0.0, 0.0)  # the largest applied |force| (N) and |moment about the CoM| (N·m)
        self.errors: list[str] = []  # the first ERROR_LINES rejections' one-line errors
        self.error_count = 0  # every rejected leader message

    def reject(self, line: str) -> str:
        """Note a rejected leader message: count it, keep its line if among the first few."""
        self.error_count += 1
        if len(self.errors) < ERROR_LINES:
            self.errors.append(line)
        return line

    def schedule_end(self, now: float) -> float:
        """When everything scheduled has ended (sim time): the last push's onset plus its
        duration (inf for a push until released); `now` if nothing is scheduled."""
        if self.pending:
            last = self.pending[-1]
            return max(now, last.start if last.action == "release" else last.start + last.duration)
        p = self.push
        if p is None or p.action == "release":
            return now
        return max(now, self.t0 + p.duration)

    def submit(self, msg: LeaderPush, now: float, limits: LeaderLimits | None = None) -> float:
        """Accept a decoded leader message; it takes effect at `start` (or now), or, if queued,
        once everything scheduled before it has ended. `limits` (the ones it was checked
        against) become the per-tick guard's. Returns when it takes effect (sim time)."""
        if limits is not None:
            self.limits = limits
        start = msg.start if msg.start >= 0 else now
        if msg.queued:
            start = max(start, self.schedule_end(now))
        start = max(start, now)
        self.pending.append(msg._replace(start=start))
        self.pending.sort(key=lambda m: m.start)
        return start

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

    def point(self) -> np.ndarray:
        """Where the active push acts (world, m); the load's CoM when nothing pushes."""
        d, b, p = self.world.data, self.world.load_body, self.push
        if p is None or p.action != "push":
            return d.xipos[b].copy()
        return d.xpos[b] + d.xmat[b].reshape(3, 3) @ p.point  # type: ignore[no-any-return]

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
            f, m = _norms(w)  # the last guard: never beyond the limits, whatever was submitted
            k = _guard_scale(f, m, self.limits.max_force, self.limits.max_torque)
            if k < 1.0:
                w, f, m = (w * k if k > 0 else np.zeros(6)), f * k, m * k
                self.clamps += 1
            self.peak = (max(self.peak[0], f), max(self.peak[1], m))
        self.applied = w
        self.world.data.xfrc_applied[self.world.load_body] = w
