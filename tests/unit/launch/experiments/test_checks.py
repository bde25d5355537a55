"""A scenario's checks say which way their limit goes (launch/experiments/checks.py)."""

from __future__ import annotations

from launch.experiments.checks import at_least, at_most, describe, exactly, within


def test_each_bound_passes_on_its_side_only():
    assert at_most("drift", 0.004, 0.005).passed and not at_most("drift", 0.006, 0.005).passed
    assert at_least("turn", 91.0, 90.0).passed and not at_least("turn", 89.0, 90.0).passed
    assert exactly("missed", 0, 0).passed and not exactly("missed", 1, 0).passed
    assert within("delay", 1.6, 1.5, 2.0).passed
    assert not within("delay", 1.4, 1.5, 2.0).passed and not within("delay", 2.1, 1.5, 2.0).passed


def test_a_check_line_says_the_bound():
    assert at_most("drift", 3.6e-6, 0.005).describe() == "3.6e-06 (must be ≤ 0.005)"
    assert at_least("turn", 89.8, 60).describe() == "89.8 (must be ≥ 60)"
    assert exactly("missed", 0, 0).describe() == "0 (must be 0)"
    check = within("switch_delay_s", 1.61, 1.5, 2.0)
    assert check.limit == 2.0 and check.describe() == "1.61 (must be in [1.5, 2])"
    assert describe(1.0, 2.0, "≤") == "1 (must be ≤ 2)"  # a summary's row, as `swarm run` prints it
