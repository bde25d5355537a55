"""The shared MuJoCo world: actuators, welds, wrist F/T at rest, sag, model agreement, noise."""

from __future__ import annotations

import functools

import mujoco
import numpy as np
import pytest

from agents.model import RobotModel
from launch.inprocess import run_inprocess
from physics_server.sensors import SensorModel, SensorNoise
from physics_server.simulation import build_world
from physics_server.world import panda_spec
from swarm.config import load_mass, load_scenario

PANDA_LIMITS = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
HAND_BODIES = ("panda_hand", "panda_leftfinger", "panda_rightfinger", "panda_hand_tcp")
G = 9.81


def world_for(n: int):
    return build_world(load_scenario("hold", robots=n))


@functools.cache
def held(n: int):
    """A 0.5 s in-process hold of n robots, no leader pushes, no sensor noise."""
    cfg = load_scenario("hold", robots=n, duration=0.5, sets=["sensors.noise=false"])
    cfg["leader"]["script"] = []
    sim, agents = run_inprocess(cfg)
    return cfg, sim, agents


def hand_mass(model: mujoco.MjModel, robot: int = 0) -> float:
    return float(sum(model.body_mass[model.body(f"r{robot}/{b}").id] for b in HAND_BODIES))


def full_inertia(m: mujoco.MjModel, d: mujoco.MjData) -> np.ndarray:
    M = np.zeros((m.nv, m.nv))
    if hasattr(d, "qM"):  # MuJoCo 3.x: mj_fullM(m, dst, M)
        mujoco.mj_fullM(m, M, d.qM)
    else:  # MuJoCo 4: mj_fullM(m, d, dst)
        mujoco.mj_fullM(m, d, M)
    return M


@pytest.mark.parametrize("n", [1, 2, 4, 16])
def test_world_builds_with_panda_actuators(n):
    w = world_for(n)
    m = w.model
    assert w.layout.n == n and len(w.robots) == n
    assert m.nu == 7 * n
    assert m.nv == 7 * n + 6  # seven arm joints each plus the load's free joint
    assert m.opt.timestep == 0.001
    for i, r in enumerate(w.robots):
        assert len(r.actuators) == 7
        for a in r.actuators:
            assert m.actuator(a).name.startswith(f"r{i}/")
        np.testing.assert_array_equal(m.actuator_ctrlrange[r.actuators],
                                      np.stack([-PANDA_LIMITS, PANDA_LIMITS], axis=1))
        np.testing.assert_array_equal(m.actuator_forcerange[r.actuators],
                                      np.stack([-PANDA_LIMITS, PANDA_LIMITS], axis=1))
        assert m.actuator_ctrllimited[r.actuators].all()
    assert len(set(w.act_ids.tolist())) == 7 * n


@pytest.mark.parametrize("n", [1, 2, 4, 16])
def test_welds_are_satisfied_at_reset(n):
    w = world_for(n)
    d = w.data
    assert d.nefc == 6 * n  # one 6-row weld per robot, nothing else (no contacts)
    assert (d.efc_type[:d.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY).all()
    assert np.abs(d.efc_pos[:d.nefc]).max() < 1e-9
    assert d.ncon == 0


@pytest.mark.parametrize("n", [1, 4])
def test_wrist_ft_reads_share_plus_hand(n):
    cfg, sim, _ = held(n)
    m_hand = hand_mass(sim.world.model)
    assert 0.5 < m_hand < 1.5
    for i in range(n):
        assert hand_mass(sim.world.model, i) == pytest.approx(m_hand)
    expected = (load_mass(cfg) / n + m_hand) * G
    for i in range(n):
        force = np.linalg.norm(sim.sensors.read(i)[21:24])
        assert force == pytest.approx(expected, rel=0.02), f"robot {i}"


@pytest.mark.parametrize("n", [1, 4, 16])
def test_load_sags_less_than_a_millimetre(n):
    cfg, sim, _ = held(n)
    stats = sim.stats()
    assert stats["ticks"] == 500 and stats["missed_commands"] == 0
    assert not stats["nonfinite_state"]
    positions = sim.recorder.arrays()["load_pose"][:, :3]
    assert len(positions) > 10
    sag = np.linalg.norm(positions - sim.world.layout.load_center, axis=1)
    assert sag.max() < 1e-3
    assert np.linalg.norm(sim.world.load_pose()[:3] - sim.world.layout.load_center) < 1e-3


def test_mujoco_and_pinocchio_dynamics_agree():
    m = panda_spec().compile()
    d = mujoco.MjData(m)
    assert m.nv == 7
    model = RobotModel(0.0)
    rng = np.random.default_rng(2024)
    lo, hi = m.jnt_range[:, 0], m.jnt_range[:, 1]
    for _ in range(3):
        q, dq = rng.uniform(lo, hi), rng.uniform(-1.5, 1.5, 7)
        d.qpos[:], d.qvel[:] = q, dq
        mujoco.mj_forward(m, d)
        model.update(q, dq)
        np.testing.assert_allclose(model.M, full_inertia(m, d), rtol=0, atol=1e-9)
        np.testing.assert_allclose(model.nle, d.qfrc_bias, rtol=0, atol=1e-9)
        assert np.abs(d.qfrc_bias).max() > 1.0  # gravity is in there: not a trivial match


def sensor_reads(world, seed: int, noise: SensorNoise = SensorNoise(), reads: int = 3):
    model = SensorModel(world, noise, seed)
    return np.array([[model.read(i).copy() for i in range(world.layout.n)] for _ in range(reads)])


def test_sensor_noise_is_seeded():
    w = world_for(2)
    a, b, c = sensor_reads(w, 7), sensor_reads(w, 7), sensor_reads(w, 8)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a[..., :27] - c[..., :27]).min() > 0.0
    assert not np.array_equal(a[:, 0], a[:, 1])  # each robot has its own stream
    assert not np.array_equal(a[0], a[1])        # fresh noise every read


def test_sensors_without_noise_read_the_truth():
    w = world_for(2)
    r = sensor_reads(w, 7, SensorNoise(enabled=False))
    np.testing.assert_array_equal(r[0], r[1])
    for i, idx in enumerate(w.robots):
        np.testing.assert_array_equal(r[0, i, 0:7], w.data.qpos[idx.qpos])
        np.testing.assert_array_equal(r[0, i, 21:24],
                                      w.data.sensordata[idx.force_adr:idx.force_adr + 3])
        np.testing.assert_allclose(np.linalg.norm(r[0, i, 27:30]), 1.0)
    noisy = sensor_reads(w, 7)
    dev = noisy[..., :27] - r[..., :27]
    assert np.abs(dev[..., 0:7]).max() < 1e-4           # q noise is 1e-5 rad
    assert np.abs(dev[..., 21:24]).max() > 0.01         # force noise and bias are 0.1 / 0.5 N
