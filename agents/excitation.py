"""The paper's excitation trajectory (§5.1, docs/estimators.md): joint velocities
q̇_i(t) = a_i sin(2π (t − t_L) / ω_i) around the start pose, tracked by a joint velocity
controller (computed torque on the current load estimate, plus PD), with a short amplitude ramp
so that its first milliseconds do not step the torque past the rate limit (docs/estimators.md)."""

from __future__ import annotations

import numpy as np

from agents.model import RobotModel

AMPLITUDES = np.array([0.3265, -0.3265, 0.225, -0.3, -0.4435, 0.3, -0.3625])  # rad/s
PERIODS = np.array([3.68, 2.04, 2.98, 1.75, 4.43, 2.749, 1.4])  # s


class Excitation:
    def __init__(self, duration: float, ramp: float = 0.5, kp: float = 100.0, kd: float = 20.0):
        self.duration, self.ramp, self.kp, self.kd = duration, ramp, kp, kd
        self.w = 2 * np.pi / PERIODS
        self.t0: float | None = None
        self.q0 = np.zeros(7)

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q_ref, q̇_ref, q̈_ref at time t since the start (the ramp r(t) scales the velocity)."""
        r = min(1.0, t / self.ramp) if self.ramp > 0 else 1.0
        dr = 1.0 / self.ramp if 0 < t < self.ramp else 0.0
        s, c = np.sin(self.w * t), np.cos(self.w * t)
        dq = r * AMPLITUDES * s
        ddq = r * AMPLITUDES * self.w * c + dr * AMPLITUDES * s
        # ∫ r a sin(w t): exact for r = 1; during the ramp, ∫ (t/T) a sin(w t) dt
        if t >= self.ramp:
            tr = self.ramp
            ramp_part = (
                AMPLITUDES / tr * (np.sin(self.w * tr) / self.w**2 - tr * np.cos(self.w * tr) / self.w)
            )
            q = ramp_part + AMPLITUDES * (np.cos(self.w * tr) - c) / self.w
        else:
            q = AMPLITUDES / self.ramp * (s / self.w**2 - t * c / self.w)
        return self.q0 + q, dq, ddq

    def start(self, t: float, q: np.ndarray) -> None:
        self.t0, self.q0 = t, np.array(q, dtype=float)

    def done(self, t: float) -> bool:
        return self.t0 is not None and t - self.t0 >= self.duration

    def torque(self, model: RobotModel, q: np.ndarray, dq: np.ndarray, t: float) -> np.ndarray:
        assert self.t0 is not None, "start() first"
        q_ref, dq_ref, ddq_ref = self.reference(t - self.t0)
        acc = ddq_ref + self.kd * (dq_ref - dq) + self.kp * (q_ref - q)
        out: np.ndarray = model.M.dot(acc) + model.nle
        return out
