"""Small dense linear algebra for the 1 ms loop.

numpy.linalg's Python wrappers cost more than the 7×7 factorisations they call (≈ 6–9 µs versus
≈ 2–3 µs, measured with `swarm bench controller`). These call numpy's own LAPACK gufuncs directly
when available, with the public API as fallback.
"""

from __future__ import annotations

import numpy as np

try:  # numpy's gufuncs behind numpy.linalg.inv / solve
    from numpy.linalg import _umath_linalg as _ul

    def inv(a: np.ndarray) -> np.ndarray:
        out: np.ndarray = _ul.inv(a, signature="d->d")
        return out

    def solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """a⁻¹ b for a matrix (or vector) b."""
        if b.ndim == 1:
            out: np.ndarray = _ul.solve1(a, b, signature="dd->d")
            return out
        many: np.ndarray = _ul.solve(a, b, signature="dd->d")
        return many
except (ImportError, AttributeError):  # pragma: no cover
    inv = np.linalg.inv
    solve = np.linalg.solve
