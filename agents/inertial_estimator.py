"""Each agent's own estimate of the load it carries: mass first, then centre of mass (and
inertia), by two-stage recursive least squares on its wrist F/T (paper §4.2, §5.1; docs/estimators.md).

The sensor (hand frame) carries the hand and the load. With the hand's spatial velocity v and
acceleration a (gravity folded in as a_g), Newton–Euler for the load alone is linear in its ten
inertial parameters π = [m, m c, I] (pinocchio's `bodyRegressor`):

    y = f_sensor − (I_hand (a − a_g) + v ×* I_hand v) = Y(v, a − a_g) π + b

where b is the sensor's constant bias (a column of ones per axis). Stage 1 uses the three force
rows for [m, m c, b_f]; stage 2, given m, the torque rows for [m c, I, b_τ]. The kinematics come
from the agent's Pinocchio model and the measured joint states; q̇ and the wrench go through the
same causal low-pass (10 Hz), and q̈ is the derivative of the filtered q̇ (docs/estimators.md: a raw
finite difference leaves the mass 27–34 % low).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from agents.filters import LowPass
from agents.model import RobotModel
from agents.rls import RLS
from swarm.messages import SensorReading


class InertialEstimator:
    def __init__(self, model: RobotModel, dt: float, cutoff_hz: float = 10.0, every: int = 2):
        self.model, self.dt, self.every = model, dt, every
        self.lp = LowPass(6 + model.model.nv, cutoff_hz, dt)  # [ft (6), dq (n)]
        self.hand = model.hand_inertia  # what the sensor carries besides the load
        self.mass_rls = RLS(7)  # [m, m c (3), force bias (3)]
        self.com_rls = RLS(12)  # [m c (3), I (6), torque bias (3)]
        self.k = 0
        self._H1 = np.zeros((3, 7))
        self._H1[:, 4:] = np.eye(3)
        self._H2 = np.zeros((3, 12))
        self._H2[:, 9:] = np.eye(3)

    def update(self, s: SensorReading, gravity: np.ndarray) -> None:
        """One tick of readings (the model already updated at q, q̇)."""
        mdl = self.model
        filtered = self.lp(np.concatenate((s.ft, s.dq)))
        self.k += 1
        if self.k % self.every or self.k < 10:
            return
        dqf = filtered[6:]
        ddq = self.lp.step[6:] / self.dt
        v, a = mdl.hand_motion(dqf, ddq, gravity)
        v, a = pin.Motion(v), pin.Motion(a)
        y = filtered[:6] - (self.hand * a + v.cross(self.hand * v)).vector
        self.fit(pin.bodyRegressor(v, a), y)

    def fit(self, Y: np.ndarray, y: np.ndarray) -> None:
        """One two-stage RLS step on the load's regressor Y (6×10) and measured wrench y (6)."""
        self._H1[:, :4] = Y[:3, :4]
        m = self.mass_rls.update(self._H1, y[:3])[0]
        self._H2[:, :9] = Y[3:, 1:]
        self.com_rls.update(self._H2, y[3:] - Y[3:, 0] * m)

    @property
    def mass(self) -> float:
        return float(self.mass_rls.theta[0])

    @property
    def com_hand(self) -> np.ndarray:
        """Centre of mass in the hand (sensor) frame."""
        m = self.mass
        return self.com_rls.theta[:3] / m if m > 1e-6 else np.zeros(3)

    @property
    def sensor_bias(self) -> np.ndarray:
        """The F/T bias found by the regression: [force (3), torque (3)], sensor frame."""
        return np.concatenate((self.mass_rls.theta[4:7], self.com_rls.theta[9:12]))

    def com_tcp(self) -> np.ndarray:
        """Centre of mass in the TCP frame (the frame the agent's share is given in)."""
        out: np.ndarray = self.model.hand_T_tcp.actInv(self.com_hand)
        return out
