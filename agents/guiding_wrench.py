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
from agents.wrench_kernel import tare_step, wrist_wrench
from swarm.config_agent import WrenchEstimatorConfig
from swarm.messages import SensorReading


class Tare:
    """Mean over `seconds` after a `settle` period, subtracted from every later sample; the
    output reads zero until the tare is done. Settling skips the start-up transient. The state
    is in two arrays, so that a compiled estimator (agents/wrench_kernel.py) updates it in place."""

    def __init__(self, n_dims: int, seconds: float, dt: float, settle: float = 0.1):
        n = max(0, round(seconds / dt))
        self.counts = np.array([0, round(settle / dt) if n else 0, n], dtype=np.int64)  # k, skip, n
        self.acc = np.zeros((2, n_dims))  # [the running sum; the bias]
        self.sum, self.bias = self.acc  # views
        self._done = False

    @property
    def k(self) -> int:
        return int(self.counts[0])

    @property
    def skip(self) -> int:
        return int(self.counts[1])

    @property
    def n(self) -> int:
        return int(self.counts[2])

    @property
    def done(self) -> bool:
        if self._done:  # (read every tick: once done, a Python bool)
            return True
        k, skip, n = self.counts
        self._done = bool(k >= skip + n)
        return self._done

    def restart(self) -> None:
        """Tare again from now (a helper about to take hold again, its hand free and still)."""
        self.counts[0] = 0
        self.acc[:] = 0.0
        self._done = False

    def finish(self, bias: np.ndarray) -> None:
        """End the tare now with a bias found elsewhere."""
        self.bias[:] = bias
        self.counts[0] = self.counts[1] + self.counts[2]

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """`x` through the tare, in place (the step the compiled estimate takes too)."""
        tare_step(x, self.acc, self.counts)
        return x


class WristWrench:
    def __init__(self, model: RobotModel, cutoff_hz: float, dt: float, tare_s: float = 0.0):
        self.model, self.dt = model, float(dt)
        self.tare = Tare(6, tare_s, dt)
        n = model.model.nv
        self.lp = LowPass(6 + n, cutoff_hz, dt)  # [ft (6), dq (n)] filtered together
        self.ddq = np.zeros(n)
        self.wrench = np.zeros(6)
        self._tcp_X_hand_force = np.ascontiguousarray(model.hand_T_tcp.toActionMatrix().T)  # hand → TCP
        self._tcp_R_hand = np.ascontiguousarray(model.hand_T_tcp.rotation.T)
        self._hand_X_tcp = np.ascontiguousarray(model.hand_T_tcp.toActionMatrix())  # motion: TCP → hand
        self.set_share()

    def set_share(self) -> None:
        """Re-read the believed load share from the model (after `RobotModel.set_share`)."""
        self.inertia = self.model.sensor_side_inertia()  # hand frame
        self.I6 = np.ascontiguousarray(self.inertia.matrix())

    def set_bias(self, bias: np.ndarray) -> None:
        """Use a sensor bias found elsewhere (the inertial estimate) instead of taring."""
        self.tare.finish(-np.asarray(bias, dtype=float))  # a reading's bias enters f_ext negated

    def update(self, s: SensorReading, gravity: np.ndarray) -> np.ndarray:
        """The wrench estimate for this tick; `gravity` is the apparent gravity direction (unit,
        base frame: the sensed one, less a mobile base's known acceleration). The arithmetic is
        compiled (agents/wrench_kernel.py::wrist_wrench): the low-pass, q̈, the hand's motion
        (derived from the TCP's), f_ext = I (a − a_g) + v ×* I v − f_sensor (v ×* I v only above
        0.25 rad/s, where it exceeds 0.03 N), the tare, and the change to the TCP in base axes."""
        mdl, lp, tare = self.model, self.lp, self.tare
        wrist_wrench(
            s.ft, s.dq, lp.state, lp.a, lp.started, self.dt, mdl.base_J_tcp, mdl.base_dJ_tcp,
            self._hand_X_tcp, mdl.base_R_tcp,
            self._tcp_R_hand, gravity, self.I6, tare.acc, tare.counts, self._tcp_X_hand_force,
            self.wrench, self.ddq,
        )  # fmt: skip
        lp.started = True
        return self.wrench


class MomentumObserver:
    def __init__(self, model: RobotModel, gain: float, cutoff_hz: float, dt: float, tare_s: float = 0.0):
        self.model, self.K, self.dt = model, gain, dt
        n = self.n = model.model.nv
        self.tare = Tare(n, tare_s, dt)
        self.integral = np.zeros(n)
        self.p0: np.ndarray | None = None
        self.r = np.zeros(n)
        self.out = LowPass(6, cutoff_hz, dt)
        self.dq = LowPass(n, cutoff_hz, dt)
        self.ddq = np.zeros(n)

    def set_share(self) -> None:
        """Nothing to do: M, C and g come from the model, which carries the share."""

    def set_bias(self, bias: np.ndarray) -> None:
        """The F/T bias does not concern the joint sensors: re-tare them, the model now right."""
        self.tare = Tare(self.n, 0.2, self.dt, settle=0.0)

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
        # ṗ = τ + Cᵀq̇ − g − B q̇ + τ_ext, with the joints' own viscous friction B (the URDF's)
        friction = self.model.joint_damping * dq
        self.integral += (tau + C.T.dot(dq) - self.model.gravity - friction + self.r) * self.dt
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
