"""Torque safety as the Panda enforces it: magnitude limits and a per-tick rate limit
(docs/sensor-model.md)."""

from __future__ import annotations

import numpy as np

from swarm.robot_description import TORQUE_LIMITS, TORQUE_RATE_LIMIT


class TorqueLimiter:
    """Clamps a command to |τ| ≤ τ_max and |τ − τ_prev| ≤ rate, in place, counting each clamp.

    The first command only has its magnitude limited: it is the torque the brakes release into.
    """

    def __init__(self, limits: np.ndarray = TORQUE_LIMITS, rate: float = TORQUE_RATE_LIMIT):
        self.limits = np.asarray(limits, dtype=float)
        self._inv_limits = 1.0 / self.limits
        self.rate = float(rate)
        self.last = np.zeros_like(self.limits)
        self.started = False
        self.limit_clamps = 0
        self.rate_clamps = 0

    def reset(self) -> None:
        self.started = False
        self.last[:] = 0.0

    def __call__(self, tau: np.ndarray) -> np.ndarray:
        """Limit `tau` (modified in place and returned); remember it as the applied torque.
        A clamped command counts once: as a limit clamp if it exceeded a magnitude limit, else
        as a rate clamp."""
        lim, last, rate = self.limits, self.last, self.rate
        # fast sufficient tests first (one dot product each): Σ(τ/τ_max)² ≤ 1 means every joint
        # is within its limit, Σ(Δτ)² ≤ rate² that every joint is within the rate limit
        s = tau * self._inv_limits
        over = s.dot(s) > 1.0 and max(abs(tau) - lim) > 0.0
        if not self.started:
            if over:
                self.limit_clamps += 1
                np.clip(tau, -lim, lim, out=tau)
        elif over or ((d := tau - last).dot(d) > rate * rate and max(abs(d)) > rate):
            if over:
                self.limit_clamps += 1
            else:
                self.rate_clamps += 1
            np.clip(tau, np.maximum(last - rate, -lim), np.minimum(last + rate, lim), out=tau)
        last[:] = tau
        self.started = True
        return tau


class TeamTorqueLimiter:
    """`TorqueLimiter`'s rule for a whole team at once: row i of an (n, 7) array is robot i's
    command. The server limits every command of a tick in one pass (a dozen array operations
    whatever the team size) instead of one limiter call per robot. The values are those of n
    separate `TorqueLimiter`s, and so are the counts, with one exception: a clamp is counted only
    when it changes the command. `TorqueLimiter` also counts a command that lies exactly on the
    rate bound (last + rate, which the float subtraction can put an ulp beyond it) although the
    clip leaves it as it is."""

    def __init__(
        self, n: int, limits: np.ndarray = TORQUE_LIMITS, rate: float | np.ndarray = TORQUE_RATE_LIMIT
    ):
        """Args:
        n: robots.
        limits: N·m, |τ| ≤ limits per joint: (J,) for every robot alike, or (n, J) row by row
            (a mixed team; a shorter arm's row padded with zeros, where its commands are zero).
        rate: N·m per tick, |τ − τ_prev| ≤ rate per joint once a robot has started: one for
            every robot, or (n,) robot by robot.
        """
        if n < 1:
            raise ValueError(f"a team has at least one robot, got {n}")
        self.limits = np.asarray(limits, dtype=float)
        r = np.asarray(rate, dtype=float)
        self.rate = float(r) if r.ndim == 0 else r.reshape(n, 1)
        self.last = np.zeros((n, self.limits.shape[-1]))  # the torque each robot was last given
        self.started = np.zeros(n, bool)
        self._all_started = False
        self.limit_clamps = np.zeros(n, int)
        self.rate_clamps = np.zeros(n, int)

    def __call__(self, tau: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Limit the rows of `tau` (n, 7) selected by the mask `rows` in place and return `tau`;
        remember them as applied. The other rows are left as they are. A clamped command counts
        once: as a limit clamp if it exceeded a magnitude limit, else as a rate clamp. A robot's
        first command only has its magnitude limited."""
        lim, last, rate = self.limits, self.last, self.rate
        if self._all_started:  # the usual tick: every joint within both bounds, nothing to clip
            if (np.abs(tau - last) <= rate).all() and (np.abs(tau) <= lim).all():
                np.copyto(last, tau, where=rows[:, None])
                return tau
        over = (np.abs(tau) > lim).any(axis=1)
        started = self.started[:, None]
        lo = np.where(started, np.maximum(last - rate, -lim), -lim)
        hi = np.where(started, np.minimum(last + rate, lim), lim)
        limited = np.clip(tau, lo, hi)
        clamped = (limited != tau).any(axis=1) & rows
        self.limit_clamps += clamped & over
        self.rate_clamps += clamped & ~over
        mask = rows[:, None]
        np.copyto(tau, limited, where=mask)
        np.copyto(last, limited, where=mask)
        self.started |= rows
        self._all_started = bool(self.started.all())
        return tau
