"""Torque safety as the Panda enforces it: magnitude limits and a per-tick rate limit (NOTES §4)."""

from __future__ import annotations

import numpy as np

from swarm.robot_description import TORQUE_LIMITS, TORQUE_RATE_LIMIT


class TorqueLimiter:
    """Clamps a command to |τ| ≤ τ_max and |τ − τ_prev| ≤ rate, in place, counting each clamp.

    The first command only has its magnitude limited: it is the torque the brakes release into.
    """

    def __init__(self, limits: np.ndarray = TORQUE_LIMITS, rate: float = TORQUE_RATE_LIMIT):
        self.limits = np.asarray(limits, dtype=float)
        self.rate = float(rate)
        self.last = np.zeros_like(self.limits)
        self.started = False
        self.limit_clamps = 0
        self.rate_clamps = 0
        self._lo = np.empty_like(self.limits)
        self._hi = np.empty_like(self.limits)

    def reset(self) -> None:
        self.started = False
        self.last[:] = 0.0

    def __call__(self, tau: np.ndarray) -> np.ndarray:
        """Limit `tau` (modified in place and returned); remember it as the applied torque."""
        lim = self.limits
        if self.started:
            np.subtract(self.last, self.rate, out=self._lo)
            np.add(self.last, self.rate, out=self._hi)
            np.maximum(self._lo, -lim, out=self._lo)
            np.minimum(self._hi, lim, out=self._hi)
        else:
            np.negative(lim, out=self._lo)
            self._hi[:] = lim
        if (tau < self._lo).any() or (tau > self._hi).any():
            if (np.abs(tau) > lim).any():
                self.limit_clamps += 1
            else:
                self.rate_clamps += 1
            np.clip(tau, self._lo, self._hi, out=tau)
        self.last[:] = tau
        self.started = True
        return tau
