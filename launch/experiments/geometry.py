"""Pose arithmetic on recorded trajectories (quaternions wxyz), via MuJoCo's own routines."""

from __future__ import annotations

import mujoco
import numpy as np


def tilt_deg(quat_wxyz: np.ndarray) -> np.ndarray:
    """Angle between the load's z axis and the world's z axis, per row."""
    w, x, y, z = quat_wxyz.T
    return np.degrees(np.arccos(np.clip(1 - 2 * (x * x + y * y), -1, 1)))


def rotation_from(quats: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Rotation vectors of R_i R_refᵀ (world frame), one per row of `quats`."""
    out = np.empty((len(quats), 3))
    conj = ref * np.array([1, -1, -1, -1])
    dq = np.empty(4)
    for i, q in enumerate(quats):
        mujoco.mju_mulQuat(dq, q, conj)
        mujoco.mju_quat2Vel(out[i], dq, 1.0)
    return out


def displacement(pose: np.ndarray, i0: int) -> np.ndarray:
    """[Δx, Δy, Δz, rotation vector] of every row against row i0 (world frame), N×6."""
    return np.hstack([pose[:, :3] - pose[i0, :3], rotation_from(pose[:, 3:], pose[i0, 3:])])


def index_at(t: np.ndarray, time: float) -> int:
    """The last sample at or before `time`."""
    return int(np.clip(np.searchsorted(t, time + 1e-9) - 1, 0, len(t) - 1))
