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

Unless it is a lost helper's weight (issue 15, docs/share-adaptation.md): when a helper lets go,
the weight it carried falls on the others, and each sees a force residual along gravity that
persists while the load does not move along gravity. So a force residual beyond the band that
has lasted `relearn_s` while the hand's speed along gravity stayed under `still_mps` is load:
the estimate takes it over at the take-over's gain until the residual is under `relearned_kg`,
and refines from there. A leader's push along a followed dimension moves the load, and one across
the load's weight (horizontal) leaves f·ĝ alone, so neither is learned. A leader pressing the
load down (or lifting it) along a held dimension for longer than `relearn_s` is, and that is
this test's failure case.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from agents.model import GRAVITY
from swarm.config_agent import ShareEstimatorConfig

# entries of the estimator's state and of its constants (`integrate`)
MASS, MISSING_LP, QUIET, SETTLED, HELD = range(5)  # HELD: ticks a force residual has persisted
GAIN, REFINE_GAIN, MAX_DM, MAX_DU, SETTLED_KG, SETTLE_TICKS = range(6)
BAND_KG, BAND_KGM2, SMOOTH, MIN_TAKE, DT, RELEARN_TICKS, STILL, RELEARNED_KG = range(6, 14)


@njit(cache=True, nogil=True)
def integrate(
    wrench: np.ndarray, gravity: np.ndarray, state: np.ndarray, u: np.ndarray, c: np.ndarray, v_g: float
) -> None:  # pragma: no cover (compiled)
    """One tick of `ShareEstimator.update` (compiled), in place: `state` holds the entries named
    above (the mass in kg, the low-passed residual in kg, the quiet ticks, settled 0/1, the ticks
    a force residual beyond the band has persisted with the hand still along gravity), `u` (3,)
    the moment m·c (kg·m, base frame), `c` the constants, `v_g` the hand's speed along gravity
    (m/s)."""
    missing = (wrench[0] * gravity[0] + wrench[1] * gravity[1] + wrench[2] * gravity[2]) / GRAVITY
    state[MISSING_LP] += c[SMOOTH] * (missing - state[MISSING_LP])
    settled = state[SETTLED] > 0.0
    if not settled:
        if abs(state[MISSING_LP]) < c[SETTLED_KG] and state[MASS] >= c[MIN_TAKE]:
            state[QUIET] += 1.0
        else:
            state[QUIET] = 0.0
        settled = state[QUIET] >= c[SETTLE_TICKS]
        state[SETTLED] = 1.0 if settled else 0.0
    gain = c[REFINE_GAIN] if settled else c[GAIN]
    # ĝ × τ over g: the moment this agent's model misses (kg·m)
    g0, g1, g2 = gravity[0], gravity[1], gravity[2]
    t0, t1, t2 = wrench[3], wrench[4], wrench[5]
    mu0 = (-g2 * t1 + g1 * t2) / GRAVITY
    mu1 = (g2 * t0 - g0 * t2) / GRAVITY
    mu2 = (-g1 * t0 + g0 * t1) / GRAVITY
    beyond = abs(state[MISSING_LP]) > c[BAND_KG]
    if settled and state[HELD] >= c[RELEARN_TICKS]:  # taking a lost helper's weight over
        if abs(state[MISSING_LP]) < c[RELEARNED_KG]:
            state[HELD] = 0.0  # done: refine from here
    elif settled and beyond and abs(v_g) < c[STILL]:
        state[HELD] += 1.0  # a force residual, and the load still along gravity: load, if it lasts
    else:
        state[HELD] = 0.0
    if settled and state[HELD] >= c[RELEARN_TICKS]:
        gain = c[GAIN]  # a lost helper's weight: take it over, down to RELEARNED_KG
    elif settled and (beyond or mu0 * mu0 + mu1 * mu1 + mu2 * mu2 > c[BAND_KGM2]):
        return  # a leader's signal, not load: hold the estimate
    dm = gain * missing * c[DT]
    state[MASS] += min(max(dm, -c[MAX_DM]), c[MAX_DM])
    state[MASS] = max(state[MASS], 0.0)
    gdt, du = gain * c[DT], c[MAX_DU]
    u[0] += min(max(gdt * mu0, -du), du)
    u[1] += min(max(gdt * mu1, -du), du)
    u[2] += min(max(gdt * mu2, -du), du)


