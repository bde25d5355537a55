"""Control laws. Each law maps the shared per-tick model and the agent's readings to a torque;
the agent's plumbing (model update, limits, transport) stays the same whichever law runs."""

from __future__ import annotations

from typing import Protocol

import numpy as np
import pinocchio as pin

from agents.model import RobotModel


class ControlLaw(Protocol):
    def start(self, model: RobotModel, q: np.ndarray) -> None:
        """Called once with the model updated at the first reading."""

    def torque(self, model: RobotModel, q: np.ndarray, dq: np.ndarray, ft: np.ndarray) -> np.ndarray:
        """Joint torque for this tick, including gravity and Coriolis compensation."""


class HoldController:
    """Hold the grasp pose: compensation of C q̇ + g (arm plus load share, eq. 1 and the last two
    terms of eq. 6), a Cartesian impedance of the TCP about its start pose, and a weak posture
    impedance toward the start configuration, projected into the dynamically consistent null
    space so that it only acts on the redundant self-motion."""

    def __init__(self, k_pos: float, k_rot: float, d_pos: float, d_rot: float,
                 k_posture: float, d_posture: float):
        self.K = np.diag([k_pos] * 3 + [k_rot] * 3)
        self.D = np.diag([d_pos] * 3 + [d_rot] * 3)
        self.k_posture, self.d_posture = k_posture, d_posture
        self.base_p_goal = np.zeros(3)
        self.base_R_goal = np.eye(3)
        self.q_goal = np.zeros(7)
        self._err = np.zeros(6)

    def start(self, model: RobotModel, q: np.ndarray) -> None:
        T = model.base_T_tcp
        self.base_p_goal = T.translation.copy()
        self.base_R_goal = T.rotation.copy()
        self.q_goal = np.array(q, dtype=float)

    def torque(self, model: RobotModel, q: np.ndarray, dq: np.ndarray, ft: np.ndarray) -> np.ndarray:
        T, J, M = model.base_T_tcp, model.base_J_tcp, model.M
        err = self._err
        err[:3] = self.base_p_goal - T.translation
        err[3:] = pin.log3(self.base_R_goal @ T.rotation.T)  # rotation error in the base frame
        wrench = self.K @ err - self.D @ (J @ dq)
        # Dynamically consistent null projector: N^T = I - J^T Λ J M^-1
        Minv_JT = np.linalg.solve(M, J.T)
        Lam = np.linalg.inv(J @ Minv_JT)
        posture = self.k_posture * (self.q_goal - q) - self.d_posture * dq
        posture -= J.T @ (Lam @ (Minv_JT.T @ posture))
        return J.T @ wrench + posture + model.nle


def make_law(name: str, gains: dict) -> ControlLaw:
    if name == "hold":
        return HoldController(gains["k_pos"], gains["k_rot"], gains["d_pos"], gains["d_rot"],
                              gains["k_posture"], gains["d_posture"])
    raise ValueError(f"unknown controller {name!r}")
