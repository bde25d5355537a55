"""TorqueLimiter: the Panda's magnitude limits and 1 N·m-per-tick rate limit, with counters."""

from __future__ import annotations

import numpy as np
import pytest

from swarm.safety import TeamTorqueLimiter, TorqueLimiter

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


def test_the_team_limiter_gives_each_robot_what_its_own_limiter_would():
    """Random commands, some far beyond the magnitude or the rate limit, to a random subset of
    robots each tick: the team's one pass and n separate limiters agree bit for bit, in the
    torques and in the counts."""
    rng = np.random.default_rng(4)
    n = 5
    team, own = TeamTorqueLimiter(n), [TorqueLimiter() for _ in range(n)]
    applied = np.zeros((n, 7))
    for _ in range(400):
        rows = rng.random(n) < 0.7
        tau = applied + rng.normal(scale=rng.choice([0.3, 3.0, 200.0]), size=(n, 7))
        expected = applied.copy()
        for i in np.flatnonzero(rows):
            expected[i] = own[i](tau[i].copy())
        got = team(tau.copy(), rows)
        np.testing.assert_array_equal(got[rows], expected[rows])
        applied = expected
    assert team.limit_clamps.tolist() == [lim.limit_clamps for lim in own]
    assert team.rate_clamps.tolist() == [lim.rate_clamps for lim in own]
    assert min(team.limit_clamps) > 0 and min(team.rate_clamps) > 0


def test_the_team_limiter_leaves_other_rows_alone():
    team = TeamTorqueLimiter(2)
    tau = np.full((2, 7), 500.0)
    out = team(tau, np.array([True, False]))
    assert out is tau
    np.testing.assert_array_equal(tau[1], np.full(7, 500.0))  # not limited, not remembered
    assert np.abs(tau[0]).max() <= team.limits.max() and team.started.tolist() == [True, False]
    np.testing.assert_array_equal(team.last[1], np.zeros(7))
    with pytest.raises(ValueError, match="at least one robot"):
        TeamTorqueLimiter(0)


def test_the_team_limiter_counts_only_clamps_that_change_the_command():
    """A command exactly on the rate bound, last + rate, is passed unchanged and not counted,
    even where the float subtraction puts it an ulp beyond the bound."""
    team = TeamTorqueLimiter(1)
    rows = np.array([True])
    last = np.array([[1 + 3 * 2.0**-52, 0.7, 3.3, -2.9, 0.3, 1.1, -0.6]])  # 1 + 3 ulp: rounds up
    team(last.copy(), rows)
    at_bound = last + team.rate
    assert (np.abs(at_bound - last) > team.rate).any()  # an ulp over, as computed
    scalar = TorqueLimiter()
    scalar(last[0].copy())
    scalar(at_bound[0].copy())
    assert scalar.rate_clamps == 1  # the single limiter counts it
    out = team(at_bound.copy(), rows)
    np.testing.assert_array_equal(out, at_bound)
    assert team.rate_clamps.tolist() == [0] and team.limit_clamps.tolist() == [0]
    out = team(at_bound + 1.5, rows)  # beyond it: clamped to the bound, counted
    np.testing.assert_array_equal(out, at_bound + team.rate)
    assert team.rate_clamps.tolist() == [1]
