"""A helper leaves the team and joins it again, knowing only its own readings (issue 15).

Nobody tells an agent that it has left or that it should join. It sees its own grasp open (its
gripper's state is its own reading), and while it is asked to join, a camera on its hand sees
its own handle on the load (`SensorReading.handle`: where its TCP must be to grasp, in its base
frame). From those alone:

- **Holding** (the grasp is closed): the team's law runs (agents/controller.py). This module does
  nothing.
- **Away** (the grasp opened): the hand holds nothing, so the agent's model carries no share
  (agents/load_belief.py, `let_go`). A Cartesian impedance (the hold law's gains) moves its
  setpoint back `retreat_m` along the hand's approach axis (−z of the TCP) at `reach_speed`, clear
  of the load, and holds there. A mobile base stands still.
- **Approach** (its handle is in view): the setpoint moves to `standoff_m` short of the handle,
  at `reach_speed` and `reach_turn`. The handle is re-read every tick, so a load that moves is
  followed: the handle's own twist in the base frame (its readings' difference over their time,
  low-passed over `HANDLE_FILTER_S`) is the setpoint's velocity, so the damping does not drag the
  hand behind a handle that is carried along (measured in leave_join: the hand trailed a handle
  moving at 3 cm/s in its base frame by 5 mm, over the 3 mm it must be within). A mobile base
  drives so that the hand comes back to where it was on the base when it let go: the base's own
  drive (agents/base_drive.py) in every horizontal direction and yaw. The base, not the arm,
  covers the distance.
- **Tare**: at the standoff, once still relative to its handle (the load may still be carried),
  the wrist is tared again for `rejoin_tare_s` with the hand free, so the share estimate starts
  from a true zero, as at the first grasp.
- **Insert**: the setpoint moves onto the handle.
- **Close**: the agent commands its own gripper closed. The world takes hold only if the hand is
  at its handle. Once its grasp reads closed, the team's law starts afresh there and the share is
  taken up again (`take_hold`). A close that does not take hold within `close_timeout_s` goes
  back to the approach.

The free hand's law is the hold law's impedance about a moving setpoint:
τ = Jᵀ(K e + D (v_h − v)) + τ_self + C q̇ + g, with v_h the handle's twist (zero while away), e
the pose error of the TCP from the setpoint (the SO(3) log for its orientation) and τ_self the
self-motion's posture term.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from agents.baselines import HoldController
from agents.model import RobotModel
from swarm.config_agent import BaselineGains, MembershipConfig

HOLDING, AWAY, APPROACH, TARE, INSERT, CLOSE = ("holding", "away", "approach", "tare", "insert", "close")
STILL_MPS = 0.01  # m/s: a hand this slow relative to its handle is still (for the tare)
HANDLE_FILTER_S = 0.05  # s: the time constant of the handle's twist estimate


class Step(NamedTuple):
    """What the membership asks of this tick.

    Attributes:
        tau: (7,) N·m, the free hand's torque.
        grip: "close" while it closes its gripper, else None.
        base_follows: the base follows the hand in every direction (approaching), or stands still.
        tare: start the wrist's tare this tick.
    """

    tau: np.ndarray
    grip: str | None
    base_follows: bool
    tare: bool


def pose_of(handle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(position (3,), rotation (3, 3)) of a 7-vector pose [position, quaternion wxyz]."""
    w, x, y, z = handle[3:7]
    R: np.ndarray = pin.Quaternion(w, x, y, z).normalized().matrix()
    return np.asarray(handle[:3], float).copy(), R


