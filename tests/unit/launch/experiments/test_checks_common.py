"""The checks every scenario has (launch/experiments/__init__.py, `common_checks`): in lockstep
no missed command; in real time a bounded fraction of robot-ticks holding a torque."""

from __future__ import annotations

import numpy as np

from launch.experiments import Run, common_checks, held_fraction
from launch.scenarios.scenario import load_scenario


def run_of(mode: str, ages: list[dict], missed: int) -> Run:
    scn = load_scenario("hold", robots=max(1, len(ages)), sets=[f"server.mode={mode}"])
    server = {"missed_commands": missed, "nonfinite_state": False, "command_ages": ages}
    return Run("", scn, {"t": np.zeros(3)}, server, [])


def by_name(checks) -> dict:
    return {c.name: c for c in checks}


def test_real_time_checks_the_held_fraction_against_its_limit():
    ages = [{"0": 1, "1": 9990, "2": 4, "3": 0, "held": 5}, {"0": 1, "1": 9979, "2": 0, "3": 0, "held": 20}]
    checks = by_name(common_checks([run_of("realtime", ages, 25)], {}))
    assert "missed_commands" not in checks
    held = checks["held_ticks_frac"]
    assert held.value == 25 / 20000 and held.limit == 0.001 and not held.passed  # 0.125 % > 0.1 %
    ages[1]["held"], ages[1]["1"] = 10, 9989
    assert by_name(common_checks([run_of("realtime", ages, 15)], {}))["held_ticks_frac"].passed


def test_lockstep_still_allows_no_missed_command():
    checks = by_name(common_checks([run_of("lockstep", [{"0": 1, "1": 99, "held": 0}], 1)], {}))
    assert "held_ticks_frac" not in checks and not checks["missed_commands"].passed


def test_the_held_fraction_of_runs_without_ages_is_zero():
    assert held_fraction([run_of("realtime", [], 0)]) == 0.0
