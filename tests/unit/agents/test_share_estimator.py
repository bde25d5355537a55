"""A team member's estimate of its own share of a held load (issue 4)."""

from __future__ import annotations

import numpy as np
import pytest

from agents.share_estimator import GRAVITY, ShareEstimator
from swarm.config import ConfigError, ShareEstimatorConfig


def test_share_estimator_takes_over_force_and_perpendicular_moment_rate_limited():
    est = ShareEstimator(0.001, ShareEstimatorConfig(gain=3.0, rate_kg_s=2.0, refine_gain=3.0))
    g = np.array([0.0, 0.0, -1.0])
    m_true, c_true = 2.0, np.array([0.05, -0.03, 0.08])
    u_true = m_true * c_true
    masses = []
    for _ in range(5000):  # the residual a static agent sees with its current belief
        f = (m_true - est.mass) * GRAVITY * g
        tau = GRAVITY * np.cross(u_true - est.u, g)
        est.update(np.concatenate([f, tau]), g)
        masses.append(est.mass)
    assert abs(est.mass - m_true) < 1e-3
    np.testing.assert_allclose(est.u[:2], u_true[:2], atol=1e-4)  # perpendicular to gravity
    assert abs(est.u[2]) < 1e-9  # along gravity: unobservable
    assert np.abs(np.diff(masses)).max() <= 2.0 * 0.001 + 1e-12  # 2 kg/s at most


def test_share_estimator_settles_then_refines_slowly():
    """Once settled, a leader's 10 N push (a signal: beyond the refinement band) leaves the share
    alone however long it lasts, while a small residual is still refined, slowly."""
    g = np.array([0.0, 0.0, -1.0])

    def run(est, push_s, push=10.0, true=2.0):
        for k in range(4000 + round(push_s * 1000)):
            f = ((true - est.mass) * GRAVITY + (push if k >= 4000 else 0.0)) * g
            est.update(np.concatenate([f, np.zeros(3)]), g)
        return est

    settled = run(ShareEstimator(0.001), 5.0)
    assert settled.settled and abs(settled.mass - 2.0) < 0.01
    eager = run(ShareEstimator(0.001, ShareEstimatorConfig(refine_gain=3.0, settle_s=1e9)), 2.0)
    assert eager.mass > 2.8  # without the schedule the push is learned as load
    # a 1 N residual (0.1 kg, inside the band) after settling: refined at the slow gain
    drift = run(ShareEstimator(0.001), 4.0, push=1.0)
    assert 2.005 < drift.mass < 2.05


def test_share_estimator_does_not_settle_while_the_load_rests_on_its_support():
    est = ShareEstimator(0.001)
    for _ in range(3000):  # grasp closed, the support still carries everything: no residual
        est.update(np.zeros(6), np.array([0.0, 0.0, -1.0]))
    assert not est.settled and est.mass == 0.0


def test_the_config_sets_the_estimators_constants():
    est = ShareEstimator(0.002, ShareEstimatorConfig(rate_kg_s=1.0, settle_s=0.3, min_take_kg=0.5))
    assert est.max_dm == pytest.approx(0.002) and est.settle_ticks == 150 and est.min_take == 0.5
    default = ShareEstimator(0.001)
    assert default.gain == ShareEstimatorConfig().gain and default.settle_ticks == 500
    with pytest.raises(ConfigError):
        ShareEstimatorConfig(gain=0.0)
