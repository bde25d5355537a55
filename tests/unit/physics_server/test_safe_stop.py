"""The watchdog and the safe stop (physics_server/safe_stop.py, Simulation.stop), in-process."""

from __future__ import annotations

import numpy as np
import pytest

from launch.scenarios.scenario import load_scenario
from physics_server.simulation import Simulation
from swarm import protocol


def sim_of(*sets: str, robots: int = 2) -> Simulation:
    return Simulation(load_scenario("hold", robots=robots, sets=list(sets)).config)


def answer(sim: Simulation, i: int, tau=None, status: str = "ok", source=None) -> bool:
    tau = sim.tau[i] if tau is None else tau
    return sim.command(i, protocol.encode_command(sim.tick, tau, status), source)


def hold_torque(sim: Simulation, i: int) -> np.ndarray:
    """Gravity compensation for robot i at its current state (MuJoCo's bias force)."""
    r = sim.world.robots[i]
    return sim.world.data.qfrc_bias[r.dof].copy()


@pytest.mark.parametrize("latency", [0, 1])
def test_realtime_watchdog_stops_a_silent_robot_after_20_ticks_and_brakes_it(latency):
    """Robot 1 answers ticks 0–4 only. Its last answer acts until it is more than
    `max_command_age` (3) ticks old, at step 7; the 20th step after without one, 27, stops it.
    With one tick of latency no robot has a command at step 0, which counts as missed."""
    sim = sim_of("server.mode=realtime", f"server.latency_ticks={latency}")
    q0 = sim.world.data.qpos[sim.world.robots[1].qpos].copy()
    for k in range(40):
        answer(sim, 0, hold_torque(sim, 0))
        if k < 5:
            answer(sim, 1, hold_torque(sim, 1))
        sim.step()
    stops = sim.stats()["stopped_robots"]
    assert [s["robot"] for s in stops] == [1]
    assert stops[0]["tick"] == 4 + 3 + 20 and "20 consecutive ticks" in stops[0]["reason"]
    assert sim.world.braked(1) and not sim.world.braked(0)
    np.testing.assert_array_equal(sim.tau[1], np.zeros(7))  # motors off
    assert sim.stats()["missed_by_robot"] == [latency, 20 + latency]
    for _ in range(1000):  # the brakes hold the arm where it stopped, with no motor torque
        answer(sim, 0, hold_torque(sim, 0))
        sim.step()
    q = sim.world.data.qpos[sim.world.robots[1].qpos]
    assert np.abs(q - q0).max() < 5e-3
    assert sim.stats()["missed_by_robot"] == [latency, 20 + latency]  # a stopped robot is not waited for


@pytest.mark.parametrize("latency", [0, 1])
def test_lockstep_never_stops_on_misses_the_server_waits_instead(latency):
    sim = sim_of(f"server.latency_ticks={latency}")
    for _ in range(30):
        answer(sim, 0)
        sim.step()
    assert sim.stats()["stopped_robots"] == []
    # with latency, robot 0's answer to the tick just stepped is already in for the next step
    assert sim.waiting_for.tolist() == [latency == 0, True]


@pytest.mark.parametrize("status", ["fault"])
def test_a_fault_status_stops_the_robot(status):
    sim = sim_of()
    assert not answer(sim, 0, np.zeros(7), status=status)
    assert sim.stats()["stopped_robots"][0]["reason"] == "the agent reported a fault"
    assert sim.waiting_for.tolist() == [False, True]  # the tick waits only for robot 1


def test_commands_from_a_second_source_are_refused():
    sim = sim_of()
    assert answer(sim, 0, source="agent-a")
    sim.step()
    assert not answer(sim, 0, source="agent-b")
    assert answer(sim, 0, source="agent-a")
    assert sim.rejected["foreign_source"] == 1


@pytest.mark.parametrize("latency", [0, 1])
def test_wrong_ticks_are_stale_late_or_future(latency):
    """At tick 5 the command due answers 5 − L: the tick before it is late, older is stale."""
    sim = sim_of(f"server.latency_ticks={latency}")
    for _ in range(5):
        answer(sim, 0), answer(sim, 1)
        sim.step()
    for seq in (1, 4 - latency, 9):
        assert not sim.command(0, protocol.encode_command(seq, np.zeros(7)))
    assert (sim.rejected["stale"], sim.late, sim.rejected["future"]) == (1, 1, 1)


def test_stop_mode_release_opens_the_grasp():
    sim = sim_of("server.stop_mode=release")
    sim.stop(1, "test")
    assert sim.world.braked(1) and not sim.world.grasped(1) and sim.world.grasped(0)


def test_an_injected_fault_is_scheduled_in_sim_time():
    sim = sim_of("server.inject_stop_robot=1", "server.inject_stop_at_s=0.005")
    for _ in range(10):
        answer(sim, 0), answer(sim, 1)
        sim.step()
    (stop,) = sim.stats()["stopped_robots"]
    assert stop["robot"] == 1 and stop["t"] == pytest.approx(0.005, abs=1e-9)


def test_a_reset_ramps_the_torque_under_the_brakes_then_releases_them():
    sim = sim_of()
    target = hold_torque(sim, 1)
    answer(sim, 0), answer(sim, 1, target)
    sim.step()
    sim.stop(1, "test")
    assert sim.reset_robot(0) == "robot 0 is not stopped"
    assert sim.reset_robot(1) is None and sim.stats()["resets"][0]["robot"] == 1
    applied, braked = [], []
    for _ in range(200):
        answer(sim, 0)
        assert answer(sim, 1, hold_torque(sim, 1), source="new-agent")
        sim.step()  # the tick's commands are limited and applied here
        applied.append(sim.tau[1].copy())
        braked.append(sim.world.braked(1))
    steps = np.abs(np.diff(np.vstack([np.zeros(7), *applied]), axis=0)).max(axis=1)
    assert steps.max() <= 1.0 + 1e-12  # the handover never steps the torque
    k = braked.index(False)  # released once the ramp reached the command
    assert k >= int(np.ceil(np.abs(target).max())) - 1 and not any(braked[k:])
    np.testing.assert_allclose(applied[-1], hold_torque(sim, 1), atol=1.0)
