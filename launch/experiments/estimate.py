"""`estimate` (paper §5.1): one robot learns its load during the excitation trajectory.

Reported against ground truth: `mass_error_frac`, `com_error_frac` (CoM error norm over the CoM
offset norm, or over 5 cm when the offset is smaller) at the end of the excitation, and
`converge_time_s`, from the start of the excitation until both errors stay inside their bounds.
"""

from __future__ import annotations

import mujoco
import numpy as np

from launch.experiments.checks import Check, at_most
from launch.experiments.plotting import BLUE, ORANGE, pyplot


def truth(run) -> tuple[float, np.ndarray]:
    """The load's mass and its CoM relative to the grasp, in the TCP frame at the start."""
    cfg, traj = run.cfg, run.traj
    load, hand = traj["load_pose"][0], traj["hand_poses"][0, 0]
    R_load, R_tcp = np.zeros(9), np.zeros(9)
    mujoco.mju_quat2Mat(R_load, load[3:])
    mujoco.mju_quat2Mat(R_tcp, hand[3:])
    com_world = load[:3] + R_load.reshape(3, 3) @ np.array(cfg.config.load.com)
    return float(cfg.config.load_mass), R_tcp.reshape(3, 3).T @ (com_world - hand[:3])


def errors(run) -> dict:
    log = run.agents[0]["logs"]["inertial"]  # [t, m, c_tcp]
    m, c = truth(run)
    mass_err = np.abs(log[:, 1] - m) / m
    com_err = np.linalg.norm(log[:, 2:] - c, axis=1) / max(np.linalg.norm(c), 0.05)
    return {"t": log[:, 0], "mass": mass_err, "com": com_err}


def evaluate(runs) -> tuple[dict, list[Check]]:
    run = runs[0]
    c = run.cfg.checks
    e = errors(run)
    inside = (e["mass"] <= c.mass_error_max) & (e["com"] <= c.com_error_max)
    outside = np.flatnonzero(~inside)
    if not len(e["t"]):
        t_conv = float("inf")
    elif not len(outside):
        t_conv = 0.0
    elif outside[-1] == len(inside) - 1:
        t_conv = float("inf")
    else:
        t_conv = float(e["t"][outside[-1] + 1] - e["t"][0])
    metrics = {
        "mass_error_frac": float(e["mass"][-1]),
        "com_error_frac": float(e["com"][-1]),
        "converge_time_s": t_conv,
        "mass_true_kg": truth(run)[0],
        "mass_estimated_kg": float(run.agents[0]["estimate"]["mass"]),
    }
    checks = [
        at_most("mass_error_frac", metrics["mass_error_frac"], c.mass_error_max),
        at_most("com_error_frac", metrics["com_error_frac"], c.com_error_max),
        at_most("converge_time_s", t_conv, c.converge_max_s),
    ]
    return metrics, checks


def plot(runs, path) -> None:
    plt = pyplot()
    run = runs[0]
    e = errors(run)
    c = run.cfg.checks
    fig, ax = plt.subplots(figsize=(9, 4.5), constrained_layout=True)
    t = e["t"] - e["t"][0]
    ax.semilogy(t, 100 * e["mass"], color=BLUE, label="mass error (%)")
    ax.semilogy(t, 100 * e["com"], color=ORANGE, label="CoM error (% of offset)")
    ax.axhline(100 * c.mass_error_max, color=BLUE, ls="--", lw=0.8)
    ax.axhline(100 * c.com_error_max, color=ORANGE, ls="--", lw=0.8)
    ax.set_xlabel("time since the excitation started (s)")
    ax.set_ylabel("error (%)")
    ax.legend()
    m, com = truth(run)
    ax.set_title(
        f"estimate: {m:g} kg load, CoM {np.round(1000 * com).astype(int).tolist()} mm "
        f"from the grasp (TCP frame)"
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)
