"""The decoupled controller: the decomposition behind it (docs/control-law.md), at several configurations
and for every context the scenarios use; its gains and presets; and how it switches."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents import law_kernel as lk
from agents.baselines import AmplifyController, FreeController, HoldController
from agents.context_blend import ContextBlend, Phase
from agents.controller import DecoupledController, make_law
from agents.law_interface import Observation
from agents.law_kernel import decoupled_law, null_basis
from agents.model import RobotModel
from agents.nullspace import NullBasis, choose_split
from launch.scenarios.scenario import load_scenario
from swarm.config import agent_config
from swarm.config_agent import AgentConfig, DecoupledGains, SwitchConfig, parse_context
from swarm.robot_description import NEUTRAL_Q

CONTEXTS = ["110001", "000110", "111001", "010110", "101010", "000000", "111110"]
DT = 0.001


def context(text: str) -> np.ndarray:
    return np.array(parse_context(text))


def configurations(n=4, seed=0):
    rng = np.random.default_rng(seed)
    model = RobotModel(share_mass=1.0)
    lo, hi = model.model.lowerPositionLimit, model.model.upperPositionLimit
    qs = [NEUTRAL_Q, np.array([0.0, 0.1, 0.0, -1.2, 0.0, 2.871, np.pi / 4])]
    qs += [rng.uniform(lo + 0.3, hi - 0.3) for _ in range(n - 2)]
    for q in qs:
        model.update(q, rng.normal(0, 0.3, 7))
        yield model


@pytest.mark.parametrize("context_text", CONTEXTS)
def test_null_basis_properties(context_text):
    task = np.flatnonzero(context(context_text))
    for model in configurations():
        J, M = model.base_J_tcp, model.M
        Jt = J[task]
        b = NullBasis.for_task(Jt)
        b.update(Jt, M)
        k = len(task)
        assert b.Z.shape == (7, 7 - k)
        np.testing.assert_allclose(Jt @ b.Z, 0, atol=1e-10)  # J_t Z = 0
        np.testing.assert_allclose(b.Zpinv @ b.Z, np.eye(7 - k), atol=1e-10)  # Z# Z = I
        np.testing.assert_allclose(b.Lambda, b.Z.T @ M @ b.Z, atol=1e-10)
        # the torque built from (F_x, F_nu) reproduces them
        rng = np.random.default_rng(k)
        F_x, F_nu = rng.normal(size=k), rng.normal(size=7 - k)
        tau = Jt.T @ F_x + b.Zpinv.T @ F_nu
        if k:
            Lam = np.linalg.inv(Jt @ model.Minv @ Jt.T)
            np.testing.assert_allclose(Lam @ Jt @ model.Minv @ tau, F_x, atol=1e-9)  # J_t#ᵀ τ
        np.testing.assert_allclose(b.Z.T @ tau, F_nu, atol=1e-9)  # Zᵀ τ
        # a null force never accelerates the task coordinates
        if k:
            np.testing.assert_allclose(Jt @ model.Minv @ (b.Zpinv.T @ F_nu), 0, atol=1e-9)


@pytest.mark.parametrize("context_text", [c for c in CONTEXTS if 0 < c.count("1") < 6])
def test_leak_cancellation_leaves_no_task_acceleration(context_text):
    """A pure null-dimension wrench w at the TCP, plus the law's torque with every other term
    off (the kernel, agents/law_kernel.py::decoupled_law: only −J_tᵀ Λ_x J_t M⁻¹ Jᵀ P_n w
    remains), gives no task acceleration; without the cancellation it does (the leak is real)."""
    d = context(context_text)
    task = np.flatnonzero(d)
    S = np.eye(6)[task]
    w = np.random.default_rng(1).normal(size=6) * (d == 0)
    assert np.count_nonzero(w) == 6 - len(task)
    z3, z7 = np.zeros(3), np.zeros(7)
    for model in configurations():
        J, M, Minv = model.base_J_tcp, np.ascontiguousarray(model.M), model.Minv
        Jt = J[task]
        perm = NullBasis.for_task(Jt).perm
        _, _, Zpinv = null_basis(Jt.copy(), M, perm, len(task))
        scalars = np.zeros(8)  # every entry the kernel reads (agents/law_kernel.py)
        scalars[lk.DT] = DT  # every gain zero: no assist, damping, null stiffness or posture
        r = 7 - len(task)
        tau = np.zeros(7)
        decoupled_law(
            J, M, 0 * J, z7, w, z3, z7, z7, z7, z3, z3, z3, S, np.eye(6) - S.T @ S, np.zeros((6, 6)),
            perm, NullBasis.for_task(J).perm, Zpinv, np.zeros((7, 6)), np.zeros((3, 7)), scalars, False,
            np.zeros((5, 6)), np.zeros((2, 6)), -1, tau, np.zeros((7, r)), np.zeros((r, r)), np.zeros((r, 7)),
        )  # fmt: skip
        raw = Jt @ Minv @ (J.T @ w)
        cancelled = Jt @ Minv @ (J.T @ w + tau)
        assert np.linalg.norm(raw) > 1e-3
        np.testing.assert_allclose(cancelled, 0, atol=1e-9)


def test_split_is_well_conditioned():
    for model in configurations():
        for context_text in CONTEXTS[:-2]:
            task = np.flatnonzero(context(context_text))
            Jt = model.base_J_tcp[task]
            cols = choose_split(Jt)
            best = np.linalg.svd(Jt[:, cols], compute_uv=False)[-1]
            assert best >= np.linalg.svd(Jt[:, : len(task)], compute_uv=False)[-1] - 1e-12


# --- gains, presets and the laws -------------------------------------------------------------------


def test_paper_preset_is_kept():
    cfg = agent_config({"preset": "paper"})
    law = DecoupledController(cfg.law_gains, cfg.switch, 1.0, DT)
    assert law.Dx.tolist() == [5.0] * 6 and law.gamma == 2.5
    assert law.joint_null and law.Kv.tolist() == [240.0] + [120.0] * 6
    via_make_law = make_law(cfg, 1.0, DT)
    assert via_make_law.Dx.tolist() == [5.0] * 6 and via_make_law.joint_null
    assert load_scenario("fig2", sets=["agent.preset=paper"]).config.agent.preset == "paper"


def test_gains_reach_the_law():
    g = DecoupledGains(dx_pos=120.0, dx_rot=6.0, ke_pos=500.0, gamma=3.0, m_max=4.0)
    law = DecoupledController(g, SwitchConfig(switch_blend_s=0.08), 1.5, DT)
    assert law.Dx.tolist() == [120.0] * 3 + [6.0] * 3
    assert law.gamma_Ke.tolist() == [1500.0] * 3 + [3.0 * g.ke_rot] * 3
    assert law.dm_lin.tolist() == [2.5] * 3 + [0.0] * 3  # m_max − share_mass
    law.set_share_mass(3.0)
    assert law.dm_lin.tolist() == [1.0] * 3 + [0.0] * 3
    law.set_share_mass(5.0)
    assert law.dm_lin.tolist() == [0.0] * 6
    assert isinstance(law.blend, ContextBlend) and law.blend.blend_s == 0.08 and law.blend.dt == DT
    assert law.switch.t_th == SwitchConfig().t_th


@pytest.mark.parametrize(
    "controller,cls",
    [
        ("decoupled", DecoupledController),
        ("hold", HoldController),
        ("free", FreeController),
        ("amplify", AmplifyController),
    ],
)
def test_make_law_picks_the_configured_law(controller, cls):
    assert isinstance(make_law(AgentConfig(controller=controller), 1.0, DT), cls)


# --- switching through the law ---------------------------------------------------------------------


def held_model() -> tuple[RobotModel, np.ndarray]:
    model = RobotModel()
    q = np.array(NEUTRAL_Q, dtype=float)
    model.update(q, np.zeros(7))
    return model, q


def test_the_switch_watches_heading_axes_on_a_fixed_base_facing_sideways():
    """A robot facing +y (heading 90°) with d0 = 110001, d1 = 011100 in heading axes: a held
    torque about heading x (base −y) switches it to d1, which follows heading roll; a torque
    about base x (heading pitch, followed by no context) does not."""
    model, q = held_model()
    switch = SwitchConfig(contexts=("110001", "011100"))

    def hold(wrench):
        law = DecoupledController(DecoupledGains(), switch, 0.0, DT)
        obs = Observation(t=0.0, q=q, dq=np.zeros(7), ddq=np.zeros(7), wrench=wrench, heading=math.pi / 2)
        law.start(model, obs)
        for k in range(2500):
            law.torque(model, obs._replace(t=k * DT))
        return law.switches

    heading_roll = np.array([0, 0, 0, 0.0, -1.0, 0])  # base −y is heading +x at 90°
    base_roll = np.array([0, 0, 0, 1.0, 0.0, 0])  # base x is heading +y: pitch, still null
    (sw,) = hold(heading_roll)
    assert sw.dimension == "roll" and (sw.source, sw.target) == (0, 1)
    assert hold(base_roll) == []


def test_a_switch_blends_the_law_out_and_the_new_context_in():
    """Through a switch the law's weight goes 1 → 0 (compensation and damping only) → 1, and
    the new context (its S and null origin) is set once, at the end of the blend time."""
    model, q = held_model()
    switch = SwitchConfig(contexts=("110001", "000110"), switch_filter_hz=0.0, t_th=0.5)
    law = DecoupledController(DecoupledGains(), switch, 0.0, DT)
    wrench = np.array([0, 0, 0, 1.0, 0, 0])  # roll: null in d0, task in d1
    obs = Observation(0.0, q, np.zeros(7), np.zeros(7), wrench, 0.0)
    law.start(model, obs)
    assert law.S.shape == (3, 6)
    rows, trace = [], []
    for k in range(700):
        tau = law.torque(model, obs._replace(t=k * DT))
        trace.append((k * DT, law.blend.weight, law.blend.phase, law.S.shape[0]))
        rows.append(tau)
    (sw,) = law.switches
    assert 0.5 - 1.5 * DT <= sw.t <= 0.5 + 1.5 * DT and (sw.source, sw.target) == (0, 1)
    weights = np.array([w for _, w, _, _ in trace])
    t = np.array([t for t, *_ in trace])
    blend = switch.switch_blend_s
    assert np.all(weights[t < sw.t] == 1.0)
    hold = (t > sw.t + 0.2 * blend + 1e-9) & (t < sw.t + blend - 1e-9)
    assert hold.any() and np.all(weights[hold] == 0.0)
    assert all(p is Phase.HOLD for (_, _, p, _), h in zip(trace, hold) if h)
    assert weights[-1] == 1.0 and law.blend.phase is Phase.STEADY and law.blend.t0 is None
    sizes = [n for *_, n in trace]
    changed = [k for k in range(1, len(sizes)) if sizes[k] != sizes[k - 1]]
    assert len(changed) == 1 and sizes[-1] == 2  # d1 = 000110 has two task rows
    assert t[changed[0]] == pytest.approx(sw.t + blend, abs=1.5 * DT)
    np.testing.assert_array_equal(law.d, [0, 0, 0, 1, 1, 0])
    # with the law off the torque is the compensation (the arm is at rest: no damping term)
    k_hold = int(np.flatnonzero(hold)[0])
    np.testing.assert_allclose(rows[k_hold], model.nle, atol=1e-9)


# --- a non-redundant arm, and near a singularity (issue 16) -----------------------------------


def ur5_at_grasp(wrist2: float | None = None) -> tuple[RobotModel, np.ndarray]:
    from physics_server.build import build_world
    from swarm.config import RobotConfig, SwarmConfig, TeamConfig

    w = build_world(SwarmConfig(robot=RobotConfig(model="ur5"), robots=TeamConfig(count=1)))
    q = w.layout.placements[0].q_grasp.copy()
    if wrist2 is not None:
        q[4] = wrist2  # wrist 2 at 0: wrist 1 and 3 aligned, J loses a rank
    return RobotModel(0.0, arm="ur5"), q


def test_a_six_joint_arm_has_no_self_motion_and_a_null_space_of_six_minus_k():
    model, q = ur5_at_grasp()
    model.update(q, np.full(6, 0.1))
    J, M = model.base_J_tcp, np.ascontiguousarray(model.M)
    assert not lk.self_motion(J, M, np.arange(6), np.zeros(6), q, np.full(6, 0.1), 10.0, 4.0).any()
    for text in CONTEXTS:
        task = np.flatnonzero(context(text))
        Jt = J[task]
        b = NullBasis.for_task(Jt)
        b.update(Jt, M)
        assert b.Z.shape == (6, 6 - len(task))
        np.testing.assert_allclose(Jt @ b.Z, 0, atol=1e-10)


def test_a_six_joint_arm_at_rest_with_no_wrench_is_only_compensated():
    model, q = ur5_at_grasp()
    model.update(q, np.zeros(6))
    law = DecoupledController(DecoupledGains(), SwitchConfig(contexts=("110001",)), 0.0, DT, 6)
    obs = Observation(0.0, q, np.zeros(6), np.zeros(6), np.zeros(6), 0.0)
    law.start(model, obs)
    np.testing.assert_allclose(law.torque(model, obs), model.nle, atol=1e-9)


def test_min_eigenvalue_is_numpys():
    rng = np.random.default_rng(3)
    for k in range(1, 7):
        A = rng.normal(size=(k, k))
        A = A @ A.T + 1e-3 * np.eye(k)
        assert lk.min_eigenvalue(A) == pytest.approx(np.linalg.eigvalsh(A)[0], rel=1e-9, abs=1e-12)


def test_the_task_damping_starts_below_its_threshold_and_reaches_its_most_at_a_singularity():
    assert lk.task_damping(np.eye(3) * 0.02, 0.01, 0.01) == 0.0
    assert lk.task_damping(np.eye(3) * 0.0, 0.01, 0.01) == pytest.approx(0.01)
    mid = lk.task_damping(np.diag([1.0, 1.0, 0.005]), 0.01, 0.01)
    assert mid == pytest.approx(0.01 * (1 - 0.25))
    assert lk.task_damping(np.eye(3) * 1e-6, 0.0, 0.01) == 0.0  # off


@pytest.mark.parametrize("damped", [False, True])
def test_near_a_wrist_singularity_the_damped_task_inverse_keeps_the_torque_bounded(damped):
    """The UR5 with its wrist 2 at 3·10⁻⁴ rad (Λ_x⁻¹'s smallest eigenvalue ≈ 3·10⁻⁹ 1/kg), a full
    six-dimensional task: undamped, Λ_x J̇q̇ asks for over a kilonewton-metre; damped, what it
    asks away from the singularity."""
    below = DecoupledGains().singular_below if damped else 0.0
    gains = DecoupledGains(singular_below=below)
    rng = np.random.default_rng(0)
    worst = {}
    for wrist in (0.3, 3e-4):
        model, q = ur5_at_grasp(wrist)
        peak = 0.0
        for dq in rng.normal(size=(20, 6)) * 0.3:
            model.update(q, dq)
            law = DecoupledController(gains, SwitchConfig(contexts=("111111",)), 0.0, DT, 6)
            obs = Observation(0.0, q, dq, np.zeros(6), np.array([2.0, 1.0, 0, 0, 0, 0.1]), 0.0)
            law.start(model, obs)
            peak = max(peak, float(np.abs(law.torque(model, obs) - model.nle).max()))
        worst[wrist] = peak
    if damped:
        assert worst[3e-4] < 1.5 * worst[0.3]
    else:
        assert worst[3e-4] > 10 * worst[0.3]
