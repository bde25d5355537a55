"""An arm's grasp configuration by inverse kinematics (issue 16): where its TCP must be to hold
the load, found with Pinocchio for any arm of `swarm/arms.py`, never typed by hand.

The grasp is a TCP position in the arm's base frame and an approach axis: the TCP's z axis (the
direction its URDF's tool frame points out of the flange) along a given direction, e.g. straight
down onto the beam's edge. The turn about the approach axis is left free, so each arm takes the
one its own joints reach best.

The solver is damped least squares on the five constrained coordinates,

    Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ e + (I − J⁺ J) k (q_mid − q),

with e the position error and the approach axis's error z × a (whose component along z is
dropped), J the matching rows of the TCP Jacobian (Pinocchio, LOCAL_WORLD_ALIGNED), and a
posture term towards the middle of each joint's range in the null space. Each step is clipped
to the joint ranges. It runs from a few deterministic seeds and keeps the solution that reaches
the grasp with the widest margin to the joint limits.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from swarm import arms

ITERATIONS = 300
DAMPING = 1e-3  # λ of the damped inverse (m and rad)
STEP = 0.5  # the fraction of each Newton step taken
POSTURE_GAIN = 0.1  # k of the null-space pull to the middle of the ranges
TOLERANCE_M = 1e-6  # m: the TCP position reached
TOLERANCE_RAD = 1e-6  # rad: the approach axis reached
SEEDS = 6  # starts: the middle of the ranges, then fixed pseudo-random ones
ACCEPT_M, ACCEPT_RAD = 1e-5, 1e-5  # what a seed must reach to count as a solution
DOWN = np.array([0.0, 0.0, -1.0])  # the approach straight down (base frame)
WIDE_RANGE = np.pi  # rad: a range wider than ±this (a continuous joint) is searched within it


class GraspPose(NamedTuple):
    """An arm's configuration at its grasp.

    Attributes:
        q: (n,) rad.
        position_error_m: how far the TCP is from the grasp point.
        axis_error_rad: the angle between the TCP's z axis and the approach axis.
        limit_margin_rad: the smallest distance of a joint to its range's ends.
    """

    q: np.ndarray
    position_error_m: float
    axis_error_rad: float
    limit_margin_rad: float


def _turn(z: np.ndarray, a: np.ndarray) -> np.ndarray:
    """The rotation vector that turns unit axis z onto unit axis a by the shortest way (any
    perpendicular axis when they are opposite)."""
    c = np.cross(z, a)
    s, cos = float(np.linalg.norm(c)), float(z.dot(a))
    if s < 1e-12:
        if cos > 0:
            return np.zeros(3)
        perp = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
        return np.pi * perp / np.linalg.norm(perp)
    return c / s * np.arctan2(s, cos)


def _errors(model: pin.Model, data: pin.Data, tcp: int, q: np.ndarray, p: np.ndarray, a: np.ndarray):
    """(position error (3,), the approach axis's turn error (3,), the TCP's z axis (3,))."""
    pin.framesForwardKinematics(model, data, q)
    T = data.oMf[tcp]
    z = T.rotation[:, 2].copy()
    return p - T.translation, _turn(z, a), z


def _solve(model, data, tcp, q, p, a, lo, hi, mid):
    """Damped least squares from `q`; returns (q, position error m, axis error rad)."""
    n = len(q)
    for _ in range(ITERATIONS):
        e_p, e_a, z = _errors(model, data, tcp, q, p, a)
        if np.linalg.norm(e_p) < TOLERANCE_M and np.linalg.norm(e_a) < TOLERANCE_RAD:
            break
        J = pin.computeFrameJacobian(model, data, q, tcp, pin.LOCAL_WORLD_ALIGNED)
        P = np.eye(3) - np.outer(z, z)  # the turn about the approach axis is free
        A = np.vstack([J[:3], P @ J[3:]])
        inv = A.T @ np.linalg.inv(A @ A.T + DAMPING**2 * np.eye(6))
        dq = inv @ np.concatenate([e_p, P @ e_a]) + (np.eye(n) - inv @ A) @ (POSTURE_GAIN * (mid - q))
        q = np.clip(q + STEP * dq, lo, hi)
    e_p, e_a, _ = _errors(model, data, tcp, q, p, a)
    return q, float(np.linalg.norm(e_p)), float(np.linalg.norm(e_a))


def grasp_pose(name: str, base_p_tcp: np.ndarray, approach: np.ndarray | None = None) -> GraspPose:
    """Arm `name`'s configuration with its TCP at `base_p_tcp` (m, base frame) and its z axis
    along `approach` (base frame; default straight down). An arm that cannot reach it is refused in one line
    (`ArmError`), saying how far it stays."""
    arm = arms.arm(name)
    model = arms.model(name)
    data = model.createData()
    tcp = model.getFrameId(arm.spec.tcp)
    p = np.asarray(base_p_tcp, dtype=float)
    a = DOWN if approach is None else np.asarray(approach, dtype=float) / np.linalg.norm(approach)
    lo, hi = np.maximum(arm.lower, -WIDE_RANGE), np.minimum(arm.upper, WIDE_RANGE)
    mid = (lo + hi) / 2
    rng = np.random.default_rng(0)
    seeds = [mid] + [rng.uniform(lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo)) for _ in range(SEEDS - 1)]
    best: GraspPose | None = None
    closest = (np.inf, np.inf)
    for seed in seeds:
        q, e_p, e_a = _solve(model, data, tcp, seed.copy(), p, a, lo, hi, mid)
        closest = min(closest, (e_p, e_a))
        if e_p < ACCEPT_M and e_a < ACCEPT_RAD:
            margin = float(np.min(np.minimum(q - arm.lower, arm.upper - q)))
            if best is None or margin > best.limit_margin_rad:
                best = GraspPose(q, e_p, e_a, margin)
    if best is None:
        raise arms.ArmError(
            f"robot model {name} cannot reach its grasp at ({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}) m in its "
            f"base frame: it stays {closest[0]:.3f} m and {np.degrees(closest[1]):.1f}° from it"
        )
    return best
