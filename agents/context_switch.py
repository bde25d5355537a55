"""Force-signalled context switching (paper §4.4, §5.1).

A wrench above w_th held longer than t_th along a non-task dimension switches to the next
context d_i (in order, wrapping) in which that dimension is a task dimension. Transients and
sub-threshold pushes never switch: a dimension's timer resets the moment its wrench drops below
the threshold. After a switch every timer restarts and stays at zero for a refractory period,
so a switch cannot immediately re-trigger. The wrench is low-passed first (`filter_hz`): the
signal is a sustained wrench, and a team's load can ring at a few hertz under a leader's push
(measured in fig5), which must not reset the timers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agents.filters import LowPass
from swarm.config import CONTROL_PERIOD_S, SwitchConfig

DIMENSIONS = ("x", "y", "z", "roll", "pitch", "yaw")


@dataclass
class Switch:
    t: float
    source: int
    target: int
    dimension: str
    wrench: float

    def as_dict(self) -> dict[str, float | int | str]:
        return {
            "t": self.t,
            "from": self.source,
            "to": self.target,
            "cause": self.dimension,
            "wrench": self.wrench,
        }


class ContextSwitch:
    def __init__(self, cfg: SwitchConfig, dt: float = CONTROL_PERIOD_S):
        """Args:
        cfg: the contexts d_i and the thresholds.
        dt: the control period (s), for the low-pass.
        """
        self.contexts = [np.array(d, dtype=float) for d in cfg.context_vectors]
        self.t_th, self.refractory = cfg.t_th, cfg.refractory_s
        self.w_th = np.array([cfg.w_th_force] * 3 + [cfg.w_th_torque] * 3)
        self.index = 0
        self.timers = np.zeros(6)
        filter_hz = cfg.switch_filter_hz
        self.lp = LowPass(6, filter_hz, dt) if filter_hz > 0 else None
        self.last_switch = -np.inf
        self.log: list[Switch] = []
        self._t_th2 = self.t_th * self.t_th
        self._set_thresholds()

    @property
    def d(self) -> np.ndarray:
        return self.contexts[self.index]

    def update(self, t: float, wrench: np.ndarray, dt: float) -> Switch | None:
        """Feed one tick of the estimated wrench (base frame); returns the switch it triggers."""
        w = self.lp(wrench) if self.lp is not None else wrench
        self.timers += dt
        self.timers *= abs(w) > self._w_th_null  # a timer resets the moment its wrench drops
        # cheap bound first (one dot product): no timer can exceed t_th unless Σ timer² > t_th²
        if self.timers.dot(self.timers) <= self._t_th2 or t - self.last_switch < self.refractory:
            if t - self.last_switch < self.refractory:
                self.timers[:] = 0.0
            return None
        j = int(np.argmax(self.timers))
        if self.timers[j] <= self.t_th:
            return None
        n = len(self.contexts)
        for step in range(1, n):
            target = (self.index + step) % n
            if self.contexts[target][j] > 0:
                event = Switch(t, self.index, target, DIMENSIONS[j], float(w[j]))
                self.index, self.last_switch = target, t
                self._set_thresholds()
                self.timers[:] = 0.0
                self.log.append(event)
                return event
        self.timers[j] = 0.0  # no context follows this dimension: keep rejecting it
        return None

    def _set_thresholds(self) -> None:
        """Thresholds on the null dimensions only; task dimensions never trigger (w_th = ∞)."""
        self._w_th_null = np.where(self.d == 0, self.w_th, np.inf)
