"""Causal filters for the 1 kHz loop (in place, no allocation per tick). The arithmetic is one
compiled step (`low_pass`), which `LowPass` and the compiled estimators share."""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def low_pass(
    x: np.ndarray, y: np.ndarray, step: np.ndarray, a: float, started: bool
) -> None:  # pragma: no cover (compiled)
    """First-order low-pass in place: y += a (x − y), with the change kept in `step`; the first
    sample sets y."""
    if not started:
        for i in range(x.shape[0]):
            y[i] = x[i]
        return
    for i in range(x.shape[0]):
        step[i] = (x[i] - y[i]) * a
        y[i] += step[i]


class LowPass:
    """First-order low-pass y += a (x − y), a = dt / (τ + dt), τ = 1 / (2π f_c)."""

    def __init__(self, n: int, cutoff_hz: float, dt: float):
        tau = 1.0 / (2 * math.pi * cutoff_hz)
        self.a = float(dt / (tau + dt))
        self.state = np.zeros((2, n))  # [y; its last change] (what a compiled caller updates)
        self.y, self.step = self.state  # views; step is y's derivative times dt
        self.started = False

    def __call__(self, x: np.ndarray) -> np.ndarray:
        low_pass(x, self.y, self.step, self.a, self.started)
        self.started = True
        return self.y


class SlewLimit:
    """Follows its input, changing by at most `rate · dt` per call in each component: a signal
    that changes more slowly passes unchanged (bit for bit); a step is turned into a ramp. The
    first call after `reset` passes its input through."""

    def __init__(self, rate: np.ndarray, dt: float):
        """Args:
        rate: (n,) the largest rate of change of each component (units/s; inf: unlimited).
        dt: the call period (s).
        """
        self.max_step = np.asarray(rate, dtype=float) * dt
        self.y = np.zeros_like(self.max_step)
        self.started = False
        self.clamps = 0  # calls at which some component was held back

    def reset(self) -> None:
        self.started = False

    def __call__(self, x: np.ndarray) -> np.ndarray:
        y, step = self.y, self.max_step
        if not self.started:
            y[:] = x
            self.started = True
            return y
        lo, hi = y - step, y + step
        if (x < lo).any() or (x > hi).any():
            self.clamps += 1
            np.clip(x, lo, hi, out=y)
        else:
            y[:] = x
        return y


def exercise() -> None:
    """Call the kernel once with the agent's types (compiles or loads it)."""
    z = np.zeros(6)
    low_pass(z, np.zeros(6), np.zeros(6), 0.5, True)


KERNELS = (low_pass,)
