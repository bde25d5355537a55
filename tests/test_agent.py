"""The agent's plumbing: torque limits and rate limits on its own side, and faults."""

from __future__ import annotations

import numpy as np

from agents.agent import Agent
from launch.plan import agent_configs
from physics_server.simulation import Simulation
from swarm import protocol
from swarm.config import load_scenario


def agent_and_readings(scenario="fig2"):
    cfg = load_scenario(scenario, sets=["sensors.noise=false"])
    sim = Simulation(cfg, 0)
    c = agent_configs(cfg, sim.world)[0]
    return Agent(0, c["agent"]), protocol.decode_sensors(sim.sensor_message(0))


def test_agent_rate_limits_its_own_commands():
    agent, s = agent_and_readings()
    taus = []
    for k in range(400):
        r = dict(s, seq=k, t=k * 0.001)
        if k >= 300:  # a 40 N step on the wrist force: the law wants a torque jump
            r["ft"] = s["ft"] + np.array([0.0, 40.0, 0.0, 0.0, 0.0, 0.0])
        taus.append(agent.step(r)[0].copy())
    steps = np.abs(np.diff(taus, axis=0)).max(axis=1)
    assert steps[300:].max() <= 1.0 + 1e-12
    assert agent.limiter.rate_clamps > 0
    assert np.all(np.abs(taus) <= np.array([87, 87, 87, 87, 12, 12, 12]) + 1e-12)


def test_a_failing_step_holds_the_last_torque_and_reports_a_fault(capsys):
    agent, s = agent_and_readings()
    good = agent.step(s)[0].copy()
    bad = dict(s, seq=1, t=0.001, q=np.full(7, np.nan))
    tau, status = agent.step(bad)
    assert status == "fault" and agent.faults == 1
    np.testing.assert_array_equal(tau, good)
    assert "fault" in capsys.readouterr().err
