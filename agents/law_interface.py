"""What a control law reads each tick (`Observation`) and what the agent asks of it (`ControlLaw`):
the decoupled law (agents/controller.py) and the baselines (agents/baselines.py) both meet it."""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np

from agents.context_switch import Switch
from agents.model import RobotModel


class Observation(NamedTuple):
    """What a law reads each tick, besides the model."""

    t: float  # s
    q: np.ndarray  # (n,) rad
    dq: np.ndarray  # (n,) rad/s
    ddq: np.ndarray  # (n,) rad/s², from the wrench estimator's filtered q̇
    wrench: np.ndarray  # (6,) estimated external wrench at the TCP, base frame [N, N·m]
    heading: float  # rad: the base's yaw in the shared frame


class ControlLaw(Protocol):
    switches: list[Switch]

    def start(self, model: RobotModel, obs: Observation) -> None:
        """Called once, with the model updated at the first reading."""

    def torque(self, model: RobotModel, obs: Observation) -> np.ndarray:
        """Joint torque for this tick, compensation included."""

    def base_follows(self) -> tuple[np.ndarray, bool]:
        """The horizontal directions (2×2 projector, base frame) and whether yaw a mobile base
        follows."""

    def set_share_mass(self, m: float) -> None:
        """A new belief about the load share (kg)."""

    def set_grasp(self, closed: bool) -> None:
        """The robot's own grasp, as its sensors show it: closed on the load, or open."""
