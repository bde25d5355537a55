"""A team member's estimate of its own share of a held load, with no communication (issue 4).

Holding still, an agent sees in its wrist wrench only what its own model does not yet explain.
Along gravity ĝ (unit, base frame) the force it misses is (m − m̂) g, so m̂ integrates
(f_ext · ĝ) / g. The moment it misses about the TCP is g (u − û) × ĝ with u = m c, and only the
part of u perpendicular to gravity shows: û⊥ integrates (ĝ × τ_ext) / g. A static pose cannot
observe the component of c along gravity, nor tell a sensor bias from load (so the sensor is
tared before the grasp closes, NOTES §5b). In a team, û is "the moment I currently supply",
set by the arms' compliance, not the load's CoM; both force and moment are fed forward, or the
shares shift (NOTES §5b). Both integrators are rate limited, so the take-over never steps the
torque: 2 kg/s at 0.6 m of lever is 0.012 N·m per tick.

Take-over, then refinement: the integrators run fast (time constant 1/gain) until the residual
has stayed under `settled_kg` for `settle_s`, then slowly (`refine_gain`), so the estimate keeps
refining online as the load moves and the team shifts its load, while a leader's push of a few
seconds moves the share only a little (an agent cannot tell guidance from load, §3).
"""

from __future__ import annotations

import numpy as np

from agents.model import GRAVITY


class ShareEstimator:
    def __init__(self, dt: float, gain: float = 3.0, rate_kg_s: float = 2.0,
                 rate_kgm_s: float = 0.5, refine_gain: float = 0.05, settled_kg: float = 0.05,
                 settle_s: float = 0.5):
        self.dt, self.gain, self.refine_gain = dt, gain, refine_gain
        self.max_dm, self.max_du = rate_kg_s * dt, rate_kgm_s * dt
        self.settled_kg, self.settle_ticks = settled_kg, round(settle_s / dt)
        self.mass = 0.0
        self.u = np.zeros(3)  # m·c in the base frame, about the TCP
        self.quiet = 0        # ticks the residual has stayed small
        self.settled = False

    def update(self, wrench: np.ndarray, gravity: np.ndarray) -> None:
        """One tick of the estimated external wrench at the TCP (base frame) and ĝ (base)."""
        missing = float(wrench[:3].dot(gravity)) / GRAVITY  # kg this agent's model misses
        if not self.settled:
            self.quiet = self.quiet + 1 if abs(missing) < self.settled_kg and self.mass > 0 else 0
            self.settled = self.quiet >= self.settle_ticks
        gain = self.refine_gain if self.settled else self.gain
        dm = gain * missing * self.dt
        self.mass += min(max(dm, -self.max_dm), self.max_dm)
        self.mass = max(self.mass, 0.0)
        du = gain * np.cross(gravity, wrench[3:]) / GRAVITY * self.dt
        self.u += np.clip(du, -self.max_du, self.max_du)

    def com_tcp(self, base_R_tcp: np.ndarray) -> np.ndarray:
        """The share's centre of mass relative to the TCP, in the TCP frame."""
        if self.mass < 1e-3:
            return np.zeros(3)
        return base_R_tcp.T.dot(self.u / self.mass)
