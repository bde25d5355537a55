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
from numba import njit

from agents.filters import LowPass, low_pass
from swarm.config import CONTROL_PERIOD_S
from swarm.config_agent import DIMENSIONS, SwitchConfig, next_context


@njit(cache=True, nogil=True)
def watch(
    R: np.ndarray,
    wrench: np.ndarray,
    lp: np.ndarray,
    lp_a: float,
    filtered: bool,
    started: bool,
    watched: np.ndarray,
    timers: np.ndarray,
    threshold: np.ndarray,
    dt: float,
) -> float:  # pragma: no cover (compiled)
    """One tick of the timers (compiled): the wrench in heading axes (R, 6×6), low-passed if
    `filtered` (state `lp`, 2×6), into `watched`; every timer advances by dt, and one resets
    when its |wrench| is not above its threshold. Returns Σ timer², a bound on the largest."""
    x = np.empty(6)
    for i in range(6):
        t = 0.0
        for j in range(6):
            t += R[i, j] * wrench[j]
        x[i] = t
    if filtered:
        low_pass(x, lp[0], lp[1], lp_a, started)
        for i in range(6):
            watched[i] = lp[0, i]
    else:
        for i in range(6):
            watched[i] = x[i]
    total = 0.0
    for i in range(6):
        timers[i] = (timers[i] + dt) if abs(watched[i]) > threshold[i] else 0.0
        total += timers[i] * timers[i]
    return total


def exercise() -> None:
    """Call the kernel once with the agent's types (compiles or loads it)."""
    z6 = np.zeros(6)
    watch(np.eye(6), z6, np.zeros((2, 6)), 0.5, True, False, np.zeros(6), np.zeros(6), z6, 1e-3)


KERNELS = (watch,)
_EYE6 = np.eye(6)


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
        self._lp_state = self.lp.state if self.lp is not None else np.zeros((2, 6))
        self._lp_a = self.lp.a if self.lp is not None else 0.0
        self.watched = np.zeros(6)  # the wrench the timers saw last (heading axes, filtered)
        self.last_switch = -np.inf
        self.log: list[Switch] = []
        self._t_th2 = self.t_th * self.t_th
        self._set_thresholds()
        # False for a leader (issue 28): it switches when it has signalled (`follow`), never on
        # the wrench it feels, which holds its own push's residuals
        self.by_rule = True

    @property
    def d(self) -> np.ndarray:
        return self.contexts[self.index]

    def update(self, t: float, wrench: np.ndarray, dt: float, R: np.ndarray = _EYE6) -> Switch | None:
        """Feed one tick of the estimated wrench, in the axes R (6×6) turns it into (the
        heading's; base frame if none); returns the switch it triggers."""
        lp = self.lp
        started = lp is not None and lp.started
        # the timers (compiled): a timer resets the moment its wrench drops below its threshold
        total = watch(
            R, wrench, self._lp_state, self._lp_a, lp is not None, started, self.watched, self.timers,
            self._w_th_null, float(dt),
        )  # fmt: skip
        if lp is not None:
            lp.started = True
        if not self.by_rule:
            return None
        w = self.watched
        # cheap bound first: no timer can exceed t_th unless Σ timer² > t_th²
        if total <= self._t_th2 or t - self.last_switch < self.refractory:
            if t - self.last_switch < self.refractory:
                self.timers[:] = 0.0
            return None
        j = int(np.argmax(self.timers))
        if self.timers[j] <= self.t_th:
            return None
        event = self._switch(t, j, DIMENSIONS[j], float(w[j]))
        if event is None:
            self.timers[j] = 0.0  # no context follows this dimension: keep rejecting it
        return event

    def follow(self, t: float, dimension: str) -> Switch | None:
        """Switch now to the next context that follows `dimension` (a leader that signalled it
        knows the team will; issue 28), unless the current one follows it already. Logged with
        the cause "leader:DIM"."""
        j = DIMENSIONS.index(dimension)
        if self.d[j] > 0:
            return None
        return self._switch(t, j, f"leader:{dimension}", float(self.watched[j]))

    def _switch(self, t: float, j: int, cause: str, wrench: float) -> Switch | None:
        """To the next context that follows dimension j (`next_context`), logged; None if none."""
        target = next_context(self.contexts, self.index, j)
        if target is None:
            return None
        event = Switch(t, self.index, target, cause, wrench)
        self.index, self.last_switch = target, t
        self._set_thresholds()
        self.timers[:] = 0.0
        self.log.append(event)
        return event

    def _set_thresholds(self) -> None:
        """Thresholds on the null dimensions only; task dimensions never trigger (w_th = ∞)."""
        self._w_th_null = np.where(self.d == 0, self.w_th, np.inf)
