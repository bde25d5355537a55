"""The shared MuJoCo world: actuators, welds, wrist F/T at rest, sag, model agreement."""

from __future__ import annotations

import functools
import re

import mujoco
import numpy as np
import pytest

from agents.model import RobotModel
from launch.run.inprocess import run_inprocess, trajectory
from launch.scenarios.scenario import load_scenario
from physics_server.arm_spec import panda_spec
from physics_server.build import build_world
from physics_server.world import BaseParams, World
from swarm.config import RobotConfig, WorldConfig

PANDA_LIMITS = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
HAND_BODIES = ("panda_hand", "panda_leftfinger", "panda_rightfinger", "panda_hand_tcp")
G = 9.81


def world_for(n: int, *sets: str):
    return build_world(load_scenario("hold", robots=n, sets=list(sets)).config)


@functools.cache
def held(n: int):
    """A 0.5 s in-process hold of n robots, no leader pushes, no sensor noise."""
    scn = load_scenario("hold", robots=n, duration=0.5, sets=["sensors.noise=false"]).without_script()
    sim, agents, _ = run_inprocess(scn)
    return scn, sim, agents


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
        np.testing.assert_array_equal(
            m.actuator_ctrlrange[r.actuators], np.stack([-PANDA_LIMITS, PANDA_LIMITS], axis=1)
        )
        np.testing.assert_array_equal(
            m.actuator_forcerange[r.actuators], np.stack([-PANDA_LIMITS, PANDA_LIMITS], axis=1)
        )
        assert m.actuator_ctrllimited[r.actuators].all()
    assert len(set(w.act_ids.tolist())) == 7 * n


