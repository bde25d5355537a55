"""Which command each step applies (physics_server/command_window.py), alone and in the
Simulation: one tick of latency in lockstep, the newest young-enough command in real time."""

from __future__ import annotations

import numpy as np
import pytest

from launch.scenarios.scenario import load_scenario
from physics_server.command_window import Arrival, CommandWindow
from physics_server.simulation import Simulation
from swarm import protocol


def sim_of(*sets: str, robots: int = 1) -> Simulation:
    return Simulation(load_scenario("hold", robots=robots, sets=list(sets)).config)


def gravity(sim: Simulation, i: int = 0) -> np.ndarray:
    r = sim.world.robots[i]
    return sim.world.data.qfrc_bias[r.dof].copy()


def send(sim: Simulation, seq: int, tau: np.ndarray, i: int = 0) -> bool:
    return sim.command(i, protocol.encode_command(seq, tau))


def test_the_window_refuses_what_it_cannot_mean():
    with pytest.raises(ValueError, match="latency_ticks must be 0 or 1"):
        CommandWindow(n=1, latency_ticks=2, max_age=3)
    with pytest.raises(ValueError, match="max_age must be at least"):
        CommandWindow(n=1, latency_ticks=1, max_age=0)


def test_lockstep_with_latency_the_step_applies_the_answer_to_the_tick_before():
    w = CommandWindow(n=1, latency_ticks=1, max_age=3)
    assert w.due_tick(0, 0) == 0  # the first step has no earlier answer: its own tick's
    assert w.due_tick(0, 7) == 6
    assert w.arrival(0, 6, 7, False, False) is Arrival.DUE
    assert w.arrival(0, 6, 7, True, False) is Arrival.DUPLICATE
    assert w.arrival(0, 7, 7, True, False) is Arrival.EARLY
    assert w.arrival(0, 5, 7, False, False) is Arrival.LATE
    assert w.arrival(0, 4, 7, False, False) is Arrival.STALE
    assert w.arrival(0, 8, 7, False, False) is Arrival.FUTURE
    w0 = CommandWindow(n=1, latency_ticks=0, max_age=3)  # the strict chain
    assert w0.due_tick(0, 7) == 7 and w0.arrival(0, 6, 7, False, False) is Arrival.LATE


def test_real_time_applies_ages_one_to_max_and_never_an_older_one_after_a_newer():
    w = CommandWindow(n=1, latency_ticks=1, max_age=3)
    tick = 20
    for age in (1, 2, 3):
        assert w.arrival(0, tick - age, tick, False, True) is Arrival.DUE
    assert w.arrival(0, tick - 4, tick, False, True) is Arrival.LATE
    assert w.arrival(0, tick, tick, False, True) is Arrival.EARLY  # acts at the next step
    w.seq[0] = tick - 1  # held for this step: an older one may not replace it
    assert w.arrival(0, tick - 2, tick, True, True) is Arrival.STALE
    assert w.arrival(0, tick - 1, tick, True, True) is Arrival.DUPLICATE


@pytest.mark.parametrize("age", [1, 2, 3])
def test_in_real_time_a_command_of_age_up_to_three_is_applied_and_counted(age):
    sim = sim_of("server.mode=realtime")
    for _ in range(10):
        sim.step()
    tau = gravity(sim) + 0.5  # a torque no earlier step had
    before = sim.tau[0].copy()
    assert send(sim, sim.tick - age, tau)
    np.testing.assert_array_equal(sim.raw[0, :7], tau)  # taken for this step
    sim.step()
    assert np.abs(sim.tau[0] - before).max() > 0.1  # and applied (within the rate limit)
    hist = sim.stats()["command_ages"][0]
    assert hist[str(age)] == 1 and sum(v for k, v in hist.items() if k != "held") == 1
    assert hist["held"] == 10  # the ten steps before had nothing
    assert sim.late == 0


def test_in_real_time_a_command_of_age_four_is_not_applied_and_is_counted_late():
    sim = sim_of("server.mode=realtime")
    for _ in range(10):
        sim.step()
    before = sim.tau[0].copy()
    assert not send(sim, sim.tick - 4, gravity(sim) + 0.5)
    sim.step()
    np.testing.assert_array_equal(sim.tau[0], before)  # the last torque, held
    assert sim.late == 1 and sim.stats()["command_ages"][0]["held"] == 11


