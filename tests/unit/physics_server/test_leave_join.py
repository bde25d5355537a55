"""Helpers leave and join at run time (issue 15): the world opens one robot's grasp and closes it
again if its hand is back at its grasp, by the operator's command or on a schedule; the agent,
told nothing, sees its own grasp open, holds nothing and holds still, and takes its share up
again when it closes. Whole runs of a helper leaving and joining: tests/scenarios/test_leave_join.py."""

from __future__ import annotations

import numpy as np
import pytest

from agents.agent import Agent
from launch.run.plan import agent_configs
from launch.scenarios.scenario import load_scenario
from physics_server.simulation import Simulation
from swarm import protocol
from swarm import record_format as fmt
from swarm.config_tables import ConfigError

LEAVE_JOIN = ["world.leave_robot=3", "world.leave_s=1.0", "world.join_s=2.0"]


def test_release_and_grasp_refuse_what_cannot_be_done_in_one_line():
    sim = Simulation(load_scenario("hold", robots=2).config, 0)
    sink = fmt.MemorySink()
    sim.attach(sink)
    assert sim.grasp_robot(0) == "robot 0 holds the load already"
    assert sim.release_robot(5) == "no robot 5 (robots 0 to 1)"
    assert sim.grasp_robot(-1) == "no robot -1 (robots 0 to 1)"
    assert sim.release_robot(1) is None and not sim.world.grasped(1)
    assert sim.release_robot(1) == "robot 1 holds nothing to let go of"
    assert sim.grasp_robot(1) is None and sim.world.grasped(1)  # the hand never moved: in reach
    assert sim.stats()["releases"] == [0, 1] and sim.stats()["grasps"] == [0, 1]
    events = [(e["kind"], e["robot"]) for e in sink.messages[fmt.EVENTS]]
    assert events == [(fmt.RELEASE, 1), (fmt.GRASP, 1)]  # the refusals leave no event


def test_a_hand_away_from_its_handle_is_shown_its_handle_and_cannot_close_there():
    import mujoco

    sim = Simulation(load_scenario("hold", robots=2).config, 0)
    sink = fmt.MemorySink()
    sim.attach(sink)
    w = sim.world
    assert sim.release_robot(1) is None
    w.data.qpos[w.load_qpos] += 0.05  # the load moved 5 cm along x, away from the open hand
    mujoco.mj_kinematics(w.model, w.data)
    dist, angle = w.grasp_error(1)
    assert dist == pytest.approx(0.05, abs=1e-6) and angle == pytest.approx(0.0, abs=1e-9)
    assert not any(protocol.decode_sensors(m).handle is not None for m in sim.sensor_messages())
    assert sim.grasp_robot(1) is None  # asked to join: not closed, shown its handle
    assert not w.grasped(1) and sim.joining[1]
    assert (
        sink.messages[fmt.EVENTS][-1]["kind"] == fmt.JOIN
        and "5.0 cm away" in sink.messages[fmt.EVENTS][-1]["detail"]
    )
    seen = [protocol.decode_sensors(m) for m in sim.sensor_messages()]
    assert seen[0].handle is None  # robot 0 holds on: it sees nothing new
    handle = seen[1].handle
    # its handle is where its TCP was, 5 cm along the world's x in its own base frame
    r = w.robots[1]
    base_R = w.data.xmat[r.base_body].reshape(3, 3)
    tcp = base_R.T @ (w.data.xpos[r.tcp_body] - w.data.xpos[r.base_body])
    np.testing.assert_allclose(handle[:3] - tcp, base_R.T @ [0.05, 0, 0], atol=1e-9)
    # its gripper closing there, 5 cm short, takes no hold: counted
    sim.command(1, protocol.encode_command(sim.tick, np.zeros(7), "ok", None, "close"))
    assert not w.grasped(1) and sim.grips_refused[1] == 1
    # back at the handle it does
    w.data.qpos[w.load_qpos] -= 0.05
    mujoco.mj_kinematics(w.model, w.data)
    sim.step()
    # its answer to this tick is held for the next step (one tick of latency), then it closes
    assert sim.command(1, protocol.encode_command(sim.tick, np.zeros(7), "ok", None, "close"))
    assert not w.grasped(1)
    sim.step()
    assert w.grasped(1) and not sim.joining[1]
    sim.stop(0, "test")
    assert sim.grasp_robot(0) == "robot 0 holds the load already"
    assert sim.release_robot(1) is None
    sim.stop(1, "test")
    assert sim.grasp_robot(1) == "robot 1 is in a safe stop; reset it first"


def test_the_operators_release_and_grasp_reach_the_world():
    sim = Simulation(load_scenario("hold", robots=2).config, 0)
    assert sim.operator(protocol.decode_operator(protocol.encode_operator("release", 0))) is None
    assert not sim.world.grasped(0)
    assert sim.operator(protocol.decode_operator(protocol.encode_operator("grasp", 0))) is None
    assert sim.world.grasped(0)
    assert (
        sim.operator(protocol.decode_operator(protocol.encode_operator("reset", 0)))
        == "robot 0 is not stopped"
    )


def test_a_join_before_the_leave_is_refused():
    with pytest.raises(ConfigError, match="join_s"):
        load_scenario("hold", sets=["world.leave_robot=1", "world.leave_s=2", "world.join_s=1"])


def test_an_agent_with_its_grasp_open_holds_nothing_and_stays_clear_until_asked_back():
    scn = load_scenario("hold", robots=4)
    sim = Simulation(scn.config, 0)
    agents = [Agent(i, a) for i, a in agent_configs(scn.config, sim.world)]
    share = agents[3].model.share_mass
    assert share > 0
    tips = []
    for tick in range(2600):
        if tick == 200:
            assert sim.release_robot(3) is None
        if tick == 1200:
            assert sim.grasp_robot(3) is None  # 5 cm away: asked to join
        for i, (agent, payload) in enumerate(zip(agents, sim.sensor_messages())):
            s = protocol.decode_sensors(payload)
            assert (s.handle is not None) == (i == 3 and sim.joining[3]), (tick, i)
            a = agent.step(s)
            sim.command(i, protocol.encode_command(s.seq, a.tau, a.status, a.base, a.grip))
        sim.step()
        if 210 <= tick < 1200:
            assert agents[3].model.share_mass == 0.0
            tips.append(agents[3].model.base_p_tcp.copy())
    tips = np.array(tips)
    moved = np.linalg.norm(tips[-1] - tips[0])
    assert moved == pytest.approx(0.05, abs=0.005)  # backed off its retreat, 5 cm
    assert np.ptp(tips[-300:], axis=0).max() < 0.002  # and held there
    assert sim.world.grasped(3) and not sim.joining[3]  # came back and took hold
    assert agents[3].model.share_mass == pytest.approx(share)
    assert not any(a.grasp_changes for a in agents[:3])
