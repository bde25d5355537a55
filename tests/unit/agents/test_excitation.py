"""The excitation trajectory that the inertial estimate runs on (paper §5.1)."""

from __future__ import annotations

import numpy as np
import pytest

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


def test_each_arm_gets_the_pandas_first_amplitudes_scaled_to_its_own_joint_ranges():
    from agents.excitation import RANGE_USE, amplitudes
    from swarm import arms

    panda = arms.arm("panda")
    np.testing.assert_array_equal(amplitudes(NEUTRAL_Q, panda.lower, panda.upper), AMPLITUDES)
    q = NEUTRAL_Q.copy()
    q[3] = panda.lower[3] + 0.05  # joint 4 moves down (a < 0) and has 5 cm… 0.05 rad of room
    a = amplitudes(q, panda.lower, panda.upper)
    w = 2 * np.pi / PERIODS
    assert 2 * abs(a[3]) / w[3] == pytest.approx(RANGE_USE * 0.05)
    np.testing.assert_array_equal(np.delete(a, 3), np.delete(AMPLITUDES, 3))
    ur5 = arms.arm("ur5")
    q6 = np.array([-0.364, -1.587, 1.446, 1.712, 1.571, 0.221])
    a6 = amplitudes(q6, ur5.lower, ur5.upper)
    assert a6.shape == (6,) and np.all(np.abs(a6) <= np.abs(AMPLITUDES[:6]))
    ex = Excitation(5.0, lower=ur5.lower, upper=ur5.upper)
    ex.start(0.0, q6)
    qs = np.array([ex.reference(t)[0] for t in np.arange(0.0, 5.0, 0.01)])
    assert qs.shape == (500, 6)
    assert np.all(qs >= ur5.lower) and np.all(qs <= ur5.upper)
