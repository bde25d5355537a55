"""The paper's excitation trajectory (§5.1, docs/estimators.md): joint velocities
q̇_i(t) = a_i sin(2π (t − t_L) / ω_i) around the start pose, tracked by a joint velocity
controller (computed torque on the current load estimate, plus PD), with a short amplitude ramp
so that its first milliseconds do not step the torque past the rate limit (docs/estimators.md).

An arm of n joints takes the first n of the Panda's amplitudes and periods, each scaled down
where its joint would otherwise leave its range: the motion of joint i lies between q0 and
q0 + 2 a_i/w_i, which must keep within `RANGE_USE` of the room between q0 and the limit it moves
towards (the Panda at its ready pose has room for all of it, so its trajectory is the paper's)."""

from __future__ import annotations

import numpy as np

from agents.model import RobotModel

AMPLITUDES = np.array([0.3265, -0.3265, 0.225, -0.3, -0.4435, 0.3, -0.3625])  # rad/s
PERIODS = np.array([3.68, 2.04, 2.98, 1.75, 4.43, 2.749, 1.4])  # s
RANGE_USE = 0.8  # the most of the room to a joint limit the excitation may take


def amplitudes(q0: np.ndarray, lower: np.ndarray | float, upper: np.ndarray | float) -> np.ndarray:
    """The amplitudes (rad/s) for an arm of n = len(q0) joints starting at q0 within [lower,
    upper]: the Panda's first n, each scaled so that its excursion 2|a|/w stays within
    RANGE_USE of the room towards the limit it moves to."""
    n = len(q0)
    a, w = AMPLITUDES[:n], 2 * np.pi / PERIODS[:n]
    room = np.where(a > 0, upper - q0, q0 - lower)
    excursion = 2 * np.abs(a) / w
    out: np.ndarray = a * np.clip(RANGE_USE * room / excursion, 0.0, 1.0)
    return out


class Excitation:
    ramp = 0.5  # s: the amplitude ramp
    kp, kd = 100.0, 20.0  # the velocity tracker's gains (1/s², 1/s)

    def __init__(self, duration: float, lower: np.ndarray | None = None, upper: np.ndarray | None = None):
        """Args:
        duration: s of excitation.
        lower, upper: (n,) rad, the arm's joint ranges (None: unbounded, the Panda's amplitudes
            for its first n joints).
        """
        self.duration = duration
        self.lower = -np.inf if lower is None else lower
        self.upper = np.inf if upper is None else upper
        self.t0: float | None = None
        self.q0 = np.zeros(7)
        self.a, self.w = AMPLITUDES, 2 * np.pi / PERIODS

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q_ref, q̇_ref, q̈_ref at time t since the start (the ramp r(t) scales the velocity)."""
        r = min(1.0, t / self.ramp) if self.ramp > 0 else 1.0
        dr = 1.0 / self.ramp if 0 < t < self.ramp else 0.0
        a = self.a
        s, c = np.sin(self.w * t), np.cos(self.w * t)
        dq = r * a * s
        ddq = r * a * self.w * c + dr * a * s
        # ∫ r a sin(w t): exact for r = 1; during the ramp, ∫ (t/T) a sin(w t) dt
        if t >= self.ramp:
            tr = self.ramp
            ramp_part = a / tr * (np.sin(self.w * tr) / self.w**2 - tr * np.cos(self.w * tr) / self.w)
            q = ramp_part + a * (np.cos(self.w * tr) - c) / self.w
        else:
            q = a / self.ramp * (s / self.w**2 - t * c / self.w)
        return self.q0 + q, dq, ddq

    def start(self, t: float, q: np.ndarray) -> None:
        self.t0, self.q0 = t, np.array(q, dtype=float)
        self.w = 2 * np.pi / PERIODS[: len(q)]
        self.a = amplitudes(self.q0, self.lower, self.upper)

    def done(self, t: float) -> bool:
        return self.t0 is not None and t - self.t0 >= self.duration

    def torque(self, model: RobotModel, q: np.ndarray, dq: np.ndarray, t: float) -> np.ndarray:
        assert self.t0 is not None, "start() first"
        q_ref, dq_ref, ddq_ref = self.reference(t - self.t0)
        acc = ddq_ref + self.kd * (dq_ref - dq) + self.kp * (q_ref - q)
        out: np.ndarray = model.M.dot(acc) + model.nle
        return out
