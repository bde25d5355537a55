"""The agent's plumbing: torque limits and rate limits on its own side, faults, its action, and
what its telemetry reports."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from agents.agent import Action, Agent
from agents.load_belief import ConfiguredShare, ExcitedEstimate, KnownShare, TeamShareEstimate
from agents.telemetry import Telemetry
from launch.run.plan import agent_configs
from launch.scenarios.scenario import load_scenario
from physics_server.simulation import Simulation
from swarm import protocol
from swarm.config import agent_config


def agent_and_readings(scenario="fig2", sets=()):
    scn = load_scenario(scenario, sets=["sensors.noise=false", *sets])
    sim = Simulation(scn.config, 0)
    robot, cfg = agent_configs(scn.config, sim.world)[0]
    assert robot == 0
    return Agent(0, cfg), protocol.decode_sensors(sim.sensor_messages()[0])


def test_agent_rate_limits_its_own_commands():
    agent, s = agent_and_readings()
    taus = []
    for k in range(400):
        r = s._replace(seq=k, t=k * 0.001)
        if k >= 300:  # a 40 N step on the wrist force: the law wants a torque jump
            r = r._replace(ft=s.ft + np.array([0.0, 40.0, 0.0, 0.0, 0.0, 0.0]))
        taus.append(agent.step(r).tau.copy())
    steps = np.abs(np.diff(taus, axis=0)).max(axis=1)
    assert steps[300:].max() <= 1.0 + 1e-12
    assert agent.limiter.rate_clamps > 0
    assert np.all(np.abs(taus) <= np.array([87, 87, 87, 87, 12, 12, 12]) + 1e-12)


def test_a_failing_step_holds_the_last_torque_and_reports_a_fault(caplog):
    agent, s = agent_and_readings()
    telemetry = Telemetry(agent)
    first = agent.step(s)
    good = first.tau.copy()
    telemetry.record(s.t, first, 1.0)
    bad = s._replace(seq=1, t=0.001, q=np.full(7, np.nan))
    with caplog.at_level(logging.WARNING, logger="swarm.agent"):
        action = agent.step(bad)
        telemetry.record(bad.t, action, 1.0)
    tau, status = action.tau, action.status
    assert status == "fault" and agent.faults == 1
    np.testing.assert_array_equal(tau, good)
    assert "fault" in caplog.text
    assert "agent 0" in caplog.text and "t=0.001" in caplog.text
    assert telemetry.stats()["faults"] == 1


def test_a_step_answers_with_an_action():
    agent, s = agent_and_readings()
    action = agent.step(s)
    assert isinstance(action, Action)
    assert action.tau.shape == (7,) and np.isfinite(action.tau).all()
    assert action.status == "ok" and action.base is None and action.belief is None
    assert agent.ticks == 1 and agent.started and agent.wrench is not None


def test_an_agent_on_a_mobile_base_answers_with_a_base_setpoint():
    scn = load_scenario("carry", robots=2, sets=["sensors.noise=false"])
    sim = Simulation(scn.config, 0)
    robot, cfg = agent_configs(scn.config, sim.world)[1]
    assert cfg.mobile
    agent = Agent(robot, cfg)
    action = agent.step(protocol.decode_sensors(sim.sensor_messages()[1]))
    assert action.base is not None and action.base.shape == (3,)
    np.testing.assert_array_equal(action.base, agent.base_cmd)


def test_telemetry_logs_and_stats():
    agent, s = agent_and_readings()
    telemetry = Telemetry(agent)
    for k in range(50):
        r = s._replace(seq=k, t=k * 0.001)
        telemetry.record(r.t, agent.step(r), 10.0 + k)
    logs = telemetry.logs()
    assert set(logs) == {"wrench", "inertial"}
    assert logs["wrench"].shape == (5, 7)  # [t, ŵ] every 10th tick
    np.testing.assert_allclose(logs["wrench"][:, 0], [0.0, 0.01, 0.02, 0.03, 0.04])
    assert logs["inertial"].shape == (0, 5)  # a configured share is never revised
    stats = telemetry.stats()
    assert stats["id"] == 0 and stats["ticks"] == 50 and stats["faults"] == 0
    assert stats["switches"] == [] and "estimate" not in stats
    assert stats["compute_p50_us"] == pytest.approx(np.percentile(10.0 + np.arange(1, 50), 50))
    assert stats["rate_clamps"] == agent.limiter.rate_clamps


@pytest.mark.parametrize(
    "table,cls",
    [
        ({}, ConfiguredShare),
        ({"share": "known", "share_mass": 2.0}, KnownShare),
        ({"estimation": "excite"}, ExcitedEstimate),
        ({"estimation": "share"}, TeamShareEstimate),
    ],
)
def test_the_agent_holds_the_belief_its_estimation_mode_asks_for(table, cls):
    agent = Agent(0, agent_config(table))
    assert type(agent.belief) is cls
    if cls is TeamShareEstimate:
        assert agent.belief.share.mass == 0.0  # the old agent.share
    if cls is ExcitedEstimate:
        assert agent.belief.inertial.mass == 0.0  # the old agent.inertial
        assert agent.estimator.tare.n == 0  # the excitation finds the sensor bias itself


@pytest.mark.parametrize("name", ["panda", "xarm7", "ur5", "kinova"])
def test_an_agent_on_each_arm_builds_its_own_model_and_holds_its_load(name):
    scn = load_scenario("fig2", sets=["sensors.noise=false", f"robot.model={name}"])
    sim = Simulation(scn.config, 0)
    ((_, cfg),) = agent_configs(scn.config, sim.world)
    agent = Agent(0, cfg)
    n = len(sim.world.robots[0].qpos)
    assert cfg.model == name and agent.joints == n == agent.model.model.nv
    np.testing.assert_array_equal(agent.limiter.limits, sim.limiter.limits[0, :n])
    start = sim.world.load_pose()[:3].copy()
    for _ in range(300):
        s = protocol.decode_sensors(sim.sensor_messages()[0], n)
        a = agent.step(s)
        assert a.tau.shape == (n,)
        assert sim.command(0, protocol.encode_command(s.seq, a.tau, a.status, a.base, a.grip))
        sim.step()
    assert agent.faults == 0
    assert np.linalg.norm(sim.world.load_pose()[:3] - start) < 1e-3
