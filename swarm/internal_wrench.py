"""Internal (squeeze / pull / twist) wrenches between robots carrying one load (Fig. 5 ground truth).

Robot i applies on the load w_i = [f_i, m_i]: a force and a moment about its grasp point p_i, both
in the world frame (the physics server records them). The grasp map G (6×6N) sends
the stacked w to the net wrench on the load about its centre of mass c:

    F = Σ f_i,    M_c = Σ (m_i + (p_i − c) × f_i).

The manipulating part of w is the least-squares (minimum-norm) distribution of that net wrench,
G⁺G w; the internal part, w − G⁺G w, lies in the null space of G: it cancels on the load (net
zero) and only squeezes, pulls apart or twists it.

Units. Forces (N) and moments (N·m) cannot share one Euclidean norm, and G⁺ is the minimum-norm
inverse for some norm. We use ‖f‖² + ‖m/L‖², with L a characteristic length of the load (by
default its half-diagonal, `characteristic_length`): moments are divided by L before the
pseudo-inverse and multiplied back after. Which wrenches are internal (the null space of G) does
not depend on L; L only chooses which complement counts as "manipulating", i.e. how a net moment
is shared between robot moments and force couples. The split does not depend on the reference
point c either (moving it multiplies G by an invertible 6×6 matrix on the left, which keeps G⁺G);
c only sets where the returned net moment is taken. Forces and moments are always reported as
separate norms, never mixed.

G has full row rank for any N ≥ 1 (each robot's 6×6 block is invertible), so
G⁺ = Gᵀ(GGᵀ)⁻¹ and the projection is computed with one batched 6×6 solve per sample.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


def characteristic_length(half_size: ArrayLike) -> float:
    """The load's half-diagonal (m), from its box half-sizes."""
    return float(np.linalg.norm(np.asarray(half_size, dtype=float)))


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b over the last axis (3), broadcasting: `np.cross`'s own formula, term by term (so the
    same bits), without its axis handling, which costs more than the products at these sizes."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _skew(v: np.ndarray) -> np.ndarray:
    """(..., 3) → (..., 3, 3) cross-product matrices: _skew(a) @ b = a × b."""
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2)


def decompose(
    wrenches: ArrayLike, grasp_points: ArrayLike, com: ArrayLike, length: float
) -> dict[str, np.ndarray]:
    """Split each sample's robot wrenches into manipulating and internal parts.

    wrenches: (T, N, 6) [force (N), moment about the robot's grasp point (N·m)], world frame,
        applied by each robot on the load; grasp_points: (T, N, 3) m, world; com: (T, 3) m,
        world; length: the load's characteristic length (m) that scales moments (see module).
    A single sample may be given without the leading T axis ((N, 6), (N, 3), (3,)); the results
    then keep a T axis of 1.

    Returns arrays (world frame, moments of per-robot wrenches about their grasp points):
      net            (T, 6)     net wrench on the load [N, N·m about the CoM]
      manipulating   (T, N, 6)  G⁺G w
      internal       (T, N, 6)  w − G⁺G w (sums to a zero net wrench)
      internal_force (T, N)     ‖internal force‖ per robot (N)
      internal_moment (T, N)    ‖internal moment‖ per robot (N·m)
    """
    w = np.asarray(wrenches, dtype=float)
    p = np.asarray(grasp_points, dtype=float)
    c = np.asarray(com, dtype=float)
    if w.ndim == 2:
        w, p, c = w[None], p[None], c[None]
    if w.ndim != 3 or w.shape[2] != 6 or p.shape != w.shape[:2] + (3,) or c.shape != (w.shape[0], 3):
        raise ValueError(
            f"shapes: wrenches {w.shape} (T,N,6), grasp_points {p.shape} (T,N,3), com {c.shape} (T,3)"
        )
    if not length > 0:
        raise ValueError(f"length must be positive, got {length}")
    L = float(length)
    n = w.shape[1]
    r = (p - c[:, None, :]) / L  # scaled lever arms (T, N, 3)
    f, m = w[..., :3], w[..., 3:] / L  # scaled wrenches
    net_s = np.concatenate([f.sum(1), (m + _cross(r, f)).sum(1)], -1)  # G̃ w̃   (T, 6)
    # G̃ G̃ᵀ = Σ_i [[I, −S_i], [S_i, I − S_i S_i]] with S_i = [r_i]×
    S = _skew(r)
    eye = np.eye(3)
    A = np.empty((w.shape[0], 6, 6))
    A[:, :3, :3] = n * eye
    A[:, 3:, :3] = S.sum(1)
    A[:, :3, 3:] = -A[:, 3:, :3]
    A[:, 3:, 3:] = n * eye - np.einsum("tnij,tnjk->tik", S, S)
    y = np.linalg.solve(A, net_s[..., None])[..., 0]  # (G̃ G̃ᵀ)⁻¹ G̃ w̃
    yf, ym = y[:, None, :3], y[:, None, 3:]
    manip = np.concatenate([yf + _cross(ym, r), np.broadcast_to(ym, r.shape)], -1)  # G̃ᵀ y
    internal = np.concatenate([f, m], -1) - manip
    manip[..., 3:] *= L
    internal[..., 3:] *= L
    net = net_s.copy()
    net[:, 3:] *= L
    return {
        "net": net,
        "manipulating": manip,
        "internal": internal,
        "internal_force": np.linalg.norm(internal[..., :3], axis=-1),
        "internal_moment": np.linalg.norm(internal[..., 3:], axis=-1),
    }


def summary(decomposition: dict[str, np.ndarray]) -> dict[str, float]:
    """RMS (over time and robots) and max of the per-robot internal force and moment norms."""
    fn, mn = decomposition["internal_force"], decomposition["internal_moment"]
    return {
        "internal_force_rms_n": float(np.sqrt(np.mean(fn**2))),
        "internal_force_max_n": float(fn.max()),
        "internal_moment_rms_nm": float(np.sqrt(np.mean(mn**2))),
        "internal_moment_max_nm": float(mn.max()),
    }
