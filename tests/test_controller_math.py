"""The decomposition behind the decoupled controller (NOTES §2), at several configurations and
for every context the scenarios use."""

from __future__ import annotations

import numpy as np
import pytest

from agents.controller import DecoupledController, task_acceleration
from agents.context_switch import parse_context
from agents.model import RobotModel
from agents.nullspace import NullBasis, choose_split
from swarm.config import DEFAULTS, load_scenario
from swarm.robot_description import NEUTRAL_Q

CONTEXTS = ["110001", "000110", "111001", "010110", "101010", "000000", "111110"]


def configurations(n=4, seed=0):
    rng = np.random.default_rng(seed)
    model = RobotModel(share_mass=1.0)
    lo, hi = model.model.lowerPositionLimit, model.model.upperPositionLimit
    qs = [NEUTRAL_Q, np.array([0.0, 0.1, 0.0, -1.2, 0.0, 2.871, np.pi / 4])]
    qs += [rng.uniform(lo + 0.3, hi - 0.3) for _ in range(n - 2)]
    for q in qs:
        model.update(q, rng.normal(0, 0.3, 7))
        yield model


@pytest.mark.parametrize("context", CONTEXTS)
def test_null_basis_properties(context):
    task = np.flatnonzero(parse_context(context))
    for model in configurations():
        J, M = model.base_J_tcp, model.M
        Jt = J[task]
        b = NullBasis.for_task(Jt)
        b.update(Jt, M)
        k = len(task)
        assert b.Z.shape == (7, 7 - k)
        np.testing.assert_allclose(Jt @ b.Z, 0, atol=1e-10)                    # J_t Z = 0
        np.testing.assert_allclose(b.Zpinv @ b.Z, np.eye(7 - k), atol=1e-10)   # Z# Z = I
        np.testing.assert_allclose(b.Lambda, b.Z.T @ M @ b.Z, atol=1e-10)
        # the torque built from (F_x, F_nu) reproduces them
        rng = np.random.default_rng(k)
        F_x, F_nu = rng.normal(size=k), rng.normal(size=7 - k)
        tau = Jt.T @ F_x + b.Zpinv.T @ F_nu
        if k:
            Lam = np.linalg.inv(Jt @ model.Minv @ Jt.T)
            np.testing.assert_allclose(Lam @ Jt @ model.Minv @ tau, F_x, atol=1e-9)  # J_t#ᵀ τ
        np.testing.assert_allclose(b.Z.T @ tau, F_nu, atol=1e-9)                       # Zᵀ τ
        # a null force never accelerates the task coordinates
        if k:
            np.testing.assert_allclose(Jt @ model.Minv @ (b.Zpinv.T @ F_nu), 0, atol=1e-9)


@pytest.mark.parametrize("context", [c for c in CONTEXTS if 0 < c.count("1") < 6])
def test_leak_cancellation_leaves_no_task_acceleration(context):
    """A pure null-dimension wrench at the TCP, plus the law's −J_tᵀ Λ_x J_t M⁻¹ Jᵀ w, gives
    no task acceleration; without the cancellation it does (the leak is real)."""
    d = parse_context(context)
    task = np.flatnonzero(d)
    w = np.random.default_rng(1).normal(size=6) * (d == 0)
    for model in configurations():
        J, Minv = model.base_J_tcp, model.Minv
        Jt = J[task]
        JtMinv = Jt @ Minv
        Lam = np.linalg.inv(JtMinv @ Jt.T)
        leak = Lam @ task_acceleration(JtMinv, J, w)
        raw = Jt @ Minv @ (J.T @ w)
        cancelled = Jt @ Minv @ (J.T @ w - Jt.T @ leak)
        assert np.linalg.norm(raw) > 1e-3
        np.testing.assert_allclose(cancelled, 0, atol=1e-9)


def test_split_is_well_conditioned():
    for model in configurations():
        for context in CONTEXTS[:-2]:
            task = np.flatnonzero(parse_context(context))
            Jt = model.base_J_tcp[task]
            cols = choose_split(Jt)
            best = np.linalg.svd(Jt[:, cols], compute_uv=False)[-1]
            assert best >= np.linalg.svd(Jt[:, :len(task)], compute_uv=False)[-1] - 1e-12


def test_gamma_warning(capsys):
    cfg = dict(DEFAULTS["agent"], share_mass=1.0, gamma=2.0)
    DecoupledController(cfg, 0.001)
    assert "gamma = 2.0 <= 2" in capsys.readouterr().err
    DecoupledController(dict(cfg, gamma=2.5), 0.001)
    assert capsys.readouterr().err == ""


def test_paper_preset_is_kept():
    cfg = dict(DEFAULTS["agent"], share_mass=1.0, preset="paper")
    law = DecoupledController(cfg, 0.001)
    assert law.Dx.tolist() == [5.0] * 6 and law.gamma == 2.5
    assert law.joint_null and law.Kv.tolist() == [240.0] + [120.0] * 6
    assert load_scenario("fig2", sets=["agent.preset=paper"])["agent"]["preset"] == "paper"


def test_null_basis_is_smooth_between_switches_and_rechosen_at_one():
    """Along a real fig4 run (replayed), Z changes by a small amount per tick except at the
    context switch, where it is re-chosen for the new task."""
    from agents.agent import Agent
    from launch.bench import record_messages
    from swarm import protocol
    config, messages = record_messages("fig4")
    agent = Agent(0, config["agent"])
    prev, steps, switched_at = None, [], []
    for k, payload in enumerate(messages):
        agent.step(protocol.decode_sensors(payload))
        Z = agent.law.basis.Z.copy()
        if prev is not None:
            if Z.shape != prev.shape:
                switched_at.append(k)
            else:
                steps.append(np.abs(Z - prev).max())
        prev = Z
    assert len(switched_at) == 1 and len(agent.law.switches) == 1
    assert max(steps) < 0.01  # per 1 ms tick
    assert np.percentile(steps, 99) < 1e-3