class Membership:
    """The leave-and-join state of one agent, from its own grasp and its view of its handle."""

    def __init__(self, *, cfg: MembershipConfig, gains: BaselineGains, k_posture: float, dt: float):
        """Args:
        cfg: distances, speeds and times of leaving and joining.
        gains: the hold law's stiffness and damping, for the free hand.
        k_posture: the self-motion's posture stiffness (N·m/rad).
        dt: the control period (s).
        """
        self.cfg, self.dt = cfg, dt
        self.phase = HOLDING
        self.hand = HoldController(gains, k_posture)
        self.goal_p, self.goal_R = np.zeros(3), np.eye(3)
        self.t_phase = 0.0  # s: when the current phase began
        self.handle_v = np.zeros(6)  # the handle's twist in the base frame (m/s, rad/s), filtered
        self._seen: tuple[float, np.ndarray, np.ndarray] | None = None  # the last (t, p, R) read
        self.log: list[tuple[float, str]] = []  # (t, phase) at each change

    def _enter(self, phase: str, t: float) -> None:
        self.phase, self.t_phase = phase, t
        self.log.append((t, phase))

    def let_go(self, model: RobotModel, q: np.ndarray, t: float) -> None:
        """Its grasp opened: hold the hand where it is, then back it off along its approach axis."""
        self.hand.start_at(model, q)
        self._seen, self.handle_v[:] = None, 0.0
        R = model.base_R_tcp
        self.goal_p = model.base_p_tcp - self.cfg.retreat_m * R[:, 2]
        self.goal_R = R.copy()
        self._enter(AWAY, t)

    def _follow(self, t: float, p: np.ndarray, R: np.ndarray) -> None:
        """Update the handle's twist from a new reading at `t`; it is the hand setpoint's."""
        if self._seen is not None and t > self._seen[0]:
            t0, p0, R0 = self._seen
            h = t - t0
            raw = np.concatenate([(p - p0) / h, pin.log3(R.dot(R0.T)) / h])
            self.handle_v += (h / (HANDLE_FILTER_S + h)) * (raw - self.handle_v)
        self._seen = (t, p, R)
        self.hand.v0[:] = self.handle_v

    def took_hold(self, t: float) -> None:
        """Its grasp closed: the team's law takes over."""
        self._enter(HOLDING, t)

    def step(
        self, model: RobotModel, q: np.ndarray, dq: np.ndarray, t: float, handle: np.ndarray | None
    ) -> Step:
        """This tick's free-hand torque, gripper command and base mode, while it is not holding
        (the team's law runs then, and this is not asked)."""
        c, tare = self.cfg, False
        if handle is not None:
            hp, hR = pose_of(handle)
            self._follow(t, hp, hR)
            if self.phase == AWAY:
                self._enter(APPROACH, t)
            if self.phase in (APPROACH, TARE):
                self.goal_p, self.goal_R = hp - c.standoff_m * hR[:, 2], hR
            else:  # insert, close: onto the handle
                self.goal_p, self.goal_R = hp, hR
        elif self.phase != AWAY:  # its handle out of view (no longer asked to join): stay clear
            self.let_go(model, q, t)
        hand = self.hand
        hand.move_towards(self.goal_p, self.goal_R, c.reach_speed * self.dt, c.reach_turn * self.dt)
        arrived = np.array_equal(hand.p0, self.goal_p) and np.array_equal(hand.R0, self.goal_R)
        there = arrived and hand.at(model, c.at_m, c.at_rad)
        still = np.linalg.norm(model.base_v_tcp[:3] - self.handle_v[:3]) < STILL_MPS
        if self.phase == APPROACH and there and still:
            self._enter(TARE, t)
            tare = True
        elif self.phase == TARE and t - self.t_phase >= c.rejoin_tare_s:
            self._enter(INSERT, t)
        elif self.phase == INSERT and there:
            self._enter(CLOSE, t)
        elif self.phase == CLOSE and t - self.t_phase >= c.close_timeout_s:
            self._enter(APPROACH, t)  # it did not take hold: back to the standoff, and again
        grip = "close" if self.phase == CLOSE else None
        follows = self.phase != AWAY
        return Step(hand.torque_at(model, q, dq), grip, follows, tare)
