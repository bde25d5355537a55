"""Baseline laws to compare the decoupled controller against, and the first `hold` law.

- `hold`: compensation, a Cartesian impedance about the start pose and a posture term on the
  self-motion: holds the load where it was grasped.
- `free`: the paper's Fig. 3 baseline, a gravity-compensated free-floating arm (compensation plus
  viscous joint damping), compliant in every dimension.
- `amplify`: force amplification after Wang & Schwager (ICRA 2016): every follower pushes along
  the force it senses, α·ŵ, with Cartesian damping that sets its speed, in all six dimensions.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from agents.law_kernel import self_motion
from agents.model import RobotModel
from agents.nullspace import NullBasis
from swarm.config_agent import BaselineGains, DecoupledGains

if TYPE_CHECKING:
    from agents.context_switch import Switch
    from agents.law_interface import Observation


class _Share:
    """Laws without a use for the load estimate beyond compensation (the model carries it)."""

    def set_share_mass(self, m: float) -> None:
        pass

    def set_grasp(self, closed: bool) -> None:
        pass

    def base_follows(self) -> tuple[np.ndarray, bool]:
        """Horizontal directions (2×2 projector, base frame) and yaw a mobile base follows:
        every direction, for laws that are compliant in all of them."""
        return np.eye(2), True


class SelfMotion:
    """Posture impedance acting only on the redundant self-motion, the 1-D null space of J.

    With n spanning null(J) (Ott's form for the column split chosen at start), the self-motion
    velocity is ν = nᵀM q̇ / nᵀMn and the torque n#ᵀ f = M n f / nᵀMn, with
    f = nᵀ K (q0 − q) − D ν: no TCP acceleration, by construction (dynamically consistent).
    """

    def __init__(self, k: float, d: float):
        self.k, self.d = float(k), float(d)  # the kernel takes floats
        self.q0 = np.zeros(7)  # set at `start`, the arm's own length

    def start(self, model: RobotModel, q: np.ndarray) -> None:
        b = NullBasis.for_task(model.base_J_tcp)
        self.perm = b.perm
        self.q0 = np.array(q, dtype=float)

    def torque(self, model: RobotModel, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """n = P [J_m⁻¹ J_r; −1] (NullBasis) and the torque, in the compiled kernel
        (agents/law_kernel.py::self_motion)."""
        out: np.ndarray = self_motion(model.base_J_tcp, model.M_c, self.perm, self.q0, q, dq, self.k, self.d)
        return out


class HoldController(_Share):
    def base_follows(self) -> tuple[np.ndarray, bool]:
        return np.zeros((2, 2)), False

    def __init__(self, gains: BaselineGains, k_posture: float):
        """Args:
        gains: the hold law's stiffness and damping.
        k_posture: the self-motion's posture stiffness (N·m/rad).
        """
        self.K = np.array([gains.k_pos] * 3 + [gains.k_rot] * 3)
        self.D = np.array([gains.d_pos] * 3 + [gains.d_rot] * 3)
        self.posture = SelfMotion(k_posture, gains.d_posture)
        self.p0, self.R0 = np.zeros(3), np.eye(3)
        self.v0 = np.zeros(6)  # the setpoint's twist (base frame, m/s and rad/s): D acts on v − v0
        self._err = np.zeros(6)
        self.switches: list[Switch] = []

    def start(self, model: RobotModel, obs: Observation) -> None:
        self.start_at(model, obs.q)

    def start_at(self, model: RobotModel, q: np.ndarray) -> None:
        """Hold the TCP where it is now (the setpoint p0, R0, at rest), and the posture at `q`."""
        self.p0, self.R0 = model.base_p_tcp.copy(), model.base_R_tcp.copy()
        self.v0[:] = 0.0
        self.posture.start(model, q)

    def move_towards(self, goal_p: np.ndarray, goal_R: np.ndarray, dp: float, dtheta: float) -> None:
        """Move the setpoint towards a goal pose (base frame) by at most `dp` m and `dtheta` rad."""
        step = goal_p - self.p0
        n = float(np.linalg.norm(step))
        self.p0 = goal_p.copy() if n <= dp else self.p0 + step * (dp / n)
        w = pin.log3(goal_R.dot(self.R0.T))  # the turn left to go, base axes
        a = float(np.linalg.norm(w))
        self.R0 = goal_R.copy() if a <= dtheta else pin.exp3(w * (dtheta / a)).dot(self.R0)

    def at(self, model: RobotModel, tol_m: float, tol_rad: float) -> bool:
        """Is the TCP within `tol_m` and `tol_rad` of the setpoint?"""
        e_p = float(np.linalg.norm(self.p0 - model.base_p_tcp))
        e_r = float(np.linalg.norm(pin.log3(self.R0.dot(model.base_R_tcp.T))))
        return e_p <= tol_m and e_r <= tol_rad

    def torque(self, model: RobotModel, obs: Observation) -> np.ndarray:
        return self.torque_at(model, obs.q, obs.dq)

    def torque_at(self, model: RobotModel, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """The impedance about the setpoint (moving at `v0`), the posture on the self-motion,
        and C q̇ + g: τ = Jᵀ(K e + D (v0 − v)) + τ_self + C q̇ + g."""
        J = model.base_J_tcp
        self._err[:3] = self.p0 - model.base_p_tcp
        self._err[3:] = pin.log3(self.R0.dot(model.base_R_tcp.T))  # rotation error, base frame
        wrench = self.K * self._err + self.D * (self.v0 - model.base_v_tcp)
        out: np.ndarray = wrench.dot(J) + self.posture.torque(model, q, dq) + model.nle
        return out


class FreeController(_Share):
    def __init__(self, gains: BaselineGains):
        self.damping = gains.free_damping
        self.switches: list[Switch] = []

    def start(self, model: RobotModel, obs: Observation) -> None:
        pass

    def torque(self, model: RobotModel, obs: Observation) -> np.ndarray:
        out: np.ndarray = model.nle - self.damping * obs.dq
        return out


class AmplifyController(_Share):
    def __init__(self, gains: DecoupledGains):
        """Uses the decoupled law's assist α, task damping D_x and self-motion gains."""
        self.alpha = gains.alpha
        self.D = np.array([gains.dx_pos] * 3 + [gains.dx_rot] * 3)
        self.posture = SelfMotion(gains.k_posture, gains.d_self)
        self.switches: list[Switch] = []

    def start(self, model: RobotModel, obs: Observation) -> None:
        self.posture.start(model, obs.q)

    def torque(self, model: RobotModel, obs: Observation) -> np.ndarray:
        J = model.base_J_tcp
        wrench = self.alpha * obs.wrench - self.D * model.world_v_tcp
        out: np.ndarray = wrench.dot(J) + self.posture.torque(model, obs.q, obs.dq) + model.nle
        return out
