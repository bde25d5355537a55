"""Causal filters for the 1 kHz loop (in place, no allocation per tick). The arithmetic is one
compiled step each (`low_pass`, `slew`), which `LowPass`, `SlewLimit` and the compiled
estimators share."""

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


@njit(cache=True, nogil=True)
def slew(x: np.ndarray, y: np.ndarray, max_step: np.ndarray) -> bool:  # pragma: no cover (compiled)
    """y follows x by at most `max_step` per component, in place; True if any was held back."""
    held = False
    for i in range(x.shape[0]):
        lo, hi, v = y[i] - max_step[i], y[i] + max_step[i], x[i]
        if v < lo:
            v, held = lo, True
        elif v > hi:
            v, held = hi, True
        y[i] = v
    return held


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
        self.y: np.ndarray = np.zeros_like(self.max_step)
        self.started = False
        self.clamps = 0  # calls at which some component was held back

    def reset(self) -> None:
        self.started = False

    def __call__(self, x: np.ndarray) -> np.ndarray:
        if not self.started:
            self.y[:] = x
            self.started = True
        elif slew(x, self.y, self.max_step):
            self.clamps += 1
        return self.y


def exercise() -> None:
    """Call the kernel once with the agent's types (compiles or loads it)."""
    z = np.zeros(6)
    low_pass(z, np.zeros(6), np.zeros(6), 0.5, True)
    slew(z, np.zeros(6), np.ones(6))


KERNELS = (low_pass, slew)
