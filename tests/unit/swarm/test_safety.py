"""TorqueLimiter: the Panda's magnitude limits and 1 N·m-per-tick rate limit, with counters."""

from __future__ import annotations

import numpy as np
import pytest

from swarm.safety import TorqueLimiter

PANDA_LIMITS = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])


def cmd(*values) -> np.ndarray:
    return np.array(values, dtype=float)


def counts(lim: TorqueLimiter) -> tuple[int, int]:
    return lim.limit_clamps, lim.rate_clamps


def test_defaults_are_the_panda_limits():
    lim = TorqueLimiter()
    np.testing.assert_array_equal(lim.limits, PANDA_LIMITS)
    assert lim.rate == 1.0


def test_magnitude_clamp_on_first_command():
    lim = TorqueLimiter()
    tau = cmd(100, -100, 50, -87.5, 13, -20, 11.9)
    out = lim(tau)
    np.testing.assert_array_equal(out, [87, -87, 50, -87, 12, -12, 11.9])
    assert out is tau  # in place
    np.testing.assert_array_equal(lim.last, out)
    assert counts(lim) == (1, 0)


def test_first_command_is_not_rate_limited():
    lim = TorqueLimiter()
    tau = cmd(80, -80, 40, 0, 10, -10, 5)
    out = lim(tau.copy())
    np.testing.assert_array_equal(out, tau)
    assert counts(lim) == (0, 0)


def test_limits_at_exactly_the_bound_pass():
    lim = TorqueLimiter()
    out = lim(PANDA_LIMITS.copy())
    np.testing.assert_array_equal(out, PANDA_LIMITS)
    out = lim(PANDA_LIMITS.copy())
    assert counts(lim) == (0, 0)


def test_persistent_over_limit_command_counts_every_call():
    lim = TorqueLimiter()
    for _ in range(3):
        out = lim(np.full(7, 500.0))
        np.testing.assert_array_equal(out, PANDA_LIMITS)
    assert counts(lim) == (3, 0)


def test_magnitude_clamp_after_start_counts_as_limit():
    lim = TorqueLimiter()
    lim(np.zeros(7))
    out = lim(cmd(0, 0, 0, 0, 0, 0, 50))
    np.testing.assert_array_equal(out, [0, 0, 0, 0, 0, 0, 1])  # also rate-limited
    assert counts(lim) == (1, 0)


def test_rate_limit_converges_in_five_calls():
    lim = TorqueLimiter()
    lim(np.zeros(7))
    target = cmd(5, -5, 0, 5, 0, 0, -5)
    outputs = [lim(target.copy()).copy() for _ in range(5)]
    for k, out in enumerate(outputs[:4], start=1):
        np.testing.assert_allclose(out, np.clip(target, -k, k))
    np.testing.assert_array_equal(outputs[4], target)
    assert counts(lim) == (0, 4)
    lim(target.copy())
    assert counts(lim) == (0, 4)


def test_rate_limit_is_per_call_step_of_one():
    lim = TorqueLimiter()
    lim(cmd(10, 0, 0, 0, 0, 0, 0))
    out = lim(cmd(15, 0, 0, 0, 0, 0, 0))
    np.testing.assert_array_equal(out, [11, 0, 0, 0, 0, 0, 0])
    out = lim(cmd(5, 0, 0, 0, 0, 0, 0))
    np.testing.assert_array_equal(out, [10, 0, 0, 0, 0, 0, 0])
    assert counts(lim) == (0, 2)


@pytest.mark.parametrize(
    "first,second",
    [
        ([0.0] * 7, [0.5, -0.5, 1.0, -1.0, 0.0, 0.25, 0.999]),
        ([80.0, 0.0, 0.0, 0.0, 11.0, 0.0, 0.0], [80.5, 0.0, 0.0, 0.0, 11.5, 0.0, 0.0]),
    ],
)
def test_within_limits_passes_unchanged(first, second):
    lim = TorqueLimiter()
    lim(np.array(first))
    tau = np.array(second)
    out = lim(tau.copy())
    np.testing.assert_array_equal(out, tau)
    assert counts(lim) == (0, 0)


def test_reset_drops_the_rate_history_but_not_the_counts():
    lim = TorqueLimiter()
    lim(np.zeros(7))
    lim(np.full(7, 5.0))
    assert counts(lim) == (0, 1)
    lim.reset()
    out = lim(np.full(7, 5.0))
    np.testing.assert_array_equal(out, np.full(7, 5.0))
    assert counts(lim) == (0, 1)
