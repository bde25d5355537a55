"""The server's spine and every agent in one process, through the same wire messages."""

from __future__ import annotations

import numpy as np

from agents.agent import Agent
from agents.telemetry import Telemetry
from launch.run.inprocess import run_inprocess, trajectory
from launch.scenarios.scenario import load_scenario
from physics_server.simulation import Simulation
from swarm import protocol


def final_pose(n: int, seed: int = 0, **kw) -> np.ndarray:
    sim, _, _ = run_inprocess(load_scenario("hold", robots=n, **kw), seed)
    return trajectory(sim)["load_pose"][-1]


def test_run_inprocess_returns_the_simulation_agents_and_their_telemetry():
    scn = load_scenario("hold", robots=2, duration=0.05)
    seen = []
    sim, agents, telemetry = run_inprocess(scn, 0, lambda i, payload: seen.append((i, payload)))
    assert isinstance(sim, Simulation) and sim.tick == 50
    assert [type(a) for a in agents] == [Agent, Agent] and [a.id for a in agents] == [0, 1]
    assert all(isinstance(t, Telemetry) and t.agent is a for t, a in zip(telemetry, agents))
    assert [t.stats()["ticks"] for t in telemetry] == [50, 50]
    assert len(seen) == 100 and [i for i, _ in seen[:4]] == [0, 1, 0, 1]
    s = protocol.decode_sensors(seen[-1][1])
    assert s.seq == 49 and len(sim.leader.pending) == 1  # the script's push is still to come


def test_same_seed_same_final_pose_different_seed_differs():
    a = final_pose(2, seed=3, duration=1.0)
    b = final_pose(2, seed=3, duration=1.0)
    c = final_pose(2, seed=4, duration=1.0)
    assert np.abs(a - b).max() <= 1e-9
    assert np.abs(a - c).max() > 1e-12


def test_heavier_belief_lifts_lighter_sags():
    """The configured share matters: believing the load 20 % heavier pushes it up, lighter sags."""
    base = final_pose(1, duration=1.0, sets=["sensors.noise=false"])[2]
    heavy = final_pose(1, duration=1.0, sets=["sensors.noise=false", "agent.mass_bias=0.2"])
    light = final_pose(1, duration=1.0, sets=["sensors.noise=false", "agent.mass_bias=-0.2"])
    assert heavy[2] > base + 1e-4
    assert light[2] < base - 1e-4


def test_a_mobile_team_carries_the_load_further_than_an_arm_reaches():
    scn = load_scenario("carry", robots=2, duration=4.5)
    sim, agents, _ = run_inprocess(scn)
    w = sim.world
    travel = w.load_com()[0]
    base_travel = w.base_poses()[:, 0] - sim.sensors.start[:, 0]
    assert travel > 0.3  # along the leader's force
    np.testing.assert_allclose(base_travel, travel, atol=0.12)  # the bases came along
    assert abs(w.load_com()[2] - w.layout.load_center[2]) < 0.01
    assert all(a.faults == 0 for a in agents) and sim.stats()["missed_commands"] == 0
