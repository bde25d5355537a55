"""Each robot's watchdog and safe stop, as the Franka Control Interface does it (docs/safety.md).

A robot is latched into a safe stop when its commands stop (20 consecutive ticks without an
accepted command in real time; no answer for `server.watchdog_s` of wall time in lockstep), when
its agent reports a fault, or when it sends a non-finite command. A stopped robot's joints are
held by its brakes (stiff joint constraints in MuJoCo, not a frozen state), its motors are off and
its base is commanded to zero velocity; with `server.stop_mode = "release"` it also opens its
grasp. It stays stopped until an operator resets it. After a reset its brakes stay on while the
torque limiter ramps the motor torque up from zero to its agent's command at the rate limit, and
release once the command is reached, so the handover never steps the torque.
"""

from __future__ import annotations

import logging
from typing import Any, NamedTuple

import numpy as np

log = logging.getLogger("swarm.server")


class StopRecord(NamedTuple):
    """One latch of a safe stop (or a reset of one)."""

    robot: int
    t: float  # s of sim time
    tick: int
    reason: str

    def as_dict(self) -> dict[str, Any]:
        return {"robot": self.robot, "t": self.t, "tick": self.tick, "reason": self.reason}


class Guards:
    """The safety state of every robot: stops, resets, missed ticks and command sources."""

    def __init__(self, n: int, missed_ticks_limit: int):
        """Args:
        n: the number of robots.
        missed_ticks_limit: consecutive ticks without an accepted command that latch a stop
            (real time only; lockstep waits instead).
        """
        self.n, self.missed_ticks_limit = n, missed_ticks_limit
        self.stopped = np.zeros(n, bool)
        self.resuming = np.zeros(n, bool)  # reset, brakes still on until the torque has ramped
        self.consecutive = np.zeros(n, int)  # ticks in a row without an accepted command
        self._counting = False  # some count above is not zero
        self.missed = np.zeros(n, int)  # ticks without an accepted command, per robot
        self.owner: list[Any] = [None] * n  # the Zenoh source of each robot's accepted commands
        self.foreign_warned = np.zeros(n, bool)
        self.stops: list[StopRecord] = []
        self.resets: list[StopRecord] = []

    @property
    def active(self) -> np.ndarray:
        """Robots that are not stopped (a view-free copy)."""
        return ~self.stopped

    def latch(self, i: int, t: float, tick: int, reason: str) -> bool:
        """Latch robot i's stop; False if it was stopped already."""
        if self.stopped[i]:
            return False
        self.stopped[i], self.resuming[i] = True, False
        self.stops.append(StopRecord(i, t, tick, reason))
        log.error(f"swarm-server: robot {i} stopped at t={t:.3f} s: {reason}")
        return True

    def unlatch(self, i: int, t: float, tick: int) -> bool:
        """An operator's reset: robot i resumes (a new agent may take over); False if it was
        not stopped."""
        if not self.stopped[i]:
            return False
        self.stopped[i], self.resuming[i] = False, True
        self.consecutive[i] = 0
        self.owner[i] = None
        self.foreign_warned[i] = False
        self.resets.append(StopRecord(i, t, tick, "operator reset"))
        log.warning(f"swarm-server: robot {i} reset by the operator at t={t:.3f} s")
        return True

    def accepts_source(self, i: int, source: Any) -> bool:
        """Whether a command from `source` may control robot i: the first source whose command
        is accepted owns the robot until a reset."""
        owner = self.owner[i]
        if owner is None or owner == source:
            return True
        if not self.foreign_warned[i]:
            self.foreign_warned[i] = True
            log.warning(f"swarm-server: robot {i}: commands from a second source refused ({source})")
        return False

    def accepted(self, i: int, source: Any) -> None:
        if self.owner[i] is None:
            self.owner[i] = source
        self.consecutive[i] = 0

    def tick_missed(self, missing: np.ndarray) -> np.ndarray:
        """Count a tick in which the `missing` robots (a mask of active ones) had no accepted
        command; returns the mask of those that reached the limit."""
        self.missed += missing
        self.consecutive[missing] += 1
        self.consecutive[~missing] = 0
        self._counting = True
        return missing & (self.consecutive >= self.missed_ticks_limit)

    def tick_answered(self) -> None:
        """Count a tick in which every active robot had an accepted command."""
        if self._counting:
            self.consecutive[:] = 0
            self._counting = False

    def stats(self) -> dict[str, Any]:
        return {
            "stopped_robots": [s.as_dict() for s in self.stops],
            "resets": [s.as_dict() for s in self.resets],
            "missed_by_robot": self.missed.tolist(),
        }
