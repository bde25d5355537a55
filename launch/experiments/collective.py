"""Measures shared by the collective scenarios (fig5, carry), from the server's ground truth."""

from __future__ import annotations

import mujoco
import numpy as np

from launch.experiments.geometry import rotation_from
from swarm.internal_wrench import characteristic_length, decompose, summary


def internal(run, t0: float, t1: float) -> dict:
    """Internal force/moment summary (swarm/internal_wrench.py) over [t0, t1]."""
    traj = run.traj
    k = (traj["t"] >= t0) & (traj["t"] <= t1)
    half = traj["load_half_size"][0]
    d = decompose(
        traj["grasp_wrenches"][k], traj["grasp_points"][k], traj["load_com"][k], characteristic_length(half)
    )
    s = summary(d)
    return {key: s[key] for key in ("internal_force_rms_n", "internal_force_max_n", "internal_moment_rms_nm")}


def estimated_shares(run) -> np.ndarray:
    """(T, N) each agent's own share estimate (kg) at the ground truth's times, from its belief
    log (0 before its first entry)."""
    t = run.traj["t"]
    est = np.zeros((len(t), len(run.agents)))
    for i, a in enumerate(run.agents):
        log = a["logs"]["inertial"]
        if len(log):
            est[:, i] = np.interp(t, log[:, 0], log[:, 1], left=0.0)
    return est


def local_pose(traj: dict, i: int) -> tuple[np.ndarray, np.ndarray]:
    """Robot i's TCP position in its own base frame (T×3) and the hand's rotation vector
    relative to its first sample, in base axes (T×3): the paper's 'local' pose (Fig. 5)."""
    b, h = traj["base_poses"][:, i], traj["hand_poses"][:, i]
    c, s = np.cos(b[:, 2]), np.sin(b[:, 2])
    dx, dy = h[:, 0] - b[:, 0], h[:, 1] - b[:, 1]
    p = np.stack([c * dx + s * dy, -s * dx + c * dy, h[:, 2]], axis=1)
    # the hand's orientation seen from its base, q_b⁻¹ q_hand (q_b a yaw about z)
    half = b[:, 2] / 2
    base_inv = np.stack([np.cos(half), 0 * half, 0 * half, -np.sin(half)], axis=1)
    rel = np.empty_like(h[:, 3:])
    for k in range(len(h)):
        mujoco.mju_mulQuat(rel[k], base_inv[k], h[k, 3:])
    return p, rotation_from(rel, rel[0])
