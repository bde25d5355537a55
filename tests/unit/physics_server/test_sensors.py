"""Each robot's local sensor readings: seeded noise and bias, the truth without noise, odometry."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from launch.scenarios.scenario import load_scenario
from physics_server.build import build_world
from physics_server.sensors import Readings, SensorModel
from physics_server.simulation import Simulation
from swarm import protocol
from swarm.config import SensorNoise


def world_for(n: int):
    return build_world(load_scenario("hold", robots=n).config)


def flat(r: Readings) -> np.ndarray:
    """One robot's readings as a row: q, dq, tau (0:21), ft (21:27), gravity (27:30), base (30:36),
    heading (36)."""
    return np.concatenate([r.q, r.dq, r.tau, r.ft, r.gravity, r.base, [r.heading]])


NOISE = SensorNoise()


def sensor_reads(world, seed: int, noise: SensorNoise = NOISE, reads: int = 3):
    """`reads` reads of the whole team: (reads, n, 37), each row as `flat` lays it out."""
    model = SensorModel(world, noise, seed)
    out = []
    for _ in range(reads):
        model.read_all()
        out.append([flat(model.readings(i)) for i in range(world.layout.n)])
    return np.array(out)


def test_sensor_noise_is_seeded():
    w = world_for(2)
    a, b, c = sensor_reads(w, 7), sensor_reads(w, 7), sensor_reads(w, 8)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a[..., :27] - c[..., :27]).min() > 0.0
    assert not np.array_equal(a[:, 0], a[:, 1])  # each robot has its own stream
    assert not np.array_equal(a[0], a[1])  # fresh noise every read


def test_sensors_without_noise_read_the_truth():
    w = world_for(2)
    r = sensor_reads(w, 7, SensorNoise(enabled=False))
    np.testing.assert_array_equal(r[0], r[1])
    for i, idx in enumerate(w.robots):
        np.testing.assert_array_equal(r[0, i, 0:7], w.data.qpos[idx.qpos])
        np.testing.assert_array_equal(r[0, i, 21:24], w.data.sensordata[idx.force_adr : idx.force_adr + 3])
        np.testing.assert_allclose(np.linalg.norm(r[0, i, 27:30]), 1.0)
    noisy = sensor_reads(w, 7)
    dev = noisy[..., :27] - r[..., :27]
    assert np.abs(dev[..., 0:7]).max() < 1e-4  # q noise is 1e-5 rad
    assert np.abs(dev[..., 21:24]).max() > 0.01  # force noise and bias are 0.1 / 0.5 N


def test_readings_are_named_views():
    w = world_for(1)
    model = SensorModel(w, SensorNoise(enabled=False), 0)
    rows = model.read_all()
    r = model.readings(0)
    assert isinstance(r, Readings)
    np.testing.assert_array_equal(flat(r), rows[0, :37])  # views into the team's array
    assert [len(getattr(r, f)) for f in ("q", "dq", "tau", "ft", "gravity", "base")] == [7, 7, 7, 6, 3, 6]
    assert isinstance(r.heading, float) and r.heading == 0.0  # a fixed base facing world x
    np.testing.assert_allclose(r.gravity, [0.0, 0.0, -1.0], atol=1e-12)
    np.testing.assert_array_equal(r.base, np.zeros(6))


def test_odometry_and_heading_follow_the_base():
    # grasps open, arms held up by their own gravity torque: the bases move freely
    scn = load_scenario("carry", robots=2, sets=["sensors.noise=false", "world.grasp_close_s=100"])
    sim = Simulation(scn.config)
    w = sim.world
    cmd = np.array([[0.2, 0.1, 0.3], [0.0, 0.0, 0.0]])
    dofs = np.concatenate([r.dof for r in w.robots])
    for _ in range(500):
        w.data.ctrl[w.act_ids] = w.data.qfrc_bias[dofs]
        w.drive_bases(cmd)
        mujoco.mj_step(w.model, w.data)
    s = protocol.decode_sensors(sim.sensor_messages()[0])
    np.testing.assert_allclose(s.base[3:], cmd[0], atol=0.01)  # servoed velocity, own frame
    start, now = sim.sensors.start[0], w.base_poses()[0]
    assert abs(s.heading - now[2]) < 1e-9 and abs(s.base[2] - (now[2] - start[2])) < 1e-9
    c, sn = math.cos(start[2]), math.sin(start[2])
    d = now[:2] - start[:2]
    np.testing.assert_allclose(s.base[:2], [c * d[0] + sn * d[1], -sn * d[0] + c * d[1]], atol=1e-9)


def test_one_read_draws_the_whole_teams_noise_once_and_keeps_each_robots_bias():
    """The team is read in one pass with one noise draw; robot i's bias depends only on the
    seed and i, not on the team's size."""
    w2, w4 = world_for(2), world_for(4)
    a, b = SensorModel(w2, NOISE, 3), SensorModel(w4, NOISE, 3)
    np.testing.assert_array_equal(a.bias, b.bias[:2])
    assert np.abs(a.bias).min() > 0.0
    truth = sensor_reads(w4, 3, SensorNoise(enabled=False), reads=1)[0]
    noisy = sensor_reads(w4, 3, NOISE, reads=200)
    dev = noisy[..., 14:27] - truth[..., 14:27]
    # the mean deviation of the torques and wrist F/T is the bias (white noise averages out)
    np.testing.assert_allclose(dev.mean(axis=0), b.bias, atol=4 * NOISE.force / np.sqrt(200))
    # the q noise has the configured standard deviation
    assert np.std(noisy[..., 0:7] - truth[..., 0:7]) == pytest.approx(NOISE.q, rel=0.1)


def test_a_message_from_a_row_is_the_message_from_its_arrays():
    scn = load_scenario("carry", robots=3)
    sim = Simulation(scn.config, 5)
    messages = sim.sensor_messages()
    for i, payload in enumerate(messages):
        r = sim.sensors.readings(i)
        expected = protocol.encode_sensors(
            0, sim.time, r.q, r.dq, r.tau, r.ft, r.gravity, grasp=sim.world.grasped(i), base=r.base,
            heading=r.heading,
        )  # fmt: skip
        assert payload == expected
