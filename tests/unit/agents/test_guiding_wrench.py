"""The wrist wrench estimate (agents/guiding_wrench.py, its compiled step in
agents/wrench_kernel.py) against the same Newton–Euler written with Pinocchio's own hand Jacobians
and spatial algebra."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from agents.guiding_wrench import WristWrench
from agents.model import GRAVITY, RobotModel
from swarm.messages import SensorReading

DT = 0.001


def reading(rng, seq: int) -> SensorReading:
    return SensorReading(
        seq, seq * DT, True, 0.0, rng.uniform(-1.5, 1.5, 7), rng.normal(0, 0.8, 7), np.zeros(7),
        rng.normal(0, 5, 6), np.array([0.1, -0.2, -0.97]) / np.linalg.norm([0.1, -0.2, -0.97]), np.zeros(6),
    )  # fmt: skip


def reference(model: RobotModel, est: WristWrench, s: SensorReading, ft_filtered, ddq, gravity):
    """f_ext at the TCP in base axes, with Pinocchio's hand Jacobians (LOCAL) and `vxiv`."""
    J, dJ = model.hand_J, model.hand_dJ
    v, a = J @ s.dq, J @ ddq + dJ @ s.dq
    base_R_hand = model.base_R_tcp @ model.hand_T_tcp.rotation.T
    a[:3] -= (GRAVITY * gravity) @ base_R_hand
    f = est.inertia.matrix() @ a - ft_filtered + est.inertia.vxiv(pin.Motion(v)).vector
    f = model.hand_T_tcp.toActionMatrix().T @ f
    R = model.base_R_tcp
    return np.r_[R @ f[:3], R @ f[3:]]


def test_the_compiled_estimate_is_newton_euler_with_pinocchios_hand_jacobians():
    """At random states (fast enough for v ×* I v to count), the estimate equals the same
    Newton–Euler with the hand's own Jacobians from Pinocchio: the hand's motion derived from the
    TCP's is right, and so are the filter, q̈, the inertia's terms and the change of frame."""
    rng = np.random.default_rng(3)
    model = RobotModel(1.5, (0.02, -0.01, 0.08))
    est = WristWrench(model, cutoff_hz=30.0, dt=DT)  # no tare: every sample counts
    worst, fast = 0.0, 0
    for k in range(200):
        s = reading(rng, k)
        prev_y = est.lp.y.copy()
        model.update(s.q, s.dq)
        w = est.update(s, s.gravity).copy()
        x = np.r_[s.ft, s.dq]
        y = x if k == 0 else prev_y + est.lp.a * (x - prev_y)  # the low-pass, by hand
        ddq = np.zeros(7) if k == 0 else (y[6:] - prev_y[6:]) / DT
        np.testing.assert_allclose(est.ddq, ddq, rtol=1e-12, atol=1e-9)
        hand_v = model.hand_J @ s.dq
        if hand_v[3:] @ hand_v[3:] > 0.0625:  # above 0.25 rad/s the kernel adds v ×* I v
            fast += 1
            ref = reference(model, est, s, y[:6], ddq, s.gravity)
            worst = max(worst, float(np.abs(w - ref).max() / max(1.0, np.abs(ref).max())))
    assert fast > 50
    assert worst < 1e-12


def test_the_tare_zeroes_then_subtracts_the_mean():
    """While taring the estimate reads zero; after it, a constant reading gives zero."""
    model = RobotModel()
    est = WristWrench(model, cutoff_hz=30.0, dt=DT, tare_s=0.05)
    q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    ft = np.array([1.0, -2.0, 3.0, 0.1, 0.2, -0.3])
    down = np.array([0.0, 0.0, -1.0])
    s = SensorReading(0, 0.0, False, 0.0, q, np.zeros(7), np.zeros(7), ft, down, np.zeros(6))
    model.update(s.q, s.dq)
    seen = [est.update(s, s.gravity).copy() for _ in range(est.tare.skip + est.tare.n)]
    assert est.tare.done and all(np.all(w == 0.0) for w in seen)
    np.testing.assert_allclose(est.update(s, s.gravity), 0.0, atol=1e-12)
    # a push after the tare shows, in base axes at the TCP
    pushed = s._replace(ft=s.ft + np.array([0.0, 0.0, 5.0, 0.0, 0.0, 0.0]))
    for _ in range(400):  # the low-pass settles
        w = est.update(pushed, s.gravity)
    assert abs(np.linalg.norm(w[:3]) - 5.0) < 1e-6
