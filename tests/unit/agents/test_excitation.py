"""The excitation trajectory that the inertial estimate runs on (paper §5.1)."""

from __future__ import annotations

import numpy as np

from agents.excitation import AMPLITUDES, PERIODS, Excitation
from agents.model import RobotModel
from swarm.robot_description import NEUTRAL_Q, VELOCITY_LIMITS


def test_excitation_stays_within_joint_limits():
    model = RobotModel()
    lo, hi = model.model.lowerPositionLimit, model.model.upperPositionLimit
    ex = Excitation(duration=10.0)
    ex.start(0.0, NEUTRAL_Q)
    refs = [ex.reference(t) for t in np.arange(0.0, 10.0, 0.001)]
    q = np.array([r[0] for r in refs])
    dq = np.array([r[1] for r in refs])
    assert np.all(q > lo + 0.3) and np.all(q < hi - 0.3)  # position margin
    assert np.all(np.abs(dq) <= VELOCITY_LIMITS * 0.25)  # well under velocity limits
    np.testing.assert_allclose(np.abs(dq).max(axis=0), np.abs(AMPLITUDES), rtol=0.01)
    # q_ref is the integral of q̇_ref, ramp included, and the ramp starts from rest
    np.testing.assert_allclose(q, NEUTRAL_Q + np.cumsum(dq, axis=0) * 0.001, atol=1e-3)
    assert np.abs(refs[0][1]).max() == 0.0
    assert PERIODS.shape == AMPLITUDES.shape == (7,)
