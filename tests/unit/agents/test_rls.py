"""Recursive least squares."""

from __future__ import annotations

import numpy as np

from agents.rls import RLS


def test_rls_recovers_a_linear_model_exactly():
    rng = np.random.default_rng(3)
    theta = rng.normal(size=5)
    rls = RLS(5, p0=1e6)
    for _ in range(50):
        H = rng.normal(size=(3, 5))
        rls.update(H, H @ theta)
    np.testing.assert_allclose(rls.theta, theta, atol=1e-6)
