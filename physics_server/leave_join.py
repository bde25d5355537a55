"""The team's helpers leave and join (docs/leave-join.md): a grasp opened, a robot asked back, its
grasp closed at its handle and its weld stiffened; the `Simulation`'s (physics_server/simulation.py)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from physics_server.safe_stop import Guards
from physics_server.world import World
from swarm.config import SwarmConfig
from swarm.record_format import GRASP, JOIN, RELEASE

REGRASP_SOFT_S = 0.1  # s: the time constant a weld that closes again starts from
REGRASP_RAMP_S = 0.3  # s: and how long it takes to stiffen to the configured one


class LeaveJoin:
    """What `Simulation` does when a helper leaves or joins the team."""

    if TYPE_CHECKING:  # what it takes of its Simulation
        cfg: SwarmConfig
        world: World
        n: int
        guards: Guards
        joining: np.ndarray
        released: np.ndarray
        grasped_again: np.ndarray
        grips_refused: np.ndarray
        _stiffening: dict[int, float]

        @property
        def time(self) -> float: ...

        def emit(self, kind: str, robot: int, detail: str, data: dict[str, Any] | None = None) -> None: ...

        def _no_robot(self, i: int) -> str: ...

    def _grip(self, i: int, grip: str) -> None:
        """Robot i's own gripper command: "open" lets go; "close" takes hold if its hand is at
        its handle (within `world.grasp_reach_m` and `grasp_reach_rad`), else nothing closes
        and it is counted (`grips_refused`)."""
        grasped = self.world.grasped(i)
        if grip == "open" and grasped:
            self.release_robot(i, "its own gripper")
        elif grip == "close" and not grasped:
            err = self._take_hold(i, "its own gripper")
            if err is not None:
                self.grips_refused[i] += 1

    def release_robot(self, i: int, why: str = "by the operator") -> str | None:
        """Open robot i's grasp: it lets go of the load and leaves the team (its agent sees its
        own grasp open, nothing else). A one-line error if it cannot."""
        if not 0 <= i < self.n:
            return self._no_robot(i)
        if not self.world.grasped(i):
            return f"robot {i} holds nothing to let go of"
        self.world.open_grasp(i)
        self.released[i] += 1
        self.emit(RELEASE, i, f"robot {i} lets go of the load ({why})", {"why": why})
        return None

    def grasp_robot(self, i: int, why: str = "by the operator") -> str | None:
        """Ask robot i to join: if its hand is at its handle (within `world.grasp_reach_m` and
        `grasp_reach_rad`), its grasp closes now; else its sensors show it its handle until its
        own gripper closes there (the agent approaches, tares and closes, agents/membership.py).
        A one-line error if it cannot be asked."""
        if not 0 <= i < self.n:
            return self._no_robot(i)
        if self.world.grasped(i):
            return f"robot {i} holds the load already"
        if self.guards.stopped[i]:
            return f"robot {i} is in a safe stop; reset it first"
        if self._take_hold(i, why) is None:
            return None
        if not self.joining[i]:
            self.joining[i] = True
            dist, _ = self.world.grasp_error(i)
            self.emit(JOIN, i, f"robot {i} is asked to join ({why}); its hand is {100 * dist:.1f} cm away")
        return None

    def _take_hold(self, i: int, why: str) -> str | None:
        """Close robot i's grasp if its hand is at its handle; the one-line reason if not."""
        wc = self.cfg.world
        dist, angle = self.world.grasp_error(i)
        if dist > wc.grasp_reach_m or angle > wc.grasp_reach_rad:
            return (
                f"robot {i}'s hand is {100 * dist:.1f} cm and {math.degrees(angle):.1f}° from its grasp "
                f"(reach {100 * wc.grasp_reach_m:g} cm, {math.degrees(wc.grasp_reach_rad):.1f}°)"
            )
        self.world.close_grasp(i)
        self._stiffening[i] = self.time  # the weld comes in soft and stiffens (`_stiffen`)
        self.joining[i] = False
        self.grasped_again[i] += 1
        self.emit(GRASP, i, f"robot {i} takes hold of the load ({why})", {"why": why, "reach_m": dist})
        return None

    def _stiffen(self) -> None:
        """A weld that closed again comes in soft: its time constant falls from
        `REGRASP_SOFT_S` to the configured one over `REGRASP_RAMP_S`, geometrically, so what is
        left of the hand's motion relative to its handle (under 1 cm/s, agents/membership.py)
        is taken up over a tenth of a second instead of in one step."""
        if not self._stiffening:
            return
        m, stiff = self.world.model, float(self.cfg.world.weld_solref[0])
        for i, t0 in list(self._stiffening.items()):
            a = min(1.0, (self.time - t0) / REGRASP_RAMP_S)
            m.eq_solref[self.world.grasp_eqs[i], 0] = REGRASP_SOFT_S ** (1.0 - a) * stiff**a
            if a >= 1.0:
                del self._stiffening[i]
