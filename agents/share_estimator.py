"""A team member's estimate of its own share of a held load, with no communication (issue 4).

Holding still, an agent sees in its wrist wrench only what its own model does not yet explain.
Along gravity ĝ (unit, base frame) the force it misses is (m − m̂) g, so m̂ integrates
(f_ext · ĝ) / g. The moment it misses about the TCP is g (u − û) × ĝ with u = m c, and only the
part of u perpendicular to gravity shows: û⊥ integrates (ĝ × τ_ext) / g. A static pose cannot
observe the component of c along gravity, nor tell a sensor bias from load (so the sensor is
tared before the grasp closes, docs/estimators.md). In a team, û is "the moment I currently supply",
set by the arms' compliance, not the load's CoM; both force and moment are fed forward, or the
shares shift (docs/estimators.md). Both integrators are rate limited, so the take-over never steps the
torque: 2 kg/s at 0.6 m of lever is 0.012 N·m per tick.

Take-over, then refinement: the integrators run fast (time constant 1/gain) until the residual
(low-passed over `smooth_s`, so sensor noise and base jitter do not reset it) has stayed under
`settled_kg` for `settle_s` with at least `min_take_kg` taken over (a load still resting on
its support leaves no residual, and must not count as settled), then slowly (`refine_gain`),
so the estimate keeps refining online as the load moves and the team shifts its load. An agent
cannot tell guidance from load (§3), so refinement only absorbs small residuals: a force residual beyond
`refine_band_kg` or a moment residual beyond `refine_band_kgm` is a leader's signal (the switch
thresholds are 5 N and 0.5 N·m), and while one lasts the estimate holds still.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from agents.model import GRAVITY
from swarm.config import ShareEstimatorConfig


class ShareEstimator:
    def __init__(self, dt: float, cfg: ShareEstimatorConfig = ShareEstimatorConfig()):
        """Args:
        dt: the control period (s).
        cfg: gains, rate limits and bands.
        """
        self.dt, self.gain, self.refine_gain = dt, cfg.gain, cfg.refine_gain
        self.max_dm, self.max_du = cfg.rate_kg_s * dt, cfg.rate_kgm_s * dt
        self.settled_kg, self.settle_ticks = cfg.settled_kg, round(cfg.settle_s / dt)
        self.band_kg, self.band_kgm2 = cfg.refine_band_kg, cfg.refine_band_kgm**2
        self.neg_max_du = -self.max_du
        self.smooth = dt / cfg.smooth_s
        self.missing_lp = 0.0
        self.min_take = cfg.min_take_kg
        self.mass = 0.0
        self.u = np.zeros(3)  # m·c in the base frame, about the TCP
        self.quiet = 0  # ticks the residual has stayed small
        self.settled = False

    def update(self, wrench: np.ndarray, gravity: np.ndarray) -> None:
        """One tick of the estimated external wrench at the TCP (base frame) and ĝ (base)."""
        missing = float(wrench[:3].dot(gravity)) / GRAVITY  # kg this agent's model misses
        self.missing_lp += self.smooth * (missing - self.missing_lp)
        if not self.settled:
            self.quiet = (
                self.quiet + 1 if abs(self.missing_lp) < self.settled_kg and self.mass >= self.min_take else 0
            )
            self.settled = self.quiet >= self.settle_ticks
        gain = self.refine_gain if self.settled else self.gain
        missing_u = pin.skew(gravity).dot(wrench[3:]) / GRAVITY  # kg·m of moment it misses (ĝ × τ)
        if self.settled and (
            abs(self.missing_lp) > self.band_kg or missing_u.dot(missing_u) > self.band_kgm2
        ):
            return  # a leader's signal, not load: hold the estimate
        dm = gain * missing * self.dt
        self.mass += min(max(dm, -self.max_dm), self.max_dm)
        self.mass = max(self.mass, 0.0)
        self.u += np.minimum(np.maximum(gain * self.dt * missing_u, self.neg_max_du), self.max_du)

    def com_tcp(self, base_R_tcp: np.ndarray) -> np.ndarray:
        """The share's centre of mass relative to the TCP, in the TCP frame."""
        if self.mass < 1e-3:
            return np.zeros(3)
        out: np.ndarray = base_R_tcp.T.dot(self.u / self.mass)
        return out
