"""Scenario metrics and checks, computed from the server's ground-truth trajectory."""

from __future__ import annotations

import math

import numpy as np


def tilt_deg(quat_wxyz: np.ndarray) -> np.ndarray:
    """Angle between the load's z axis and the world's z axis, per row."""
    w, x, y, z = quat_wxyz.T
    zz = 1 - 2 * (x * x + y * y)  # R[2, 2]
    return np.degrees(np.arccos(np.clip(zz, -1, 1)))


def hold(traj: dict, cfg: dict) -> tuple[dict, list[tuple]]:
    """Drift after the leader's pushes have been released and settled, tilt, and push response."""
    t, pose = traj["t"], traj["load_pose"]
    script = cfg["leader"]["script"]
    t_push = min((ev["t"] for ev in script), default=0.0)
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
    checks = [("load_drift_m", metrics["load_drift_m"], cfg["checks"]["drift_max_m"],
               metrics["load_drift_m"] <= cfg["checks"]["drift_max_m"])]
    return metrics, checks


SCENARIOS = {"hold": hold}


def evaluate(traj: dict, cfg: dict, server: dict) -> tuple[dict, list[tuple]]:
    """Metrics and checks of a run: the scenario's own, plus finiteness and missed commands."""
    metrics, checks = SCENARIOS[cfg["scenario"]["kind"]](traj, cfg)
    metrics["rtf"] = server["rtf"]
    finite = all(np.isfinite(v).all() for v in traj.values()) and not server["nonfinite_state"]
    finite = finite and all(math.isfinite(v) for v in metrics.values())
    checks = checks + [("finite", int(finite), 1, finite),
                       ("missed_commands", server["missed_commands"], 0,
                        server["missed_commands"] == 0)]
    return metrics, checks
