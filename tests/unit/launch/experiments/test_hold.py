"""Holding the load in-process, judged by the `hold` experiment: the same spine and agents as the
processes, without transport."""

from __future__ import annotations

import numpy as np
import pytest

from launch.experiments import Run, evaluate
from launch.run.inprocess import run_inprocess, trajectory
from launch.scenarios.scenario import load_scenario
from physics_server.simulation import Simulation
from swarm.record_format import MemorySink


def hold(n: int, seed: int = 0, **kw):
    scn = load_scenario("hold", robots=n, **kw)
    sim, agents, telemetry = run_inprocess(scn, seed)
    return scn, sim, agents, telemetry, trajectory(sim)


@pytest.mark.parametrize("n", [1, 4])
def test_hold_push_and_release(n):
    scn, sim, agents, telemetry, traj = hold(n)
    t, p = traj["t"], traj["load_pose"][:, :3]
    ev = scn.script[0]
    i_push = np.searchsorted(t, ev["t"]) - 1
    i_held = np.searchsorted(t, ev["t"] + ev["duration"])
    pushed = p[i_held] - p[i_push]
    # The push (10, 5, 0) N moves the load along it, against the arms' impedance.
    assert np.linalg.norm(pushed) > 0.5e-3
    assert pushed[0] > 0 and pushed[1] > 0 and abs(pushed[2]) < 0.5 * pushed[0]
    # After the release the load stops and returns to where it was.
    server = sim.stats() | {"wall_time_s": 1.0}
    metrics, checks = evaluate("hold", [Run("", scn, traj, server, [tm.stats() for tm in telemetry])])
    assert metrics["final_speed_mps"] < 1e-3
    assert metrics["load_drift_m"] < 5e-3
    assert metrics["max_tilt_deg"] < 1.0
    assert all(c.passed for c in checks), checks
    assert sim.missed == 0 and sim.stats()["clamped_commands"] == 0
    assert all(a.faults == 0 for a in agents)


def test_a_diverging_world_fails_the_run_check():
    scn = load_scenario("hold", robots=1, duration=0.01)
    sim = Simulation(scn.config, 0, sink=MemorySink())
    sim.step()
    sim.world.data.qvel[:] = 1e12  # what a diverging integration looks like to MuJoCo
    sim.step()
    sim.step()
    stats = sim.stats() | {"wall_time_s": 1.0}
    assert stats["physics_warnings"].get("bad_qvel", 0) >= 1
    _, checks = evaluate("hold", [Run("", scn, trajectory(sim), stats, [])])
    assert ("physics_diverged", 1, 0, False, "=") in [tuple(c) for c in checks]


def test_the_drift_check_uses_the_scenarios_limit():
    scn, sim, _, telemetry, traj = hold(1, duration=1.0, sets=["checks.drift_max_m=1e-9"])
    server = sim.stats() | {"wall_time_s": 1.0}
    _, checks = evaluate("hold", [Run("", scn, traj, server, [tm.stats() for tm in telemetry])])
    (drift,) = [c for c in checks if c.name == "load_drift_m"]
    assert drift.limit == 1e-9 and drift.value > 1e-9 and not drift.passed and drift.bound == "≤"
    assert drift.describe() == f"{drift.value:.6g} (must be ≤ 1e-09)"