@pytest.mark.parametrize("n", [1, 2, 4, 16])
def test_welds_are_satisfied_at_reset(n):
    w = world_for(n)
    d = w.data
    assert d.nefc == 6 * n  # one 6-row weld per robot, nothing else (no contacts)
    assert (d.efc_type[: d.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY).all()
    assert np.abs(d.efc_pos[: d.nefc]).max() < 1e-9
    assert d.ncon == 0


@pytest.mark.parametrize("n", [1, 4])
def test_wrist_ft_reads_share_plus_hand(n):
    scn, sim, _ = held(n)
    m_hand = hand_mass(sim.world.model)
    assert 0.5 < m_hand < 1.5
    for i in range(n):
        assert hand_mass(sim.world.model, i) == pytest.approx(m_hand)
    expected = (scn.config.load_mass / n + m_hand) * G
    rows = sim.sensors.read_all()
    for i in range(n):
        force = np.linalg.norm(rows[i, 21:24])
        assert force == pytest.approx(expected, rel=0.02), f"robot {i}"


@pytest.mark.parametrize("n", [1, 4, 16])
def test_load_sags_less_than_a_millimetre(n):
    scn, sim, _ = held(n)
    stats = sim.stats()
    assert stats["ticks"] == 500 and stats["missed_commands"] == 0
    assert not stats["nonfinite_state"]
    positions = trajectory(sim)["load_pose"][:, :3]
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
        # the model's nle also compensates the joints' viscous damping, MuJoCo's passive force
        np.testing.assert_allclose(model.nle, d.qfrc_bias - d.qfrc_passive, rtol=0, atol=1e-9)
        assert np.abs(d.qfrc_bias).max() > 1.0  # gravity is in there: not a trivial match


def test_world_takes_its_weld_parameters_from_the_world_config():
    w = world_for(2, "world.weld_solref=0.01,1.0", "world.weld_solimp=0.9,0.95,0.001,0.5,2.0")
    for eq in w.grasp_eqs:
        np.testing.assert_allclose(w.model.eq_solref[eq], [0.01, 1.0])
        np.testing.assert_allclose(w.model.eq_solimp[eq], [0.9, 0.95, 0.001, 0.5, 2.0])
    default = world_for(1)
    np.testing.assert_allclose(default.model.eq_solref[default.grasp_eqs[0]], WorldConfig().weld_solref)


def test_open_grasps_and_a_support():
    w = world_for(2, "world.grasp_close_s=0.5", "world.support=true")
    assert not w.grasped(0) and not w.grasped(1) and w.support_mocap >= 0
    z = w.data.mocap_pos[w.support_mocap, 2]
    w.lower_support(0.01)
    assert w.data.mocap_pos[w.support_mocap, 2] == pytest.approx(z - 0.01)
    w.close_grasps()
    assert w.grasped(0) and w.grasped(1)
    assert world_for(1).support_mocap == -1 and world_for(1).grasped(0)


def test_a_mobile_world_has_based_robots_of_the_configured_mass():
    fixed = world_for(1)
    sim_world = build_world(
        load_scenario("hold", robots=1, sets=["robot.mobile=true", "robot.base_mass=55"]).config
    )
    assert sim_world.mobile and not fixed.mobile
    m = sim_world.model
    assert m.nu == 7 + 3 and m.nv == 7 + 3 + 6  # x, y, yaw servos and joints per base
    assert m.body_mass[m.body("r0/base").id] == pytest.approx(55.0)
    assert len(sim_world.robots[0].base_act) == 3 and len(fixed.robots[0].base_act) == 0
    with pytest.raises(TypeError):
        BaseParams()  # type: ignore[call-arg]  # no default mass: it is robot.base_mass
    direct = World(fixed.layout, fixed.load_spec, WorldConfig(), RobotConfig(mobile=True, base_mass=12.0))
    assert direct.model.body_mass[direct.model.body("r0/base").id] == pytest.approx(12.0)


def test_a_post_stands_in_the_loads_way_and_reports_the_force_it_applies():
    """A post 5 cm ahead of the load's front face, the load slid into it with its grasps open:
    the contact force on the load points back (−X), and is zero before the contact and without
    a post."""
    w = world_for(2, "world.post_gap_m=0.05", "world.post_y_m=0.02", "world.grasp_close_s=1.0")
    m, d = w.model, w.data
    post = m.geom("post").id
    assert w.post_geom == post
    half = w.load_spec.half_size
    front = w.layout.load_center[0] + half[0]
    assert d.geom_xpos[post][0] - m.geom_size[post][0] == pytest.approx(front + 0.05)
    assert d.geom_xpos[post][1] == pytest.approx(w.layout.load_center[1] + 0.02)
    assert d.geom_xpos[post][2] + m.geom_size[post][2] > w.layout.load_center[2] + half[2]  # above the load
    np.testing.assert_array_equal(w.contact_force(), np.zeros(3))
    d.qvel[w.load_dof] = 0.5  # m/s along X: the front face reaches the post in 0.1 s
    forces = []
    for _ in range(200):
        mujoco.mj_step(m, d)
        forces.append(w.contact_force())
    forces = np.array(forces)
    touching = np.linalg.norm(forces, axis=1) > 1.0
    assert touching.any() and not touching[:50].any()
    hit = forces[touching]
    assert (hit[:, 0] < 0).all() and np.abs(hit[:, 0]).max() > 10 * np.abs(hit[:, 1]).max()
    assert d.qpos[w.load_qpos] < front + 0.05 - half[0] + 0.01  # stopped at the post


def test_a_world_without_a_post_has_no_contact_force():
    w = world_for(1)
    assert w.post_geom == -1
    np.testing.assert_array_equal(w.contact_force(), np.zeros(3))


@pytest.mark.parametrize("name", ["panda", "xarm7", "ur5", "kinova"])
def test_each_arm_builds_in_mujoco_with_the_dynamics_of_its_own_pinocchio_model(name):
    """The MuJoCo arm (`arm_spec`) and the agent-side Pinocchio model (`swarm.arms.model`) come
    from the same URDF and agree on M(q) and C(q, q̇)q̇ + g(q) to 1e-9; the motors are limited to
    the URDF's efforts and the wrist sensor sits on the body beyond the flange."""
    import pinocchio as pin

    from physics_server.arm_spec import arm_spec
    from swarm import arms

    arm, pm = arms.arm(name), arms.model(name)
    m = arm_spec(name).compile()
    d, pd = mujoco.MjData(m), pm.createData()
    assert m.nv == arm.n and m.nu == arm.n
    np.testing.assert_array_equal(m.actuator_ctrlrange[:, 1], arm.torque_limits)
    site_body = m.site_bodyid[m.site("ft").id]
    assert m.body(site_body).name == arm.spec.sensor
    assert m.body(m.body_parentid[site_body]).name == arm.spec.flange
    rng = np.random.default_rng(7)
    lo, hi = np.maximum(arm.lower, -np.pi), np.minimum(arm.upper, np.pi)
    for _ in range(3):
        q, dq = rng.uniform(lo, hi), rng.uniform(-1.0, 1.0, arm.n)
        d.qpos[:], d.qvel[:] = q, dq
        mujoco.mj_forward(m, d)
        M = pin.crba(pm, pd, q)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_allclose(M, full_inertia(m, d), rtol=0, atol=1e-9)
        np.testing.assert_allclose(pin.nonLinearEffects(pm, pd, q, dq), d.qfrc_bias, rtol=0, atol=1e-9)
        assert np.abs(d.qfrc_bias).max() > 1.0


def test_an_arm_whose_meshes_mujoco_cannot_read_loses_only_their_drawing():
    from physics_server.arm_spec import _decodable
    from swarm import arms

    text, dropped = _decodable(arms.urdf_text("kinova", arms.ARMS["kinova"]))
    assert dropped and all(f.endswith(".dae") for f in dropped)
    assert re.search(r"<collision>(?:(?!</collision>).)*\.dae", text, flags=re.S) is None  # visuals kept
    assert _decodable(arms.urdf_text("panda", arms.ARMS["panda"]))[1] == []


@pytest.mark.parametrize("name", ["panda", "xarm7", "ur5", "kinova"])
def test_the_agents_model_of_each_arm_is_the_worlds(name):
    """An agent's own model of its arm (`RobotModel(arm=...)`) has the MuJoCo arm's dynamics, and
    the inertia it believes its wrist sensor carries is what MuJoCo hangs beyond the sensor's
    site: the same mass and centre of mass."""
    from physics_server.arm_spec import arm_spec

    m = arm_spec(name).compile()
    d = mujoco.MjData(m)
    model = RobotModel(0.0, arm=name)
    q = np.clip(np.zeros(m.nq), m.jnt_range[:, 0], m.jnt_range[:, 1]) + 0.3
    d.qpos[:], d.qvel[:] = q, 0.5
    mujoco.mj_forward(m, d)
    model.update(q, d.qvel.copy())
    np.testing.assert_allclose(model.M, full_inertia(m, d), rtol=0, atol=1e-9)
    # C q̇ + g, and the compensation of the URDF's viscous joint damping (MuJoCo's passive force)
    np.testing.assert_allclose(model.nle, d.qfrc_bias - d.qfrc_passive, rtol=0, atol=1e-9)
    sensor = m.site_bodyid[m.site("ft").id]
    assert model.hand_inertia.mass == pytest.approx(m.body_subtreemass[sensor], abs=1e-12)
    if m.body_subtreemass[sensor] > 0:  # its CoM, seen from the sensor's body, in that body's frame
        R = d.xmat[sensor].reshape(3, 3)
        com = R.T @ (d.subtree_com[sensor] - d.xpos[sensor])
        np.testing.assert_allclose(model.hand_inertia.lever, com, atol=1e-9)
