"""Holding the load in-process: the same spine and agents as the processes, without transport."""

from __future__ import annotations

import numpy as np
import pytest

from launch.inprocess import run_inprocess
from launch.experiments import Run, evaluate
from swarm.config import load_scenario


def hold(n: int, seed: int = 0, **kw):
    cfg = load_scenario("hold", robots=n, **kw)
    sim, agents = run_inprocess(cfg, seed)
    return cfg, sim, agents, sim.recorder.arrays()


@pytest.mark.parametrize("n", [1, 4])
def test_hold_push_and_release(n):
    cfg, sim, agents, traj = hold(n)
    t, p = traj["t"], traj["load_pose"][:, :3]
    ev = cfg["leader"]["script"][0]
    i_push = np.searchsorted(t, ev["t"]) - 1
    i_held = np.searchsorted(t, ev["t"] + ev["duration"])
    pushed = p[i_held] - p[i_push]
    # The push (10, 5, 0) N moves the load along it, against the arms' impedance.
    assert np.linalg.norm(pushed) > 0.5e-3
    assert pushed[0] > 0 and pushed[1] > 0 and abs(pushed[2]) < 0.5 * pushed[0]
    # After the release the load stops and returns to where it was.
    server = sim.stats() | {"wall_time_s": 1.0}
    metrics, checks = evaluate("hold", [Run("", cfg, traj, server, [a.stats() for a in agents])])
    assert metrics["final_speed_mps"] < 1e-3
    assert metrics["load_drift_m"] < 5e-3
    assert metrics["max_tilt_deg"] < 1.0
    assert all(c[3] for c in checks), checks
    assert sim.missed == 0 and sim.stats()["clamped_commands"] == 0
    assert all(a.faults == 0 for a in agents)


def test_same_seed_same_final_pose_different_seed_differs():
    a = hold(2, seed=3, duration=1.0)[3]["load_pose"][-1]
    b = hold(2, seed=3, duration=1.0)[3]["load_pose"][-1]
    c = hold(2, seed=4, duration=1.0)[3]["load_pose"][-1]
    assert np.abs(a - b).max() <= 1e-9
    assert np.abs(a - c).max() > 1e-12


def test_heavier_belief_lifts_lighter_sags():
    """The configured share matters: believing the load 20 % heavier pushes it up, lighter sags."""
    base = hold(1, duration=1.0, sets=["sensors.noise=false"])[3]["load_pose"][-1, 2]
    heavy = hold(1, duration=1.0, sets=["sensors.noise=false", "agent.mass_bias=0.2"])[3]
    light = hold(1, duration=1.0, sets=["sensors.noise=false", "agent.mass_bias=-0.2"])[3]
    assert heavy["load_pose"][-1, 2] > base + 1e-4
    assert light["load_pose"][-1, 2] < base - 1e-4


def test_a_diverging_world_fails_the_run_check():
    from physics_server.simulation import Simulation
    cfg = load_scenario("hold", robots=1, duration=0.01)
    sim = Simulation(cfg, 0)
    sim.step()
    sim.world.data.qvel[:] = 1e12  # what a diverging integration looks like to MuJoCo
    sim.step()
    sim.step()
    stats = sim.stats() | {"wall_time_s": 1.0}
    assert stats["physics_warnings"].get("bad_qvel", 0) >= 1
    _, checks = evaluate("hold", [Run("", cfg, sim.recorder.arrays(), stats, [])])
    assert ("physics_diverged", 1, 0, False) in [tuple(c) for c in checks]
