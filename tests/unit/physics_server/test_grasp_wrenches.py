"""Ground-truth grasp wrenches from MuJoCo's constraint solution (physics_server/grasp_wrenches.py),
on a real world held still, and their internal/manipulating split."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from launch.scenarios.scenario import load_scenario
from physics_server.build import build_world
from physics_server.grasp_wrenches import grasp_points, grasp_wrenches, qfrc_to_wrench, weld_load_qfrc
from swarm.internal_wrench import characteristic_length, decompose, summary

_WORLDS: dict[tuple, object] = {}


def _world(n: int, com: str = "0,0,0"):
    """A world built like the server's, from the `hold` scenario (cached; reset on every use)."""
    if (n, com) not in _WORLDS:
        _WORLDS[n, com] = build_world(load_scenario("hold", robots=n, sets=[f"load.com={com}"]).config)
    w = _WORLDS[n, com]
    w.reset()
    w.model.opt.jacobian = mujoco.mjtJacobian.mjJAC_AUTO
    w.data.eq_active[w.grasp_eqs] = 1
    return w


def _hold(world, steps: int, extra: np.ndarray | None = None) -> list[tuple]:
    """Hold the load still: gravity compensation, each robot pushing its G⁺ share of the load's
    weight (plus `extra`, N×6 wrenches on the load), and a light joint PD. Returns the last
    samples of (grasp wrenches, grasp points, CoM)."""
    m, d = world.model, world.data
    n = world.layout.n
    q0 = [d.qpos[r.qpos].copy() for r in world.robots]
    weight = world.load_spec.mass * -m.opt.gravity[2]
    L = characteristic_length(world.load_spec.half_size)
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    p, c = grasp_points(world), world.load_com()
    # G⁺ [m·g·ẑ, 0]: project a wrench that one robot alone would need
    w0 = np.zeros((n, 6))
    w0[0, 2] = weight
    w0[0, 3:] = -np.cross(p[0] - c, w0[0, :3])
    share = decompose(w0, p, c, L)["manipulating"][0]
    if extra is not None:
        share = share + extra
    samples = []
    for k in range(steps):
        for i, r in enumerate(world.robots):
            mujoco.mj_jac(m, d, jacp, jacr, d.xpos[r.tcp_body], r.tcp_body)
            tau = (
                d.qfrc_bias[r.dof]
                + jacp[:, r.dof].T @ share[i, :3]
                + jacr[:, r.dof].T @ share[i, 3:]
                + 50.0 * (q0[i] - d.qpos[r.qpos])
                - 5.0 * d.qvel[r.dof]
            )
            d.ctrl[r.actuators] = tau
        mujoco.mj_step(m, d)
        if k >= steps - 20:
            samples.append((grasp_wrenches(world), grasp_points(world), world.load_com()))
    return samples


