"""The internal/manipulating split of grasp wrenches (swarm/internal_wrench.py), on
synthetic wrenches."""

from __future__ import annotations

import numpy as np
import pytest

from swarm.internal_wrench import characteristic_length, decompose, summary


def _grasp_map(p: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The 6×6N grasp map, written out block by block (the test's own reference)."""
    blocks = []
    for pi in p:
        x, y, z = pi - c
        S = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
        blocks.append(np.block([[np.eye(3), np.zeros((3, 3))], [S, np.eye(3)]]))
    return np.hstack(blocks)


def test_pure_squeeze_is_internal_with_zero_net():
    p = np.array([[0.3, 0.1, 0.0], [-0.3, -0.1, 0.0]])
    u = (p[0] - p[1]) / np.linalg.norm(p[0] - p[1])
    w = np.zeros((2, 6))
    w[0, :3], w[1, :3] = -25.0 * u, 25.0 * u  # each pushes towards the other
    out = decompose(w, p, np.array([0.02, -0.01, 0.05]), 0.4)
    assert np.abs(out["net"]).max() < 1e-12
    assert np.abs(out["manipulating"]).max() < 1e-12
    assert np.allclose(out["internal"][0], w)
    assert np.allclose(out["internal_force"], 25.0) and np.abs(out["internal_moment"]).max() < 1e-12


def test_pure_twist_about_the_grasp_line_is_internal():
    p = np.array([[0.3, 0.0, 0.0], [-0.3, 0.0, 0.0]])
    w = np.zeros((2, 6))
    w[0, 3], w[1, 3] = 2.0, -2.0  # opposite moments about the line joining the grasps
    out = decompose(w, p, np.zeros(3), 0.3)
    assert np.abs(out["net"]).max() < 1e-12
    assert np.allclose(out["internal"][0], w, atol=1e-12)
    assert np.allclose(out["internal_moment"], 2.0) and np.abs(out["internal_force"]).max() < 1e-12


def test_opposite_vertical_forces_are_a_couple_not_internal():
    """Equal and opposite vertical forces at two grasps: zero net force but a net moment, which
    the decomposition must hand to the manipulating part (and reproduce exactly)."""
    p = np.array([[0.3, 0.0, 0.0], [-0.3, 0.0, 0.0]])
    w = np.zeros((2, 6))
    w[0, 2], w[1, 2] = 10.0, -10.0
    out = decompose(w, p, np.zeros(3), 0.3)
    assert np.allclose(out["net"][0], [0, 0, 0, 0, -6.0, 0])
    G = _grasp_map(p, np.zeros(3))
    assert np.allclose(G @ out["manipulating"][0].ravel(), out["net"][0])
    assert np.abs(G @ out["internal"][0].ravel()).max() < 1e-12
    # with L equal to the lever arm the couple is shared evenly between forces and moments
    assert np.allclose(out["manipulating"][0, :, 2], [5.0, -5.0])
    assert np.allclose(out["manipulating"][0, :, 4], [-1.5, -1.5])


def test_distribution_by_pseudo_inverse_has_no_internal_part():
    rng = np.random.default_rng(1)
    L = 0.4
    D = np.diag([1, 1, 1, 1 / L, 1 / L, 1 / L])  # moment scaling
    for n in (1, 3, 8):
        p, c = rng.normal(size=(n, 3)) * 0.3, rng.normal(size=3) * 0.05
        G = _grasp_map(p, c)
        Ds = np.kron(np.eye(n), D)
        Gs = D @ G @ np.linalg.inv(Ds)  # the grasp map in scaled units
        W = rng.normal(size=6) * [10, 10, 30, 2, 2, 2]
        w = np.linalg.inv(Ds) @ np.linalg.pinv(Gs) @ D @ W  # G⁺ W, back in N and N·m
        out = decompose(w.reshape(n, 6), p, c, L)
        assert np.abs(out["internal"]).max() < 1e-10 * np.abs(W).max()
        assert np.allclose(out["net"][0], W)


def test_matches_explicit_pseudo_inverse_and_is_a_projection():
    rng = np.random.default_rng(2)
    T, n, L = 7, 5, 0.35
    w = rng.normal(size=(T, n, 6)) * 20
    p, c = rng.normal(size=(T, n, 3)) * 0.4, rng.normal(size=(T, 3)) * 0.05
    out = decompose(w, p, c, L)
    D = np.kron(np.eye(n), np.diag([1, 1, 1, 1 / L, 1 / L, 1 / L]))
    for t in range(T):
        G = _grasp_map(p[t], c[t])
        Gs = np.diag([1, 1, 1, 1 / L, 1 / L, 1 / L]) @ G @ np.linalg.inv(D)
        man = np.linalg.inv(D) @ np.linalg.pinv(Gs) @ Gs @ D @ w[t].ravel()
        assert np.allclose(out["manipulating"][t].ravel(), man, atol=1e-9)
        assert np.abs(G @ out["internal"][t].ravel()).max() < 1e-9  # internal: net zero
        assert np.allclose(G @ w[t].ravel(), out["net"][t])
    again = decompose(out["manipulating"], p, c, L)
    assert np.abs(again["internal"]).max() < 1e-9  # idempotent
    assert np.allclose(out["internal_force"], np.linalg.norm(out["internal"][..., :3], axis=-1))
    # the reference point only moves the reported net moment, never the split
    moved = decompose(w, p, c + 0.3, L)
    assert np.allclose(moved["internal"], out["internal"])


def test_rigid_motion_leaves_internal_norms_unchanged():
    rng = np.random.default_rng(3)
    w, p, c = rng.normal(size=(4, 3, 6)), rng.normal(size=(4, 3, 3)), rng.normal(size=(4, 3))
    R, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    R *= np.sign(np.linalg.det(R))
    wr = np.concatenate([w[..., :3] @ R.T, w[..., 3:] @ R.T], -1)
    a, b = decompose(w, p, c, 0.5), decompose(wr, p @ R.T + 1.0, c @ R.T + 1.0, 0.5)
    assert np.allclose(a["internal_force"], b["internal_force"])
    assert np.allclose(a["internal_moment"], b["internal_moment"])


def test_summary_keeps_forces_and_moments_apart():
    d = {
        "internal_force": np.array([[3.0, 4.0], [0.0, 0.0]]),
        "internal_moment": np.array([[1.0, 1.0], [1.0, 1.0]]),
    }
    s = summary(d)
    assert s["internal_force_rms_n"] == pytest.approx(np.sqrt(25 / 4))
    assert s["internal_force_max_n"] == 4.0
    assert s["internal_moment_rms_nm"] == pytest.approx(1.0)


def test_rejects_bad_shapes_and_length():
    with pytest.raises(ValueError):
        decompose(np.zeros((2, 3, 6)), np.zeros((2, 3, 3)), np.zeros(3), 0.3)
    with pytest.raises(ValueError):
        decompose(np.zeros((3, 6)), np.zeros((3, 3)), np.zeros(3), 0.0)


def test_characteristic_length_is_the_half_diagonal():
    assert characteristic_length(np.array([0.3, 0.4, 0.0])) == pytest.approx(0.5)
    assert characteristic_length([0.08, 0.08, 0.05]) < characteristic_length([0.5, 0.5, 0.02])
