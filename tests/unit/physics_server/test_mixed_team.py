"""A team of different arms in one world (issue 16): each robot built from its own URDF, its
sensors on the wire with its own joint count, its commands checked against its own model and
limited to its own URDF's efforts."""

from __future__ import annotations

import numpy as np
import pytest

from launch.run.plan import agent_configs
from launch.scenarios.scenario import load_scenario
from physics_server.simulation import Simulation
from swarm import arms, protocol, wire
from swarm import record_format as fmt

MODELS = ("panda", "xarm7", "ur5", "kinova")


@pytest.fixture(scope="module")
def sim() -> Simulation:
    scn = load_scenario("carry", robots=4, sets=["sensors.noise=false", f"robots.models={','.join(MODELS)}"])
    return Simulation(scn.config, 0)


def test_each_robot_is_its_own_arm_at_its_own_grasp_pose(sim):
    w = sim.world
    assert w.models == MODELS
    assert w.joint_counts.tolist() == [7, 7, 6, 6]
    tcps = []
    for r, p in zip(w.robots, w.layout.placements):
        a = arms.arm(p.model)
        assert r.n == a.n == len(p.q_grasp)
        np.testing.assert_array_equal(w.data.qpos[r.qpos], p.q_grasp)
        assert np.all(p.q_grasp >= a.lower) and np.all(p.q_grasp <= a.upper)
        # every TCP at the same point of its own base frame (the layout's), pointing down
        base_R = w.data.xmat[r.base_body].reshape(3, 3)
        tcps.append(base_R.T @ (w.data.xpos[r.tcp_body] - w.data.xpos[r.base_body]))
        z = w.data.xmat[r.tcp_body].reshape(3, 3)[:, 2]
        np.testing.assert_allclose(z, [0.0, 0.0, -1.0], atol=1e-5)
    np.testing.assert_allclose(tcps, np.tile(tcps[0], (4, 1)), atol=1e-5)
    # only the Panda's sensor carries a hand: the others' sensor is on their massless TCP link
    np.testing.assert_allclose(w.hand_mass, [0.76, 0.0, 0.0, 0.0], atol=0.01)


def test_each_robots_sensors_go_out_with_its_own_joint_count(sim):
    w = sim.world
    for i, payload in enumerate(sim.sensor_messages()):
        n = int(w.joint_counts[i])
        s = protocol.decode_sensors(payload, n)
        np.testing.assert_allclose(s.q, w.data.qpos[w.robots[i].qpos], atol=1e-12)
        with pytest.raises(wire.ProtocolError) as err:
            protocol.decode_sensors(payload, 13 - n)  # the other arm's count
        assert err.value.reason == "length"


def test_a_command_of_another_arms_length_is_refused_and_counted(sim):
    before = sim.rejected["length"]
    assert not sim.command(2, protocol.encode_command(sim.tick, np.zeros(7)))  # the UR5 has 6 joints
    assert not sim.command(0, protocol.encode_command(sim.tick, np.zeros(6)))  # the Panda has 7
    assert sim.rejected["length"] == before + 2
    assert not sim.received[0] and not sim.received[2]


def test_each_robots_torques_are_limited_to_its_own_urdfs_efforts():
    scn = load_scenario("carry", robots=4, sets=["sensors.noise=false", f"robots.models={','.join(MODELS)}"])
    sim = Simulation(scn.config, 0)
    for i, name in enumerate(MODELS):
        a = arms.arm(name)
        assert sim.command(i, protocol.encode_command(sim.tick, np.full(a.n, 200.0)))  # beyond every limit
    sim.step()
    w = sim.world
    for i, name in enumerate(MODELS):
        a = arms.arm(name)
        np.testing.assert_array_equal(sim.tau[i, : a.n], a.torque_limits)  # the first command: magnitude only
        assert not sim.tau[i, a.n :].any()
        np.testing.assert_array_equal(w.data.ctrl[w.robots[i].actuators], a.torque_limits)
    assert sim.limiter.limit_clamps.tolist() == [1, 1, 1, 1]


def test_the_record_holds_each_arms_own_joints():
    scn = load_scenario("carry", robots=4, sets=["sensors.noise=false", f"robots.models={','.join(MODELS)}"])
    sim = Simulation(scn.config, 0)
    sink = fmt.MemorySink()
    sim.attach(sink)
    states = [sink.messages[fmt.robot_state(i)][-1] for i in range(4)]
    assert [len(s["q"]) for s in states] == [7, 7, 6, 6]
    traj = fmt.trajectory(sink.messages, 4, sim.world.hand_mass, sim.world.layout.load_half_size)
    assert traj["q"].shape[1:] == (4, 7)
    np.testing.assert_array_equal(traj["q"][-1, 2, :6], sim.world.data.qpos[sim.world.robots[2].qpos])
    assert not traj["q"][:, 2:, 6].any()  # the 6-joint arms' seventh entry is zero
    np.testing.assert_allclose(traj["hand_mass"][-1], sim.world.hand_mass)


def test_each_agent_is_told_only_its_own_arm(sim):
    for (_, cfg), name in zip(agent_configs(sim.cfg, sim.world), MODELS):
        assert cfg.model == name


def test_dry_joint_friction_is_simulated_only_when_asked():
    base = ["sensors.noise=false", "robot.model=xarm7"]
    off = Simulation(load_scenario("fig2", sets=base).config, 0)
    on = Simulation(load_scenario("fig2", sets=[*base, "robot.dry_friction=true"]).config, 0)
    dofs = off.world.robots[0].dof
    assert not off.world.model.dof_frictionloss[dofs].any()
    np.testing.assert_array_equal(on.world.model.dof_frictionloss[dofs], 1.0)  # the xArm7 URDF's
    np.testing.assert_array_equal(on.world.model.dof_damping[dofs], off.world.model.dof_damping[dofs])
    assert off.world.model.dof_damping[dofs].tolist() == [10, 10, 5, 5, 5, 2, 2]


def test_an_arm_whose_meshes_are_unreadable_is_drawn_as_capsules_of_no_mass():
    sim = Simulation(load_scenario("fig2", sets=["robot.model=kinova"]).config, 0)
    m = sim.world.model
    links = [m.body(f"r0/j2s6s200_link_{k}").id for k in range(1, 7)]
    for b in links:
        geoms = np.flatnonzero(m.geom_bodyid == b)
        assert len(geoms) == 1 and m.geom_type[geoms[0]] == 3  # mjGEOM_CAPSULE
    assert m.body_subtreemass[m.body("r0/arm_base").id] == pytest.approx(
        arms.arm("kinova").moving_mass, rel=0.2
    )