def test_in_real_time_an_older_command_after_a_newer_one_is_never_applied():
    sim = sim_of("server.mode=realtime")
    for _ in range(10):
        sim.step()
    newer, older = gravity(sim) + 0.2, gravity(sim) - 0.2
    tick = sim.tick
    assert send(sim, tick - 1, newer)
    assert not send(sim, tick - 2, older)  # arrives second, answers an older tick: refused
    assert sim.rejected["stale"] == 1
    np.testing.assert_array_equal(sim.raw[0, :7], newer)
    sim.step()
    assert sim.stats()["command_ages"][0]["1"] == 1
    # nor at a later step, once the newer one has acted, though it is still young enough
    assert not send(sim, tick - 2, older)
    assert sim.rejected["stale"] == 2


def test_in_real_time_twenty_held_ticks_in_a_row_stop_the_robot():
    """The last answer (to tick 4) acts at step 5, again at 6 and 7 (ages 2 and 3), and from
    step 8 nothing young enough is left: the 20th such step, 27, stops the robot."""
    sim = sim_of("server.mode=realtime")
    for _ in range(5):
        send(sim, sim.tick, gravity(sim))  # early: each acts at the next step
        sim.step()
    for _ in range(22):  # steps 5–26: 5 applies, 6 and 7 apply it again, 8–26 hold (19)
        sim.step()
    assert sim.stats()["stopped_robots"] == []
    assert sim.stats()["command_ages"][0] == {"0": 0, "1": 5, "2": 1, "3": 1, "held": 1 + 19}
    sim.step()  # the 20th step in a row with no command young enough
    (stop,) = sim.stats()["stopped_robots"]
    assert "20 consecutive ticks" in stop["reason"] and sim.world.braked(0) and stop["tick"] == 27
    assert sim.stats()["command_ages"][0]["held"] == 1 + 20  # step 0 had none yet


def test_lockstep_with_latency_reapplies_the_first_answer_and_then_runs_a_tick_behind():
    sim = sim_of()  # lockstep, latency_ticks = 1 (the default)
    first = gravity(sim) + 0.1
    assert send(sim, 0, first)  # due at step 0: nothing older exists
    assert not sim.waiting_for.any()
    sim.step()
    assert not sim.waiting_for.any()  # step 1 applies the answer to tick 0 again
    second = gravity(sim) + 0.3
    assert send(sim, 1, second)  # early: held for step 2
    sim.step()
    assert not sim.waiting_for.any()  # already due
    sim.step()
    hist = sim.stats()["command_ages"][0]
    assert hist["0"] == 1 and hist["1"] == 2 and hist["held"] == 0
    assert sim.waiting_for.tolist() == [True]  # the answer to tick 2 has not come


def test_lockstep_after_a_skipped_tick_the_agents_newer_answer_restarts_its_timing():
    """An agent behind skips to the newest reading: its answer to the tick just published,
    with nothing for the tick due, is taken at once and the robot's timing restarts there."""
    sim = sim_of()
    send(sim, 0, gravity(sim))
    sim.step()
    sim.step()  # step 1 re-applied tick 0's answer; tick 1 was never answered
    assert sim.waiting_for.tolist() == [True]
    assert send(sim, 2, gravity(sim))  # the answer to tick 2, the one just published
    assert sim.skipped == 1 and not sim.waiting_for.any()
    sim.step()
    assert not sim.waiting_for.any()  # re-applied at step 3, as a first step's is
    assert sim.stats()["skipped_ticks"] == 1


def test_the_histogram_is_in_the_stats_per_robot():
    sim = sim_of("server.mode=realtime", robots=2)
    for _ in range(3):
        send(sim, sim.tick, gravity(sim, 0), 0)
        sim.step()
    ages = sim.stats()["command_ages"]
    assert len(ages) == 2 and list(ages[0]) == ["0", "1", "2", "3", "held"]
    assert ages[0]["1"] == 2 and ages[0]["held"] == 1 and ages[1]["held"] == 3
