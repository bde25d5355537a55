"""The most Cartesian damping an arm's own inertia admits at the control period (issue 16,
docs/arms.md, "Damping a light wrist").

A law's damping is applied explicitly, once per tick: τ = −Jᵀ D J q̇ over a period dt. On a joint
space of inertia M, with the arm's own viscous joint friction B acting continuously (MuJoCo
integrates it implicitly, as a real joint's friction acts between ticks), one tick maps q̇ to

    q̇⁺ = (M + dt B)⁻¹ (M − dt Jᵀ D J) q̇,

whose decay rates per tick are the eigenvalues ρ of (M + dt B)⁻¹ dt Jᵀ D J. A rate beyond 2
overshoots into growth; beyond 1 each tick reverses the motion it damps. A Panda at its ready
pose has ρ ≤ 1.21 (its rotational damping about the tool axis, which its 0.76 kg hand makes
heavy enough); the Kinova's wrist, 0.8 g·m² about its last joint with no joint friction in its
URDF, has ρ ≈ 10 with the same gains, and its hand spins up within 0.2 s.

So each agent checks its own arm once, when its law starts: for the translational and the
rotational part of its damping separately, the largest ρ over the contexts it may take, and it
scales that part down to `RATE_LIMIT` (`RATE_LIMIT_LATENT` with one tick of latency) if it
is beyond. Without latency nothing changes for an arm whose inertia admits the gains (the
Panda, the UR5); with one tick an empty Panda hand keeps 0.62 of its rotational damping (its
1.21 against 0.75). A light wrist is damped as much as it can be at 1 kHz.

The bound holds while the hand is empty (its own grasp open, as its sensors show it). Holding,
the load's own inertia is part of the arm, and the agent's model of its share, a point mass at
the TCP, carries none of it: fig2's 1 kg box adds 4.3 g·m² about the Kinova's tool axis to its
0.8, and with the configured gains the Kinova holds it and follows as the Panda does, where
the bounded damping let it turn 2.7 rad under fig2's 1 N·m yaw push and the run diverged.

With one tick of latency (docs/latency.md) holding needs a bound too: fig2's box brings the
Kinova's ρ about its tool axis to about 1.6, within 2 but beyond 1, and the run diverges. The
agent does not know its load's inertia, only its share's mass m, so while holding it bounds its
damping as if the share were a body of radius of gyration `LOAD_GYRATION_RADIUS` about the TCP
(an inertia m r² on each axis of rotation): for a load of hand-held size that is a lower bound
(fig2's box has 4.3 g·m² for its 1 kg, r = 6.6 cm), so the true ρ is below the limit. Measured on
fig2 with a Kinova at one tick: holding factors 0.25 and 0.4 pass every check, 0.6 diverges; the
prior gives 0.29. A Panda's holding rates are within the limit, so nothing changes for it.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import NamedTuple, Protocol

import numpy as np

RATE_LIMIT = 1.5  # the largest decay per tick ρ a damping block may give (2: unstable)
# With one tick of latency (the command computed from tick k's state acts during k+1) a mode
# follows q̇⁺ = a q̇ − ρ q̇⁻, whose roots multiply to ρ: it grows once ρ > 1. The limit keeps the
# same 0.75 of the stability bound as `RATE_LIMIT` does of 2.
RATE_LIMIT_LATENT = 0.75
# The radius of gyration (m) a held share is taken to have about the TCP, for the holding bound
# under latency (module doc): a lower bound for a load of hand-held size.
LOAD_GYRATION_RADIUS = 0.05


def rate_limit(latency_ticks: int) -> float:
    """The largest ρ a damping block may give when commands act `latency_ticks` late (0 or 1)."""
    return RATE_LIMIT if latency_ticks == 0 else RATE_LIMIT_LATENT


class ArmInertia(Protocol):
    """What the bound reads of an arm at a configuration (`agents.model.RobotModel` has it)."""

    @property
    def base_J_tcp(self) -> np.ndarray: ...  # (6, n) the TCP's Jacobian, base frame
    @property
    def M_c(self) -> np.ndarray: ...  # (n, n) the joint-space inertia with the share
    @property
    def joint_damping(self) -> np.ndarray: ...  # (n,) the URDF's viscous joint friction


class InertiaSnapshot(NamedTuple):
    """An `ArmInertia` kept from one configuration (the law's start), to bound again later."""

    base_J_tcp: np.ndarray
    M_c: np.ndarray
    joint_damping: np.ndarray

    @classmethod
    def of(cls, model: ArmInertia) -> InertiaSnapshot:
        return cls(model.base_J_tcp.copy(), model.M_c.copy(), np.array(model.joint_damping, float))


class DampingScale(NamedTuple):
    """How much of each damping block an arm keeps, and the rates it had.

    Attributes:
        pos, rot: the factor on the translational and the rotational damping (≤ 1).
        rate_pos, rate_rot: their largest decay per tick ρ before scaling.
    """

    pos: float
    rot: float
    rate_pos: float
    rate_rot: float


def decay_rate(model: ArmInertia, D: np.ndarray, dt: float, load_inertia: float = 0.0) -> float:
    """The largest eigenvalue ρ of (M + dt B)⁻¹ dt Jᵀ D J (module doc), at the model's present
    configuration; `D` is a (6, 6) damping on the TCP's twist (base frame), B the arm's own joint
    damping from its URDF, and `load_inertia` (kg·m²) an inertia on each axis of rotation at the
    TCP, added to M as J_ωᵀ I J_ω."""
    J = model.base_J_tcp
    M = model.M_c + dt * np.diag(model.joint_damping)
    if load_inertia > 0.0:
        M = M + load_inertia * J[3:].T.dot(J[3:])
    C = dt * J.T.dot(D).dot(J)
    rates = np.linalg.eigvals(np.linalg.solve(M, C))
    return float(np.max(np.abs(rates))) if len(rates) else 0.0


def damping_scale(
    model: ArmInertia,
    task: np.ndarray,
    null: np.ndarray,
    selections: Iterable[np.ndarray],
    dt: float,
    latency_ticks: int = 0,
    load_inertia: float = 0.0,
) -> DampingScale:
    """The factors that bring each block of the damping within `rate_limit(latency_ticks)`.

    Args:
        model: the arm's own model, updated at the configuration the law starts at.
        task, null: (6,) the task damping D_x and the null damping D_η, [translation; rotation].
        selections: the selection S (k, 6) of every context the law may take (base frame).
        dt: the control period (s).
        latency_ticks: the ticks between the state a command is computed from and the tick it
            acts in (0 or 1; docs/latency.md).
        load_inertia: a held load's inertia on each axis of rotation at the TCP (kg·m²).
    """
    limit = rate_limit(latency_ticks)
    rates = np.zeros(2)
    for S in selections:
        P_t = S.T.dot(S)
        P_n = np.eye(6) - P_t
        for b, rows in enumerate((slice(0, 3), slice(3, 6))):
            block = np.zeros(6)
            block[rows] = 1.0
            D = P_t.dot(np.diag(task * block)).dot(P_t) + P_n.dot(np.diag(null * block)).dot(P_n)
            rates[b] = max(rates[b], decay_rate(model, D, dt, load_inertia))
    pos, rot = (min(1.0, float(limit / r)) if r > 0 else 1.0 for r in rates)
    return DampingScale(pos, rot, float(rates[0]), float(rates[1]))
