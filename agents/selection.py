"""The task subspace of a context, in the robot's own base frame (paper §4.1, assumption 5).

A scenario gives each context d as six 0/1 flags over [x, y, z, roll, pitch, yaw] of a shared
heading frame (z up). An agent knows its base's yaw ψ in that frame (a compass), so the heading
axes seen from its base are the rows of blockdiag(R(ψ), R(ψ)) with R(ψ) the yaw rotation
heading←base. The selection matrix S keeps the rows d selects: its rows are orthonormal and,
when ψ is a multiple of 90°, each is ± a base axis (a binary d in the base frame). Otherwise S
has rotated rows, and the task space is a subspace rather than a set of base axes.
"""

from __future__ import annotations

import math

import numpy as np


def heading_R_base(heading: float) -> np.ndarray:
    """6×6 blockdiag(R, R): a base-frame twist or wrench [linear; angular] in heading axes."""
    c, s = math.cos(heading), math.sin(heading)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    out = np.zeros((6, 6))
    out[:3, :3] = out[3:, 3:] = R
    return out


def selection(d: np.ndarray, heading: float) -> np.ndarray:
    """S (k×6): the heading-frame axes that d selects, expressed in the base frame. Entries
    within 1e-12 of zero are cleared, so a quarter-turn heading gives an exact ±0/1 matrix."""
    S = heading_R_base(heading)[np.flatnonzero(np.asarray(d) > 0)]
    S[np.abs(S) < 1e-12] = 0.0
    return S


def horizontal_projector(S: np.ndarray) -> np.ndarray:
    """2×2 projector onto the horizontal directions (base x, y) that the task follows."""
    P = S[:, :3].T.dot(S[:, :3])
    out: np.ndarray = P[:2, :2].copy()
    return out


def follows_yaw(S: np.ndarray) -> bool:
    return bool(np.abs(S[:, 5]).max(initial=0.0) > 0.5)
