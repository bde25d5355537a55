"""Causal filters for the 1 kHz loop (in place, no allocation per tick)."""

from __future__ import annotations

import math

import numpy as np


class LowPass:
    """First-order low-pass y += a (x − y), a = dt / (τ + dt), τ = 1 / (2π f_c)."""

    def __init__(self, n: int, cutoff_hz: float, dt: float):
        tau = 1.0 / (2 * math.pi * cutoff_hz)
        self.a = dt / (tau + dt)
        self.state = np.zeros((2, n))  # [y; its last change] (what a compiled caller updates)
        self.y, self.step = self.state  # views; step is y's derivative times dt
        self.started = False

    def __call__(self, x: np.ndarray) -> np.ndarray:
        if not self.started:
            self.y[:] = x
            self.started = True
        else:
            np.subtract(x, self.y, out=self.step)
            self.step *= self.a
            self.y += self.step
        return self.y
