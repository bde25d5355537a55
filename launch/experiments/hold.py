"""`hold`: N robots hold the load through a short push and release."""

from __future__ import annotations

import numpy as np

from launch.experiments.checks import Check, at_most
from launch.experiments.geometry import tilt_deg


def evaluate(runs) -> tuple[dict, list[Check]]:
    """Drift after the leader's pushes have been released and settled, tilt, and push response."""
    run = runs[0]
    traj, cfg = run.traj, run.cfg
    t, pose = traj["t"], traj["load_pose"]
    t_push = min((ev["t"] for ev in cfg.script), default=0.0)
    i0 = max(0, np.searchsorted(t, t_push) - 1)
    settled = t >= t[-1] - 0.2  # the last 0.2 s
    p_final = pose[settled, :3].mean(axis=0)
    disp = np.linalg.norm(pose[:, :3] - pose[i0, :3], axis=1)
    metrics = {
        "load_drift_m": float(np.linalg.norm(p_final - pose[i0, :3])),
        "max_tilt_deg": float(tilt_deg(pose[:, 3:]).max()),
        "push_peak_m": float(disp.max()),
        "final_speed_mps": float(np.linalg.norm(traj["load_twist"][settled, :3], axis=1).max()),
    }
    return metrics, [at_most("load_drift_m", metrics["load_drift_m"], cfg.checks.drift_max_m)]
