"""The task subspace of a context in the robot's own base frame (paper §4.1, assumption 5)."""

from __future__ import annotations

import math

import numpy as np

from agents.selection import follows_yaw, heading_R_base, horizontal_projector, selection
from swarm.config_agent import parse_context


def context(text: str) -> np.ndarray:
    return np.array(parse_context(text))


def test_quarter_turn_headings_give_the_papers_binary_contexts():
    # a robot facing the beam (heading ±90°) sees fig5's heading-frame d1 = 011100 as 101010
    for heading in (math.pi / 2, -math.pi / 2):
        S = selection(context("011100"), heading)
        own = (np.abs(S).sum(axis=0) > 0.5).astype(int)
        assert "".join(map(str, own)) == "101010"
        assert set(np.unique(S)) <= {-1.0, 0.0, 1.0}
    assert np.array_equal(selection(context("110001"), 0.0), np.eye(6)[[0, 1, 5]])


def test_other_headings_give_a_rotated_orthonormal_subspace():
    S = selection(context("100000"), math.radians(30))
    assert S.shape == (1, 6)
    np.testing.assert_allclose(S[0, :2], [math.cos(math.radians(30)), -math.sin(math.radians(30))])
    S = selection(context("011100"), math.radians(45))
    np.testing.assert_allclose(S.dot(S.T), np.eye(3), atol=1e-12)
    # the heading-frame wrench it selects is the same whatever the heading
    w_base = np.array([1.0, 2.0, 3.0, 0.1, 0.2, 0.3])
    np.testing.assert_allclose(S.dot(w_base), (heading_R_base(math.radians(45)).dot(w_base))[[1, 2, 3]])
    P = horizontal_projector(S)
    np.testing.assert_allclose(P.dot(P), P, atol=1e-12)  # a projector onto heading y only
    assert np.linalg.matrix_rank(P) == 1 and not follows_yaw(S)
    assert follows_yaw(selection(context("110001"), 1.0))
