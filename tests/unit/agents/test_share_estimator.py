"""A team member's estimate of its own share of a held load (issue 4)."""

from __future__ import annotations

import numpy as np
import pytest

from agents.share_estimator import GRAVITY, ShareEstimator
from swarm.config_agent import ShareEstimatorConfig
from swarm.config_tables import ConfigError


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


def run(est, push_s, push=10.0, true=2.0, v_g=0.0, after_s=0.0):
    """4 s of take-over of a `true` kg share, then a residual of `push` N along gravity for
    `push_s` s with the hand moving at `v_g` m/s along gravity, then `after_s` s without it."""
    g = np.array([0.0, 0.0, -1.0])
    n_push = round(push_s * 1000)
    for k in range(4000 + n_push + round(after_s * 1000)):
        on = 4000 <= k < 4000 + n_push
        f = ((true - est.mass) * GRAVITY + (push if on else 0.0)) * g
        est.update(np.concatenate([f, np.zeros(3)]), g, v_g if on else 0.0)
    return est


def test_share_estimator_settles_then_refines_slowly():
    """Once settled, a leader's 10 N push (a signal: beyond the refinement band) shorter than
    `relearn_s` leaves the share alone, while a small residual is still refined, slowly."""
    settled = run(ShareEstimator(0.001), ShareEstimatorConfig().relearn_s - 0.1)
    assert settled.settled and abs(settled.mass - 2.0) < 0.01
    eager = run(ShareEstimator(0.001, ShareEstimatorConfig(refine_gain=3.0, settle_s=1e9)), 1.0)
    assert eager.mass > 2.5  # without the schedule the push is learned as load
    # a 1 N residual (0.1 kg, inside the band) after settling: refined at the slow gain
    drift = run(ShareEstimator(0.001), 4.0, push=1.0)
    assert 2.005 < drift.mass < 2.05


def test_a_push_that_moves_the_load_is_never_learned_however_long():
    """A leader pushing along a followed dimension moves the load: 10 N along gravity for 10 s,
    the hand moving at 5 cm/s along it, leaves the share alone."""
    moved = run(ShareEstimator(0.001), 10.0, v_g=0.05)
    assert abs(moved.mass - 2.0) < 0.01 and not moved.relearning


def test_a_lost_helpers_weight_is_learned_within_seconds():
    """A helper lets go: 0.67 kg more falls on this one (a 8 kg beam, from four to three), and
    stays, with the load still along gravity. Learned once it has lasted `relearn_s`, within 3 s."""
    cfg = ShareEstimatorConfig()
    extra = 2.0 / 3.0
    est = run(ShareEstimator(0.001), cfg.relearn_s - 0.05, push=extra * GRAVITY)
    assert abs(est.mass - 2.0) < 0.01  # not yet: it may still be a leader's signal
    est = run(ShareEstimator(0.001), 3.0, push=extra * GRAVITY)
    assert abs(est.mass - (2.0 + extra)) < 0.05 * extra + 0.01  # the new share, to 5 %
    # and a helper joining takes weight off: learned the same way, downwards
    est = run(ShareEstimator(0.001), 3.0, push=-extra * GRAVITY)
    assert abs(est.mass - (2.0 - extra)) < 0.05 * extra + 0.01


def test_the_failure_case_a_long_press_on_a_held_dimension_is_learned_then_unlearned():
    """What the test cannot tell apart: a leader pressing the load down for longer than
    `relearn_s` on a dimension the team holds (the load does not move) looks like a lost
    helper's weight, and is learned; when the leader lets go the residual reverses and lasts, and
    the share goes back."""
    pressed = run(ShareEstimator(0.001), 4.0)
    assert pressed.mass > 2.9  # 10 N for 4 s, learned as ~1 kg more
    released = run(ShareEstimator(0.001), 4.0, after_s=4.0)
    assert abs(released.mass - 2.0) < 0.05  # and unlearned after it ends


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
