"""The most damping an arm's own inertia admits at the control period (agents/damping_bound.py)."""

from __future__ import annotations

import numpy as np
import pytest

from agents.damping_bound import LOAD_GYRATION_RADIUS, RATE_LIMIT, damping_scale, decay_rate, rate_limit
from agents.model import RobotModel
from agents.selection import selection
from physics_server.build import build_world
from swarm.config import RobotConfig, SwarmConfig, TeamConfig
from swarm.config_agent import DecoupledGains, parse_context

DT = 0.001
G = DecoupledGains()
TASK = np.array([G.dx_pos] * 3 + [G.dx_rot] * 3)
NULL = np.array([G.dn_pos] * 3 + [G.dn_rot] * 3)
FIG5 = [selection(np.array(parse_context(d)), np.pi / 2) for d in ("110001", "011100")]


def at_grasp(name: str) -> RobotModel:
    w = build_world(SwarmConfig(robot=RobotConfig(model=name), robots=TeamConfig(count=1)))
    q = w.layout.placements[0].q_grasp
    model = RobotModel(0.0, arm=name)
    model.update(q, np.zeros(len(q)))
    return model


def test_the_decay_rate_is_what_one_tick_of_the_damped_arm_does():
    """ρ is the largest eigenvalue of (M + dt B)⁻¹ dt Jᵀ D J: one implicit-friction tick of
    q̇⁺ = (M + dt B)⁻¹ (M − dt Jᵀ D J) q̇ shrinks the matching eigenvector by 1 − ρ."""
    model = at_grasp("xarm7")
    D = np.diag(TASK)
    rho = decay_rate(model, D, DT)
    M = model.M_c + DT * np.diag(model.model.damping)
    step = np.linalg.solve(
        M, model.M_c + DT * np.diag(model.model.damping) - DT * model.base_J_tcp.T @ D @ model.base_J_tcp
    )
    assert max(abs(np.linalg.eigvals(step))) == pytest.approx(abs(1 - rho), rel=1e-9)


@pytest.mark.parametrize("rho,grows", [(0.7, False), (0.95, False), (1.05, True), (1.6, True)])
def test_with_one_tick_of_latency_a_rate_beyond_one_grows(rho, grows):
    """The delayed map q̇⁺ = q̇ − ρ q̇⁻ (the damping computed from the state a tick old):
    simulated, a mode dies out for ρ < 1 and grows for ρ > 1, the limit `rate_limit(1)` is for."""
    v = [1.0, 1.0]
    for _ in range(400):
        v.append(v[-1] - rho * v[-2])
    assert (abs(v[-1]) > 1.0) == grows
    assert rate_limit(1) < 1.0 < rate_limit(0) < 2.0


def test_a_held_loads_inertia_lowers_the_rate_as_the_joint_space_inertia_says():
    """An inertia I on each rotation axis at the TCP adds I J_ωᵀ J_ω to M (the holding prior)."""
    model = at_grasp("kinova")
    D = np.diag(TASK)
    inertia = 2.0 * LOAD_GYRATION_RADIUS**2
    J = model.base_J_tcp
    M = model.M_c + DT * np.diag(model.joint_damping) + inertia * J[3:].T @ J[3:]
    expected = max(abs(np.linalg.eigvals(np.linalg.solve(M, DT * J.T @ D @ J))))
    assert decay_rate(model, D, DT, inertia) == pytest.approx(expected, rel=1e-12)
    assert decay_rate(model, D, DT, inertia) < 0.5 * decay_rate(model, D, DT)


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_an_arm_whose_inertia_admits_the_gains_keeps_them(name):
    scale = damping_scale(at_grasp(name), TASK, NULL, FIG5, DT)
    assert scale.pos == scale.rot == 1.0
    assert scale.rate_rot < RATE_LIMIT


def test_a_light_wrist_is_damped_as_much_as_it_can_be():
    model = at_grasp("kinova")
    scale = damping_scale(model, TASK, NULL, FIG5, DT)
    assert scale.rate_rot > 5.0  # the Kinova's 0.8 g·m² last link, with the Panda's gains
    assert scale.rot == pytest.approx(RATE_LIMIT / scale.rate_rot)
    # scaled, the rotational block's rate is at the limit
    after = damping_scale(
        model, TASK * [1, 1, 1, *[scale.rot] * 3], NULL * [1, 1, 1, *[scale.rot] * 3], FIG5, DT
    )
    assert after.rate_rot == pytest.approx(RATE_LIMIT, rel=1e-9) and after.rot == pytest.approx(1.0)


@pytest.mark.parametrize("latency", [0, 1])
def test_the_law_starts_with_the_bounded_damping_and_a_kinova_holds_still(latency):
    """Empty-handed the wrist is bounded; holding, all of the damping without latency, and with
    one tick the damping the share admits as a body of radius LOAD_GYRATION_RADIUS."""
    from agents.agent import Agent
    from launch.run.plan import agent_configs
    from launch.scenarios.scenario import load_scenario
    from physics_server.simulation import Simulation
    from swarm import protocol

    scn = load_scenario(
        "fig5",
        robots=1,
        sets=[
            "robot.model=kinova",
            "robot.mobile=false",
            "sensors.noise=false",
            f"server.latency_ticks={latency}",
        ],
    )
    sim = Simulation(scn.config, 0)
    ((_, cfg),) = agent_configs(scn.config, sim.world)
    agent = Agent(0, cfg)
    start = sim.world.hand_poses()[0, :3].copy()
    for _ in range(400):  # the grasp open, the hand holding nothing: only its own light wrist
        s = protocol.decode_sensors(sim.sensor_messages()[0], agent.joints)
        a = agent.step(s)
        sim.command(0, protocol.encode_command(s.seq, a.tau, a.status, a.base, a.grip))
        sim.step()
    law = agent.law
    assert law.damping.rot < 0.5 and law.damping.pos == 1.0
    np.testing.assert_allclose(law.Dx[3:], G.dx_rot * law.damping.rot)
    np.testing.assert_allclose(law.follow_gain, (1 + law.alpha) / law.Dx)
    assert np.linalg.norm(sim.world.hand_poses()[0, :3] - start) < 1e-3  # unbounded, it spins off by 0.2 m
    for _ in range(300):  # the grasp closes at 0.5 s: the load's own inertia joins the wrist's
        s = protocol.decode_sensors(sim.sensor_messages()[0], agent.joints)
        a = agent.step(s)
        sim.command(0, protocol.encode_command(s.seq, a.tau, a.status, a.base, a.grip))
        sim.step()
    assert sim.world.grasped(0) and law.holding
    if latency == 0:
        assert law.damping.rot == 1.0 and law.damping.rate_rot == law.bound.rate_rot
        np.testing.assert_allclose(law.Dx[3:], G.dx_rot)
    else:
        limit = rate_limit(1)
        assert law.bound.rot == pytest.approx(limit / law.bound.rate_rot)
        # the share's prior inertia lowers the rate, so more of the damping is kept
        assert law.bound.rot < law.damping.rot < 1.0 and law.damping.rate_rot < law.bound.rate_rot
        assert law.damping.rot == pytest.approx(limit / law.damping.rate_rot)
        np.testing.assert_allclose(law.Dx[3:], G.dx_rot * law.damping.rot)
    assert np.linalg.norm(sim.world.hand_poses()[0, :3] - start) < 2e-3  # and it holds the box
