"""The server's spine in-process: commands, base setpoints and leader pushes through the wire
messages, the limits it enforces, and its counters."""

from __future__ import annotations

import numpy as np
import pytest

from launch.scenarios.scenario import load_scenario
from physics_server.leader_limits import check_leader_limits
from physics_server.simulation import Simulation
from swarm import protocol, wire
from swarm.config import LeaderLimits


def wrench(force, torque=(0.0, 0.0, 0.0)) -> np.ndarray:
    return np.concatenate([np.asarray(force, float), np.asarray(torque, float)])


def load_height_after(ticks: int, push: bytes | None) -> tuple[float, Simulation]:
    """Load height after `ticks` steps with no agents (zero torques), optionally pushed."""
    scn = load_scenario("hold", robots=1, sets=["sensors.noise=false"])
    sim = Simulation(scn.config)
    if push is not None:
        assert sim.leader_message(push, scn.config.leader) is None
    for _ in range(ticks):
        sim.step()
    return float(sim.world.load_pose()[2]), sim


def test_push_acts_on_the_load_in_the_simulation():
    up = np.array([0.0, 0.0, 30.0])
    z_pushed, sim = load_height_after(50, protocol.encode_leader(force=up, ramp=0.01))
    z_free, _ = load_height_after(50, None)
    np.testing.assert_allclose(sim.leader.applied, wrench(up), atol=1e-9)
    np.testing.assert_array_equal(sim.world.data.xfrc_applied[sim.world.load_body], sim.leader.applied)
    assert z_pushed > z_free + 1e-4


@pytest.mark.parametrize(
    "kw,words",
    [
        (dict(force=(250.0, 0.0, 0.0)), ["force", "250.0", "200.0"]),
        (dict(force=(150.0, 150.0, 0.0)), ["force", "212.1"]),
        (dict(torque=(0.0, 60.0, 0.0)), ["torque", "60.0"]),
        (dict(force=(1.0, 0.0, 0.0), duration=601.0), ["duration", "601.0"]),
        (dict(force=(1.0, 0.0, 0.0), point=(11.0, 0.0, 0.0)), ["point", "10 m"]),
    ],
)
def test_simulation_rejects_push_over_limits(kw, words):
    scn = load_scenario("hold", robots=1)
    sim = Simulation(scn.config)
    err = sim.leader_message(protocol.encode_leader(**kw), scn.config.leader)
    assert err is not None and "\n" not in err
    for w in words:
        assert w in err
    assert sim.rejected["range"] == 1 and sum(sim.rejected.values()) == 1
    assert sim.leader.pending == [] and sim.leader.push is None
    sim.step()
    np.testing.assert_array_equal(sim.leader.applied, np.zeros(6))


def test_simulation_accepts_push_at_the_limit_and_counts_bad_payloads():
    scn = load_scenario("hold", robots=1)
    sim = Simulation(scn.config)
    assert sim.leader_message(protocol.encode_leader(force=(200.0, 0.0, 0.0)), scn.config.leader) is None
    assert len(sim.leader.pending) == 1 and not sim.rejected
    assert sim.leader_message(b"\xc1", scn.config.leader) is not None
    assert sim.leader_message(protocol.encode_command(0, np.zeros(7)), scn.config.leader) is not None
    assert dict(sim.rejected) == {"malformed": 1, "kind": 1}
    assert len(sim.leader.pending) == 1


def test_the_configs_own_limits_apply_by_default():
    sim = Simulation(load_scenario("hold", robots=1, sets=["leader.max_force=50"]).config)
    assert sim.leader_message(protocol.encode_leader(force=(60.0, 0.0, 0.0))) is not None
    assert sim.leader_message(protocol.encode_leader(force=(40.0, 0.0, 0.0))) is None
    looser = LeaderLimits(max_force=100.0)
    assert sim.leader_message(protocol.encode_leader(force=(60.0, 0.0, 0.0)), looser) is None
    assert dict(sim.rejected) == {"range": 1} and len(sim.leader.pending) == 2


def test_check_leader_limits_on_a_decoded_push():
    push = protocol.decode_leader(protocol.encode_leader(force=(3.0, 4.0, 0.0), ramp=0.01))
    check_leader_limits(push, LeaderLimits(max_force=5.0))  # at the limit: accepted
    with pytest.raises(wire.ProtocolError) as info:
        check_leader_limits(push, LeaderLimits(max_force=4.9))
    assert info.value.reason == "range" and "5.0 N" in str(info.value)
    with pytest.raises(wire.ProtocolError) as info:
        check_leader_limits(push, LeaderLimits(min_ramp=0.05))
    assert "ramp" in str(info.value)


def test_base_commands_are_limited_and_bad_ones_rejected():
    scn = load_scenario("carry", robots=2)
    sim = Simulation(scn.config)
    assert sim.command(0, protocol.encode_command(0, np.zeros(7), base=[5.0, 0.0, -9.0]))
    bad = protocol.encode_command(0, np.zeros(7), base=[float("nan"), 0, 0])
    assert not sim.command(1, bad) and sim.stats()["rejected_messages"] == {"nonfinite": 1}
    assert [s["robot"] for s in sim.stats()["stopped_robots"]] == [1]  # a non-finite command stops
    np.testing.assert_array_equal(sim.base_cmd, np.zeros((2, 3)))  # applied at the step
    sim.step()
    np.testing.assert_allclose(sim.base_cmd[0], [0.5, 0.0, -0.8])
    np.testing.assert_array_equal(sim.base_cmd[1], np.zeros(3))
    assert sim.stats()["base_clamps"] == 1


def test_commands_answer_the_current_tick_once():
    sim = Simulation(load_scenario("hold", robots=2).config)
    assert sim.command(0, protocol.encode_command(0, np.ones(7)))
    assert not sim.command(0, protocol.encode_command(0, np.ones(7)))  # a repeat
    assert not sim.command(1, protocol.encode_command(5, np.ones(7)))  # a future tick
    assert not sim.command(7, protocol.encode_command(0, np.ones(7)))  # no such robot
    assert (sim.duplicates, sim.late, dict(sim.rejected)) == (1, 0, {"future": 1, "range": 1})
    assert sim.status[0] == "ok" and sim.status[1] == "starting"
    sim.step()
    np.testing.assert_array_equal(sim.tau[0], np.ones(7))  # limited and applied at the step
    assert sim.tick == 1 and sim.missed == 1  # robot 1 never answered tick 0
    s = protocol.decode_sensors(sim.sensor_messages()[1])
    assert s.seq == 1 and s.t == pytest.approx(0.001) and s.grasp is True
