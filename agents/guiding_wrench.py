"""Estimates of the external (guiding) wrench on the held load, at the TCP in the base frame.

- `WristWrench` (default, docs/estimators.md): the wrist F/T reading, low-pass filtered, minus
  the weight and inertia of everything the sensor carries: the hand and the load share the agent
  believes in. Newton–Euler for that body B in the hand frame, with spatial velocity v and
  acceleration a: f_ext = I_B (a − a_g) + v ×* I_B v − f_sensor, where f_sensor is the flange's
  wrench on the hand side and a_g is gravity.
- `MomentumObserver` (`agent.wrench_source=joint`): the classic generalized-momentum observer on
  the joint torque sensors, r = K_o (p − p₀ − ∫(τ + Cᵀq̇ − g + r) dt), p = M q̇, mapped to a TCP
  wrench by the pseudo-inverse of Jᵀ. M, C and g include the load share, so r excludes it.

q̈ comes from the same low-pass on q̇, then a backward difference (docs/estimators.md).

Both tare at start, as one does with a real F/T sensor: for the first `tare_s` the arm is assumed
free of external wrench, the mean residual is taken as the sensor's bias and subtracted from then
on (the estimate reads zero meanwhile). Without it a 0.5 N bias is followed as guidance.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from agents.fastmath import solve
from agents.filters import LowPass
from agents.model import RobotModel
from swarm.config import WrenchEstimatorConfig
from swarm.protocol import SensorReading


class Tare:
    """Mean over `seconds` after a `settle` period, subtracted from every later sample; the
    output reads zero until the tare is done. Settling skips the start-up transient."""

    def __init__(self, n_dims: int, seconds: float, dt: float, settle: float = 0.1):
        self.n, self.k = max(0, round(seconds / dt)), 0
        self.skip = round(settle / dt) if self.n else 0
        self.sum = np.zeros(n_dims)
        self.bias = np.zeros(n_dims)

    @property
    def done(self) -> bool:
        return self.k >= self.skip + self.n

    def finish(self, bias: np.ndarray) -> None:
        """End the tare now with a bias found elsewhere."""
        self.bias = np.asarray(bias, dtype=float)
        self.k = self.skip + self.n

    def __call__(self, x: np.ndarray) -> np.ndarray:
        if self.k < self.skip + self.n:
            if self.k >= self.skip:
                self.sum += x
                self.bias = self.sum / (self.k - self.skip + 1)
            self.k += 1
            x[:] = 0.0
        else:
            x -= self.bias
        return x


class WristWrench:
    def __init__(self, model: RobotModel, cutoff_hz: float, dt: float, tare_s: float = 0.0):
        self.model, self.dt = model, dt
        self.tare = Tare(6, tare_s, dt)
        self.lp = LowPass(13, cutoff_hz, dt)  # [ft (6), dq (7)] filtered together
        self.ddq = np.zeros(7)
        self.wrench = np.zeros(6)
        self._tcp_X_hand_force = model.hand_T_tcp.toActionMatrix().T  # force: hand → TCP frame
        self.set_share()

    def set_share(self) -> None:
        """Re-read the believed load share from the model (after `RobotModel.set_share`)."""
        self.inertia = self.model.sensor_side_inertia()  # hand frame
        self.I6 = self.inertia.matrix()

    def set_bias(self, bias: np.ndarray) -> None:
        """Use a sensor bias found elsewhere (the inertial estimate) instead of taring."""
        self.tare.finish(-np.asarray(bias, dtype=float))  # a reading's bias enters f_ext negated

    def update(self, s: SensorReading, gravity: np.ndarray) -> np.ndarray:
        """The wrench estimate for this tick; `gravity` is the apparent gravity direction (unit,
        base frame: the sensed one, less a mobile base's known acceleration)."""
        mdl, dq = self.model, s.dq
        filtered = self.lp(np.concatenate((s.ft, dq)))
        self.ddq = self.lp.step[6:] / self.dt  # derivative of the filtered q̇
        v, a = mdl.hand_motion(dq, self.ddq, gravity)  # hand frame, gravity folded in
        f = self.I6.dot(a) - filtered[:6]
        w = v[3:]
        if w.dot(w) > 0.0625:  # v ×* I v: under 0.03 N below 0.25 rad/s, so skipped there
            f += self.inertia.vxiv(pin.Motion(v)).vector
        self.tare(f)  # a sensor bias is constant in the sensor's own frame
        f = self._tcp_X_hand_force.dot(f)  # about the TCP, TCP frame
        self.wrench = f.reshape(2, 3).dot(mdl.base_R_tcp.T).ravel()  # base frame
        return self.wrench


class MomentumObserver:
    def __init__(self, model: RobotModel, gain: float, cutoff_hz: float, dt: float, tare_s: float = 0.0):
        self.model, self.K, self.dt = model, gain, dt
        self.tare = Tare(7, tare_s, dt)
        self.integral = np.zeros(7)
        self.p0: np.ndarray | None = None
        self.r = np.zeros(7)
        self.out = LowPass(6, cutoff_hz, dt)
        self.dq = LowPass(7, cutoff_hz, dt)
        self.ddq = np.zeros(7)

    def set_share(self) -> None:
        """Nothing to do: M, C and g come from the model, which carries the share."""

    def set_bias(self, bias: np.ndarray) -> None:
        """The F/T bias does not concern the joint sensors: re-tare them, the model now right."""
        self.tare = Tare(7, 0.2, self.dt, settle=0.0)

    def update(self, s: SensorReading, gravity: np.ndarray) -> np.ndarray:
        """The wrench estimate for this tick (gravity enters through the model's g)."""
        q, dq, tau = s.q, s.dq, s.tau
        m, d = self.model.model, self.model.data
        self.dq(dq)
        self.ddq = self.dq.step / self.dt  # derivative of the filtered q̇
        p = self.model.M.dot(dq)
        if self.p0 is None:
            self.p0 = p.copy()
        C = pin.computeCoriolisMatrix(m, d, q, dq)
        self.integral += (tau + C.T.dot(dq) - self.model.gravity + self.r) * self.dt
        self.r = self.K * (p - self.p0 - self.integral)
        r = self.tare(self.r.copy())  # joint torque sensor biases are constant per joint
        J = self.model.base_J_tcp
        wrench = solve(J.dot(J.T), J.dot(r))  # least squares for Jᵀ w = r
        return self.out(wrench)


WrenchEstimator = WristWrench | MomentumObserver


def make_estimator(model: RobotModel, cfg: WrenchEstimatorConfig, dt: float) -> WrenchEstimator:
    if cfg.wrench_source == "joint":
        return MomentumObserver(model, cfg.observer_gain, cfg.wrench_filter_hz, dt, cfg.tare_s)
    return WristWrench(model, cfg.wrench_filter_hz, dt, cfg.tare_s)
