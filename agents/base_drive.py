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
from numba import njit

from agents.model import GRAVITY, RobotModel
from swarm.config_agent import BaseDriveConfig


@njit(cache=True, nogil=True)
def drive(
    P_xy: np.ndarray,
    p: np.ndarray,
    home_p: np.ndarray,
    yaw_err: float,
    gains: np.ndarray,
    dv_max: np.ndarray,
    state: np.ndarray,
) -> None:  # pragma: no cover (compiled)
    """One tick of `BaseDrive.update` (compiled), in place.

    Args:
        P_xy: (2, 2) the horizontal task projector; p: (3,) the TCP position; home_p: (2,) its
            start (base frame).
        yaw_err: the TCP's yaw from its start (rad), 0 when yaw is not followed.
        gains: [k, k_yaw, dt, g].
        dv_max: (3,) the most the setpoint may change in one tick.
        state: (4, 3) the desired velocity, the setpoint [vx, vy, ω], its rate of change, and
            [ax, ay, 0] / g.
    """
    k, k_yaw, dt, g = gains[0], gains[1], gains[2], gains[3]
    desired, cmd, accel, lin = state[0], state[1], state[2], state[3]
    e0, e1 = p[0] - home_p[0], p[1] - home_p[1]
    desired[0] = k * (P_xy[0, 0] * e0 + P_xy[0, 1] * e1)
    desired[1] = k * (P_xy[1, 0] * e0 + P_xy[1, 1] * e1)
    desired[2] = k_yaw * yaw_err
    for i in range(3):
        dv = min(max(desired[i] - cmd[i], -dv_max[i]), dv_max[i])
        accel[i] = dv / dt
        cmd[i] += dv
    lin[0] = accel[0] / g
    lin[1] = accel[1] / g


def exercise() -> None:
    """Call the kernel once with the agent's types (compiles or loads it)."""
    z3 = np.zeros(3)
    drive(np.eye(2), z3, np.zeros(2), 0.0, np.ones(4), z3, np.zeros((4, 3)))


KERNELS = (drive,)


class BaseDrive:
    def __init__(self, cfg: BaseDriveConfig, dt: float):
        """Args:
        cfg: gains and acceleration limits.
        dt: the control period (s).
        """
        self.k, self.k_yaw, self.dt = cfg.base_gain, cfg.base_yaw_gain, dt
        self._gains = np.array([self.k, self.k_yaw, dt, GRAVITY])
        self.dv_max = np.array([cfg.base_accel] * 2 + [cfg.base_yaw_accel]) * dt
        self._state = np.zeros((4, 3))  # what the compiled step updates (`drive`)
        # views: the desired velocity, the [vx, vy, ω] setpoint (base frame), its rate of change
        # this tick, and [ax, ay, 0] / g
        self._desired, self.cmd, self.accel, self._lin_accel_g = self._state
        self.home_p = np.zeros(2)
        self.home_R = np.eye(3)

    def start(self, model: RobotModel) -> None:
        self.home_p = model.base_p_tcp[:2].copy()
        self.home_R = model.base_R_tcp.copy()

    def update(self, model: RobotModel, P_xy: np.ndarray, yaw: bool) -> np.ndarray:
        """The base's velocity setpoint for this tick, from the TCP offset projected by P_xy (the
        horizontal task projector, agents/selection.py), and in yaw, if it is followed, from the
        TCP's yaw since the start (Pinocchio's SO(3) log): v = K P (p − p₀), rate limited."""
        yaw_err = float(pin.log3(model.base_R_tcp.dot(self.home_R.T))[2]) if yaw else 0.0
        drive(P_xy, model.base_p_tcp, self.home_p, yaw_err, self._gains, self.dv_max, self._state)
        return self.cmd

    def apparent_gravity(self, sensed: np.ndarray) -> np.ndarray:
        """The apparent gravity direction (base frame): the sensed one less the base's known
        acceleration over g."""
        out: np.ndarray = sensed - self._lin_accel_g
        return out
