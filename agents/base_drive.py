"""Driving an omnidirectional base from the arm's own task motion (paper §5.2).

The base follows the TCP's offset from where it was at the start, in the horizontal task
dimensions only (and in yaw if yaw is followed), so the arm stays near the middle of its
workspace while the load travels. Null dimensions are held by the arm relative to the base, so
the base must not move along them. The setpoint's acceleration is limited: the arm's model
treats the base as inertial, and the agent folds this known acceleration into its gravity.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from agents.model import RobotModel
from swarm.config import BaseDriveConfig


class BaseDrive:
    def __init__(self, cfg: BaseDriveConfig, dt: float):
        """Args:
        cfg: gains and acceleration limits.
        dt: the control period (s).
        """
        self.k, self.k_yaw, self.dt = cfg.base_gain, cfg.base_yaw_gain, dt
        self.dv_max = np.array([cfg.base_accel] * 2 + [cfg.base_yaw_accel]) * dt
        self.cmd = np.zeros(3)  # [vx, vy, ω] setpoint, base frame
        self.accel = np.zeros(3)  # its rate of change this tick
        self._lin_accel = np.zeros(3)  # [ax, ay, 0], base frame
        self.home_p = np.zeros(2)
        self.home_R = np.eye(3)
        self._desired = np.zeros(3)

    def start(self, model: RobotModel) -> None:
        self.home_p = model.base_p_tcp[:2].copy()
        self.home_R = model.base_R_tcp.copy()

    def update(self, model: RobotModel, P_xy: np.ndarray, yaw: bool) -> np.ndarray:
        """The base's velocity setpoint for this tick, from the TCP offset projected by P_xy (the
        horizontal task projector, agents/selection.py)."""
        v = self._desired
        v[:2] = self.k * P_xy.dot(model.base_p_tcp[:2] - self.home_p)
        v[2] = self.k_yaw * pin.log3(model.base_R_tcp.dot(self.home_R.T))[2] if yaw else 0.0
        dv = np.minimum(np.maximum(v - self.cmd, -self.dv_max), self.dv_max)
        np.divide(dv, self.dt, out=self.accel)
        self._lin_accel[:2] = self.accel[:2]
        self.cmd += dv
        return self.cmd

    def linear_acceleration(self) -> np.ndarray:
        """The setpoint's acceleration as a 3-vector in the base frame (m/s²)."""
        return self._lin_accel
