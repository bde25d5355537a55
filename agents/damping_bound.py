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
scales that part down to `RATE_LIMIT` if it is beyond. Nothing changes for an arm whose inertia
admits the gains (the Panda, the UR5); a light wrist is damped as much as it can be at 1 kHz.

The bound holds while the hand is empty (its own grasp open, as its sensors show it). Holding,
the load's own inertia is part of the arm, and the agent's model of its share, a point mass at
the TCP, carries none of it: fig2's 1 kg box adds 4.3 g·m² about the Kinova's tool axis to its
0.8, and with the configured gains the Kinova holds it and follows as the Panda does, where
the bounded damping let it turn 2.7 rad under fig2's 1 N·m yaw push and the run diverged.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import NamedTuple

import numpy as np

from agents.model import RobotModel

RATE_LIMIT = 1.5  # the largest decay per tick ρ a damping block may give (2: unstable)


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


def decay_rate(model: RobotModel, D: np.ndarray, dt: float) -> float:
    """The largest eigenvalue ρ of (M + dt B)⁻¹ dt Jᵀ D J (module doc), at the model's present
    configuration; `D` is a (6, 6) damping on the TCP's twist (base frame), B the arm's own joint
    damping from its URDF."""
    J = model.base_J_tcp
    M = model.M_c + dt * np.diag(model.joint_damping)
    C = dt * J.T.dot(D).dot(J)
    rates = np.linalg.eigvals(np.linalg.solve(M, C))
    return float(np.max(np.abs(rates))) if len(rates) else 0.0


def damping_scale(
    model: RobotModel, task: np.ndarray, null: np.ndarray, selections: Iterable[np.ndarray], dt: float
) -> DampingScale:
    """The factors that bring each block of the damping within `RATE_LIMIT`.

    Args:
        model: the arm's own model, updated at the configuration the law starts at.
        task, null: (6,) the task damping D_x and the null damping D_η, [translation; rotation].
        selections: the selection S (k, 6) of every context the law may take (base frame).
        dt: the control period (s).
    """
    rates = np.zeros(2)
    for S in selections:
        P_t = S.T.dot(S)
        P_n = np.eye(6) - P_t
        for b, rows in enumerate((slice(0, 3), slice(3, 6))):
            block = np.zeros(6)
            block[rows] = 1.0
            D = P_t.dot(np.diag(task * block)).dot(P_t) + P_n.dot(np.diag(null * block)).dot(P_n)
            rates[b] = max(rates[b], decay_rate(model, D, dt))
    pos, rot = (min(1.0, float(RATE_LIMIT / r)) if r > 0 else 1.0 for r in rates)
    return DampingScale(pos, rot, float(rates[0]), float(rates[1]))