@pytest.mark.parametrize("n, com", [(2, "0,0,0"), (4, "0,0,0"), (4, "0.08,-0.05,0.01")])
def test_held_load_welds_carry_its_weight_and_match_qfrc_constraint(n, com):
    world = _world(n, com)
    m, d = world.model, world.data
    samples = _hold(world, 800)
    assert d.ncon == 0  # nothing but the welds touches the load
    a = world.load_dof
    q = weld_load_qfrc(world)
    assert np.abs(q.sum(0) - d.qfrc_constraint[a : a + 6]).max() < 1e-9
    weight = world.load_spec.mass * -m.opt.gravity[2]
    W, p, c = samples[-1]
    assert np.allclose(W[:, :3].sum(0), [0, 0, weight], atol=1e-4 * weight)
    net_moment = (W[:, 3:] + np.cross(p - c, W[:, :3])).sum(0)
    assert np.abs(net_moment).max() < 1e-6 * weight
    assert np.abs(np.linalg.norm(world.load_twist())) < 1e-4  # it is really held still
    # the weld's translation rows act at the grasp point: it is where their moment vanishes
    rows = np.flatnonzero(
        (d.efc_type[: d.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY)
        & (d.efc_id[: d.nefc] == world.grasp_eqs[0])
    )
    J = d.efc_J[: d.nefc * m.nv].reshape(d.nefc, m.nv)
    trans = J[rows[:3], a : a + 6].T @ d.efc_force[rows[:3]]
    assert np.abs(qfrc_to_wrench(world, trans, p[:1])[0, 3:]).max() < 1e-9
    # every robot pushes exactly its G⁺ share, so nothing is internal
    out = decompose(
        np.stack([s[0] for s in samples]),
        np.stack([s[1] for s in samples]),
        np.stack([s[2] for s in samples]),
        characteristic_length(world.load_spec.half_size),
    )
    assert np.abs(out["manipulating"][-1] - W).max() < 1e-4 * weight
    s = summary(out)
    L = characteristic_length(world.load_spec.half_size)
    assert s["internal_force_max_n"] < 1e-4 * weight and s["internal_moment_max_nm"] < 1e-4 * weight * L


def test_commanded_squeeze_and_twist_are_measured_as_internal():
    world = _world(2)
    p = grasp_points(world)
    u = (p[0] - p[1]) / np.linalg.norm(p[0] - p[1])
    extra = np.zeros((2, 6))
    extra[0, :3], extra[1, :3] = -15.0 * u, 15.0 * u  # squeeze
    extra[0, 3:], extra[1, 3:] = 1.5 * u, -1.5 * u  # twist about the grasp line
    samples = _hold(world, 400, extra)
    W, p, c = (np.stack(x) for x in zip(*samples))
    out = decompose(W, p, c, characteristic_length(world.load_spec.half_size))
    assert np.allclose(out["internal"][-1], extra, atol=0.01)
    weight = world.load_spec.mass * -world.model.opt.gravity[2]
    assert np.allclose(out["net"][-1], [0, 0, weight, 0, 0, 0], atol=1e-3)
    assert summary(out)["internal_force_rms_n"] == pytest.approx(15.0, abs=0.01)
    assert summary(out)["internal_moment_rms_nm"] == pytest.approx(1.5, abs=0.01)


def test_sparse_and_dense_jacobians_agree_and_open_welds_are_zero():
    world = _world(4)
    m, d = world.model, world.data
    _hold(world, 50)
    mujoco.mj_forward(m, d)
    dense = grasp_wrenches(world)
    m.opt.jacobian = mujoco.mjtJacobian.mjJAC_SPARSE
    mujoco.mj_forward(m, d)
    assert mujoco.mj_isSparse(m)
    sparse = grasp_wrenches(world)
    assert np.abs(sparse - dense).max() < 1e-9 * np.abs(dense).max()
    a = world.load_dof
    assert np.abs(weld_load_qfrc(world).sum(0) - d.qfrc_constraint[a : a + 6]).max() < 1e-9
    d.eq_active[world.grasp_eqs[1]] = 0
    mujoco.mj_forward(m, d)
    opened = grasp_wrenches(world)
    assert np.all(opened[1] == 0) and np.abs(opened[[0, 2, 3]]).max() > 1.0
    m.opt.jacobian = mujoco.mjtJacobian.mjJAC_AUTO


def test_free_joint_moment_convention():
    """A known wrench applied with mj_applyFT at a point of the (tilted) load comes back exactly."""
    world = _world(2)
    m, d = world.model, world.data
    quat = np.array([0.9, 0.1, -0.2, 0.3])
    d.qpos[world.load_qpos + 3 : world.load_qpos + 7] = quat / np.linalg.norm(quat)
    mujoco.mj_forward(m, d)  # mj_applyFT needs the com-based quantities too
    rng = np.random.default_rng(4)
    F, T = rng.normal(size=3), rng.normal(size=3)
    point = d.xpos[world.load_body] + rng.normal(size=3) * 0.3
    qfrc = np.zeros(m.nv)
    mujoco.mj_applyFT(m, d, F, T, point, world.load_body, qfrc)
    a = world.load_dof
    assert np.allclose(qfrc_to_wrench(world, qfrc[a : a + 6], point[None])[0], np.r_[F, T], atol=1e-12)