def exercise() -> None:
    """Call the kernel once with the agent's types (compiles or loads it)."""
    integrate(np.zeros(6), np.array([0.0, 0.0, -1.0]), np.zeros(5), np.zeros(3), np.ones(14), 0.0)


KERNELS = (integrate,)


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
        self.smooth = dt / cfg.smooth_s
        self.min_take = cfg.min_take_kg
        c = np.zeros(14)  # the compiled step's constants, by the names above
        c[GAIN], c[REFINE_GAIN], c[MAX_DM], c[MAX_DU] = self.gain, self.refine_gain, self.max_dm, self.max_du
        c[SETTLED_KG], c[SETTLE_TICKS], c[BAND_KG] = self.settled_kg, self.settle_ticks, self.band_kg
        c[BAND_KGM2], c[SMOOTH], c[MIN_TAKE], c[DT] = self.band_kgm2, self.smooth, self.min_take, dt
        c[RELEARN_TICKS], c[STILL], c[RELEARNED_KG] = (
            round(cfg.relearn_s / dt),
            cfg.still_mps,
            cfg.relearned_kg,
        )
        self._constants = c
        self._state = np.zeros(5)  # mass, the low-passed residual, quiet ticks, settled, held
        self.u = np.zeros(3)  # m·c in the base frame, about the TCP
        self._resume: tuple[float, np.ndarray] | None = None  # (kg, kg·m base frame) to ramp to
        self._ramp = 0.0  # kg: how far the ramp to it has come

    def resume(self, mass: float, u: np.ndarray) -> None:
        """Take up a share this agent carried before (its own memory, `TeamShareEstimate`): the
        estimate ramps to `mass` (kg) and the moment to `u` (kg·m, base frame) at the rate limits,
        on top of what the take-over integrates meanwhile, and then counts as settled, so the
        refinement and the relearn test (a changed team) go on from there."""
        self._resume = (max(0.0, float(mass)), np.array(u, dtype=float))
        self._ramp = 0.0

    @property
    def mass(self) -> float:
        """The estimated share (kg)."""
        return float(self._state[MASS])

    @property
    def quiet(self) -> int:
        """Ticks the residual has stayed small."""
        return int(self._state[QUIET])

    @property
    def settled(self) -> bool:
        """The take-over is done: refinement from now on."""
        return bool(self._state[SETTLED])

    @property
    def relearning(self) -> bool:
        """A persistent force residual is being taken over as load (a lost helper's weight)."""
        return bool(self._state[HELD] >= self._constants[RELEARN_TICKS])

    def update(self, wrench: np.ndarray, gravity: np.ndarray, v_g: float = 0.0) -> None:
        """One tick of the estimated external wrench at the TCP (base frame), ĝ (base) and the
        hand's speed along gravity (m/s), in the compiled step (`integrate`)."""
        integrate(wrench, gravity, self._state, self.u, self._constants, v_g)
        if self._resume is not None:
            self._ramp_to(*self._resume)

    def _ramp_to(self, mass: float, u: np.ndarray) -> None:
        """The ramp's next tick: it rises at the rate limit whatever the take-over integrates,
        and the estimate is held at least at it."""
        self._ramp = min(mass, self._ramp + self.max_dm)
        state, frac = self._state, self._ramp / mass if mass > 0 else 1.0
        if state[MASS] < self._ramp:
            state[MASS] = self._ramp
            self.u[:] = u * frac
        if self._ramp >= mass:
            state[SETTLED], self._resume = 1.0, None

    def com_tcp(self, base_R_tcp: np.ndarray) -> np.ndarray:
        """The share's centre of mass relative to the TCP, in the TCP frame."""
        if self.mass < 1e-3:
            return np.zeros(3)
        out: np.ndarray = base_R_tcp.T.dot(self.u / self.mass)
        return out
