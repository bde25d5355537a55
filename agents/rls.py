"""Recursive least squares for vector measurements y = H θ + noise."""

from __future__ import annotations

import numpy as np

from agents.fastmath import solve


class RLS:
    """θ̂ and its covariance P, updated per measurement with forgetting factor λ ≤ 1."""

    def __init__(self, n: int, p0: float = 1e3, forgetting: float = 1.0):
        self.theta = np.zeros(n)
        self.P = np.eye(n) * p0
        self.lam = forgetting

    def update(self, H: np.ndarray, y: np.ndarray) -> np.ndarray:
        PHt = self.P.dot(H.T)
        S = H.dot(PHt)
        S[np.diag_indices_from(S)] += self.lam
        K = solve(S, PHt.T).T  # P Hᵀ (λI + H P Hᵀ)⁻¹
        self.theta += K.dot(y - H.dot(self.theta))
        self.P = (self.P - K.dot(PHt.T)) / self.lam
        return self.theta
