"""Commands that arrive late (launch/run/inprocess.py::CommandDelay, launch/bench/latency.py)."""

from __future__ import annotations

import numpy as np
import pytest

from launch.bench.latency import parse_delay
from launch.run.inprocess import CommandDelay, run_inprocess
from launch.scenarios.scenario import load_scenario
from swarm.errors import UsageError


def test_a_fixed_delay_delivers_each_command_that_many_ticks_later():
    line = CommandDelay(2).line()
    for k in range(5):
        line.send(k, f"a{k}")
    assert [line.due(k) for k in range(7)] == [None, None, "a0", "a1", "a2", "a3", "a4"]


def test_jitter_stays_in_its_bounds_keeps_the_order_and_the_newest_wins():
    delay = CommandDelay(1, 3, seed=5)
    line = delay.line()
    arrivals = []
    for k in range(2000):
        line.send(k, k)
        arrivals.append(line.queue[-1][0] - k)
    assert min(arrivals) >= 1 and max(arrivals) <= 3 and len(set(arrivals)) == 3
    ticks = [a + k for k, a in enumerate(arrivals)]
    assert ticks == sorted(ticks)  # never overtakes an earlier command
    seen = [line.due(k) for k in range(2005)]
    got = [x for x in seen if x is not None]
    assert got == sorted(got) and got[-1] == 1999  # the newest that arrived, in order
    assert seen.count(None) > 2  # some ticks had no new command


def test_the_delay_is_applied_on_the_world():
    """hold with a fixed 3-tick delay: the first 3 ticks carry no command, later every tick does."""
    scn = load_scenario("hold", robots=2, duration=0.05)
    sim, _, _ = run_inprocess(scn, 0, delay=CommandDelay(3))
    assert sim.missed == 3 * 2 and sim.tick == 50
    np.testing.assert_array_equal(sim.guards.missed, [3, 3])


def test_delays_parse_and_refuse_in_one_line():
    assert parse_delay("2") == (2, 2) and parse_delay("1-3") == (1, 3)
    for bad in ("x", "3-1", "-1", "1-2-3"):
        with pytest.raises(UsageError):
            parse_delay(bad)
    with pytest.raises(ValueError, match="low <= high"):
        CommandDelay(3, 1)
