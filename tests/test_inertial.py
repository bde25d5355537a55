"""Inertial estimation: the two-stage RLS on synthetic regressors, and the excitation."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from agents.excitation import AMPLITUDES, PERIODS, Excitation
from agents.inertial_estimator import InertialEstimator
from agents.model import RobotModel
from agents.rls import RLS
from swarm.robot_description import NEUTRAL_Q, VELOCITY_LIMITS


def synthetic(n, mass, com, bias, noise, seed=0):
    """Regressors of random hand motions and the load's wrench they cause (+ bias, noise)."""
    rng = np.random.default_rng(seed)
    inertia = pin.Inertia(mass, np.asarray(com), np.diag([0.004, 0.006, 0.005]))
    pi = inertia.toDynamicParameters()
    for _ in range(n):
        v = pin.Motion(rng.normal(0, 0.5, 6))
        a = pin.Motion(rng.normal(0, 2.0, 6) + np.array([0, 0, 9.81, 0, 0, 0]))
        Y = pin.bodyRegressor(v, a)
        yield Y, Y @ pi + bias + rng.normal(0, 1, 6) * noise


def estimator():
    return InertialEstimator(RobotModel(0.0), 0.001)


def test_rls_recovers_a_linear_model_exactly():
    rng = np.random.default_rng(3)
    theta = rng.normal(size=5)
    rls = RLS(5, p0=1e6)
    for _ in range(50):
        H = rng.normal(size=(3, 5))
        rls.update(H, H @ theta)
    np.testing.assert_allclose(rls.theta, theta, atol=1e-6)


@pytest.mark.parametrize("mass,com", [(1.0, (0, 0, 0.1)), (2.5, (0.08, -0.05, 0.12))])
def test_two_stage_exact_without_noise(mass, com):
    est = estimator()
    bias = np.array([0.4, -0.3, 0.8, 0.02, -0.03, 0.01])
    for Y, y in synthetic(400, mass, com, bias, noise=0.0):
        est.fit(Y, y)
    assert abs(est.mass - mass) < 1e-4
    np.testing.assert_allclose(est.com_hand, com, atol=1e-4)
    np.testing.assert_allclose(est.sensor_bias, bias, atol=1e-3)


def test_two_stage_within_tolerance_with_noise():
    mass, com = 2.0, np.array([0.03, -0.02, 0.14])
    est = estimator()
    for Y, y in synthetic(3000, mass, com, np.array([0.5, 0.2, -0.4, 0.02, 0.0, -0.01]),
                          noise=np.array([0.1, 0.1, 0.1, 0.005, 0.005, 0.005])):
        est.fit(Y, y)
    assert abs(est.mass - mass) / mass < 0.01
    assert np.linalg.norm(est.com_hand - com) / np.linalg.norm(com) < 0.03


def test_excitation_stays_within_joint_limits():
    model = RobotModel()
    lo, hi = model.model.lowerPositionLimit, model.model.upperPositionLimit
    ex = Excitation(duration=10.0)
    ex.start(0.0, NEUTRAL_Q)
    refs = [ex.reference(t) for t in np.arange(0.0, 10.0, 0.001)]
    q = np.array([r[0] for r in refs])
    dq = np.array([r[1] for r in refs])
    assert np.all(q > lo + 0.3) and np.all(q < hi - 0.3)           # position margin
    assert np.all(np.abs(dq) <= VELOCITY_LIMITS * 0.25)             # well under velocity limits
    np.testing.assert_allclose(np.abs(dq).max(axis=0), np.abs(AMPLITUDES), rtol=0.01)
    # q_ref is the integral of q̇_ref, ramp included, and the ramp starts from rest
    np.testing.assert_allclose(q, NEUTRAL_Q + np.cumsum(dq, axis=0) * 0.001, atol=1e-3)
    assert np.abs(refs[0][1]).max() == 0.0
    assert PERIODS.shape == AMPLITUDES.shape == (7,)


def test_share_estimator_takes_over_force_and_perpendicular_moment_rate_limited():
    from agents.share_estimator import GRAVITY, ShareEstimator
    est = ShareEstimator(0.001, gain=3.0, rate_kg_s=2.0, refine_gain=3.0)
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
    np.testing.assert_allclose(est.u[:2], u_true[:2], atol=1e-4)   # perpendicular to gravity
    assert abs(est.u[2]) < 1e-9                                      # along gravity: unobservable
    assert np.abs(np.diff(masses)).max() <= 2.0 * 0.001 + 1e-12      # 2 kg/s at most


def test_share_estimator_settles_then_refines_slowly():
    """Once settled, a leader's 10 N push (a signal: beyond the refinement band) leaves the share
    alone however long it lasts, while a small residual is still refined, slowly."""
    from agents.share_estimator import GRAVITY, ShareEstimator
    g = np.array([0.0, 0.0, -1.0])

    def run(est, push_s, push=10.0, true=2.0):
        for k in range(4000 + round(push_s * 1000)):
            f = ((true - est.mass) * GRAVITY + (push if k >= 4000 else 0.0)) * g
            est.update(np.concatenate([f, np.zeros(3)]), g)
        return est

    settled = run(ShareEstimator(0.001), 5.0)
    assert settled.settled and abs(settled.mass - 2.0) < 0.01
    eager = run(ShareEstimator(0.001, refine_gain=3.0, settle_s=1e9), 2.0)
    assert eager.mass > 2.8  # without the schedule the push is learned as load
    # a 1 N residual (0.1 kg, inside the band) after settling: refined at the slow gain
    drift = run(ShareEstimator(0.001), 4.0, push=1.0)
    assert 2.005 < drift.mass < 2.05


def test_share_estimator_does_not_settle_while_the_load_rests_on_its_support():
    from agents.share_estimator import ShareEstimator
    est = ShareEstimator(0.001)
    for _ in range(3000):  # grasp closed, the support still carries everything: no residual
        est.update(np.zeros(6), np.array([0.0, 0.0, -1.0]))
    assert not est.settled and est.mass == 0.0
