"""Task/null decomposition of a redundant arm (paper §4.1, Ott 2008; docs/control-law.md).

For a task Jacobian J_t (k×7), Z = P [J_m⁻¹ J_r; −I] spans its null space, where J_m holds the k
columns chosen when the context changes (the best-conditioned split) and P puts the columns back
in order. Keeping the split fixed between switches keeps Z(q) smooth, so Ż is meaningful.
"""

from __future__ import annotations

from itertools import combinations

import numpy as np

from agents.law_kernel import null_basis


def choose_split(J_t: np.ndarray) -> np.ndarray:
    """Column indices of the best-conditioned k×k block J_m (largest smallest singular value)."""
    k, n = J_t.shape
    best, best_sigma = None, -1.0
    for cols in combinations(range(n), k):
        sigma = np.linalg.svd(J_t[:, cols], compute_uv=False)[-1]
        if sigma > best_sigma:
            best, best_sigma = cols, sigma
    return np.array(best)


class NullBasis:
    """Z for a fixed column split, plus its dynamically consistent inverse Z# = (ZᵀMZ)⁻¹ZᵀM."""

    def __init__(self, split: np.ndarray, n: int = 7):
        self.m_cols = np.asarray(split, dtype=int)
        self.r_cols = np.array([c for c in range(n) if c not in set(self.m_cols)], dtype=int)
        self.k = len(self.m_cols)
        self.perm = np.concatenate([self.m_cols, self.r_cols])
        self.Z = np.zeros((n, n - self.k))
        self.Z[self.r_cols, np.arange(n - self.k)] = -1.0  # Ott's form with the sign flipped

    def update(self, J_t: np.ndarray, M: np.ndarray) -> None:
        """Z, Λ_ν = ZᵀMZ and Z# at the current configuration (the compiled kernel,
        agents/law_kernel.py::null_basis)."""
        J_t, M = np.ascontiguousarray(J_t), np.ascontiguousarray(M)
        self.Z, self.Lambda, self.Zpinv = null_basis(J_t, M, self.perm, self.k)

    @classmethod
    def for_task(cls, J_t: np.ndarray) -> NullBasis:
        return cls(choose_split(J_t) if J_t.shape[0] else np.array([], dtype=int), J_t.shape[1])
