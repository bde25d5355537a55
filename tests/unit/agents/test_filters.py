"""The agent's causal filters: the slew limit on what the law follows."""

from __future__ import annotations

import numpy as np
import pytest

from agents.filters import SlewLimit

DT = 0.001


def test_a_slow_signal_passes_the_slew_limit_unchanged():
    s = SlewLimit(np.array([1000.0, 50.0]), DT)
    t = np.arange(2000) * DT
    x = np.stack([20 * np.sin(2 * np.pi * t), 0.5 * np.sin(2 * np.pi * 2 * t)], axis=1)  # 126 N/s, 6 N·m/s
    out = np.array([s(v).copy() for v in x])
    np.testing.assert_array_equal(out, x)
    assert s.clamps == 0


def test_a_step_becomes_a_ramp_at_the_limit_and_is_counted():
    s = SlewLimit(np.array([1000.0, 50.0]), DT)
    s(np.zeros(2))
    out = np.array([s(np.array([100.0, 1.0])).copy() for _ in range(150)])
    np.testing.assert_allclose(out[:10, 0], 1.0 * np.arange(1, 11))  # 1 N per tick
    np.testing.assert_allclose(out[:10, 1], 0.05 * np.arange(1, 11))
    assert out[99, 0] == pytest.approx(100.0) and out[19, 1] == pytest.approx(1.0)
    np.testing.assert_array_equal(out[100:], np.tile([100.0, 1.0], (50, 1)))  # then it follows again
    assert s.clamps == 99  # the 100th tick reaches it within one step


def test_the_first_value_after_a_reset_passes_through():
    s = SlewLimit(np.array([1.0]), DT)
    np.testing.assert_array_equal(s(np.array([5.0])), [5.0])
    s.reset()
    np.testing.assert_array_equal(s(np.array([-3.0])), [-3.0])
    assert s.clamps == 0
