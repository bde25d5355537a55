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


def plot(runs, path) -> None:
    """The leader's force (blue) and the load's displacement from where the first push found it
    (orange: each axis in mm, and its tilt in degrees), with the drift check's band."""
    from launch.experiments.geometry import displacement
    from launch.experiments.plotting import BLUE, ORANGE, pyplot

    run = runs[0]
    t, pose, wrench = run.traj["t"], run.traj["load_pose"], run.traj["leader_wrench"]
    t_push = min((ev["t"] for ev in run.cfg.script), default=0.0)
    i0 = max(0, int(np.searchsorted(t, t_push)) - 1)
    d = displacement(pose, i0)
    plt = pyplot()
    fig, (top, mid, bottom) = plt.subplots(3, 1, figsize=(9, 7), sharex=True, constrained_layout=True)
    for k, (name, style) in enumerate(zip("xyz", ("-", "--", ":"))):
        top.plot(t, wrench[:, k], color=BLUE, ls=style, lw=1.2, label=f"F{name}")
        mid.plot(t, 1000 * d[:, k], color=ORANGE, ls=style, lw=1.4, label=name)
    top.set_ylabel("leader force (N)", color=BLUE)
    top.legend(loc="upper right", fontsize=8)
    drift = 1000 * run.cfg.checks.drift_max_m
    mid.axhspan(-drift, drift, color="#e3f4e1", zorder=0, lw=0, label=f"±{drift:g} mm (drift check)")
    mid.set_ylabel("load displacement (mm)", color=ORANGE)
    mid.legend(loc="upper right", fontsize=8)
    bottom.plot(t, tilt_deg(pose[:, 3:]), color=ORANGE, lw=1.4)
    bottom.set_ylabel("load tilt (°)", color=ORANGE)
    bottom.set_xlabel("time (s)")
    fig.suptitle(f"hold: {run.cfg.robots} robots hold the load through a push and its release")
    fig.savefig(path, dpi=110)
    plt.close(fig)
