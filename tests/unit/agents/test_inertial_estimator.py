"""The inertial estimate: the two-stage RLS on synthetic regressors (paper §4.2, §5.1)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from agents.inertial_estimator import InertialEstimator
from agents.model import RobotModel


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
    for Y, y in synthetic(
        3000,
        mass,
        com,
        np.array([0.5, 0.2, -0.4, 0.02, 0.0, -0.01]),
        noise=np.array([0.1, 0.1, 0.1, 0.005, 0.005, 0.005]),
    ):
        est.fit(Y, y)
    assert abs(est.mass - mass) / mass < 0.01
    assert np.linalg.norm(est.com_hand - com) / np.linalg.norm(com) < 0.03
