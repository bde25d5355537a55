"""Measures shared by the collective scenarios (fig5, carry), from the server's ground truth."""

from __future__ import annotations

import numpy as np

from launch.experiments.internal_wrench import characteristic_length, decompose, summary


def internal(run, t0: float, t1: float) -> dict:
    """Internal force/moment summary (launch/experiments/internal_wrench.py) over [t0, t1]."""
    traj = run.traj
    k = (traj["t"] >= t0) & (traj["t"] <= t1)
    half = traj["load_half_size"][0]
    d = decompose(traj["grasp_wrenches"][k], traj["grasp_points"][k], traj["load_com"][k],
                  characteristic_length(half))
    s = summary(d)
    return {key: s[key] for key in ("internal_force_rms_n", "internal_force_max_n",
                                    "internal_moment_rms_nm")}


def local_pose(traj: dict, i: int) -> tuple[np.ndarray, np.ndarray]:
    """Robot i's TCP position in its own base frame (T×3) and the hand's rotation vector
    relative to its first sample, in base axes (T×3): the paper's 'local' pose (Fig. 5)."""
    import mujoco
    b = traj["base_poses"][:, i]
    h = traj["hand_poses"][:, i]
    c, s = np.cos(b[:, 2]), np.sin(b[:, 2])
    dx, dy = h[:, 0] - b[:, 0], h[:, 1] - b[:, 1]
    p = np.stack([c * dx + s * dy, -s * dx + c * dy, h[:, 2]], axis=1)
    rot = np.empty((len(h), 3))
    R0 = np.empty(9)
    mujoco.mju_quat2Mat(R0, h[0, 3:])
    R0 = R0.reshape(3, 3)
    R = np.empty(9)
    for k in range(len(h)):
        mujoco.mju_quat2Mat(R, h[k, 3:])
        Rb = np.array([[c[k], -s[k], 0], [s[k], c[k], 0], [0, 0, 1]])
        rel = Rb.T @ R.reshape(3, 3) @ R0.T @ np.array([[c[0], -s[0], 0], [s[0], c[0], 0], [0, 0, 1]])
        q = np.empty(4)
        mujoco.mju_mat2Quat(q, rel.ravel())
        mujoco.mju_quat2Vel(rot[k], q, 1.0)
    return p, rot
