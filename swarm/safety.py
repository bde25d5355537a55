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
