"""`fig5` (paper §6.3, eq. 15): a team carries the load along X, then turns it about X.

Stage 1 is the first leader event, stage 2 the second; each stage runs from its onset to the
next stage (or the end). From ground truth:
- `stage1_travel_m` along X, `stage1_offaxis_m` (largest y–z distance from the start line),
  `stage1_rotation_deg` (largest rotation of the load);
- `stage2_rotation_deg` (largest rotation about X) and `stage2_drift_m` (largest CoM motion);
- `robots_switched` (robots whose own log shows a switch to the second context during stage 2)
  and `switch_spread_s`;
- internal force and moment (the part of the robots' wrenches on the load that cancels,
  swarm/internal_wrench.py) over both stages.
"""

from __future__ import annotations

import numpy as np

from launch.experiments.checks import Check, at_least, at_most, exactly
from launch.experiments.collective import internal, local_pose
from launch.experiments.geometry import index_at, rotation_from
from launch.experiments.plotting import pyplot
from launch.scenario import Scenario

LIMITS = {
    "stage1_travel_m": (0.5, at_least),
    "stage1_offaxis_m": (0.03, at_most),
    "stage1_rotation_deg": (2.0, at_most),
    "stage2_rotation_deg": (20.0, at_least),
    "stage2_drift_m": (0.03, at_most),
    "internal_force_rms_n": (20.0, at_most),
}


def stages(cfg: Scenario, t_end: float) -> tuple[tuple[float, float], tuple[float, float]]:
    events = sorted(ev["t"] for ev in cfg.script)
    if len(events) < 2:
        raise ValueError("fig5 needs two leader events (stage 1 and stage 2)")
    return (events[0], events[1]), (events[1], t_end)


def evaluate(runs) -> tuple[dict, list[Check]]:
    run = runs[0]
    traj, cfg = run.traj, run.cfg
    t, com, quat = traj["t"], traj["load_com"], traj["load_pose"][:, 3:]
    (a1, b1), (a2, b2) = stages(cfg, float(t[-1]))
    i1, j1, i2 = index_at(t, a1), index_at(t, b1), index_at(t, a2)
    s1 = slice(i1, j1 + 1)
    s2 = slice(i2, len(t))
    rot1 = np.degrees(np.linalg.norm(rotation_from(quat[s1], quat[i1]), axis=1))
    rot2 = np.degrees(rotation_from(quat[s2], quat[i2])[:, 0])
    n = len(run.agents)
    times = [s["t"] for a in run.agents for s in a["switches"][:1] if s["to"] == 1 and s["t"] >= a2]
    metrics = {
        "stage1_travel_m": float(com[j1, 0] - com[i1, 0]),
        "stage1_offaxis_m": float(np.linalg.norm(com[s1, 1:] - com[i1, 1:], axis=1).max()),
        "stage1_rotation_deg": float(rot1.max()),
        "stage2_rotation_deg": float(np.abs(rot2).max()),
        "stage2_final_rotation_deg": float(abs(rot2[-1])),
        "stage2_drift_m": float(np.linalg.norm(com[s2] - com[i2], axis=1).max()),
        "robots_switched": len(times),
        "switch_spread_s": float(max(times) - min(times)) if times else float("nan"),
        "load_height_change_m": float(np.abs(com[i1:, 2] - com[i1, 2]).max()),
        **internal(run, a1, float(t[-1])),
    }
    checks = [check(k, metrics[k], lim) for k, (lim, check) in LIMITS.items()]
    checks.append(exactly("robots_switched", len(times), n))
    if not times:
        metrics["switch_spread_s"] = 0.0  # reported as failed above; keep the figures finite
    return metrics, checks


def plot(runs, path) -> None:
    plt = pyplot()
    run = runs[0]
    traj = run.traj
    t, com = traj["t"], traj["load_com"]
    (a1, _), (a2, _) = stages(run.cfg, float(t[-1]))
    rot = np.degrees(rotation_from(traj["load_pose"][:, 3:], traj["load_pose"][0, 3:]))
    p, r = local_pose(traj, 0)
    fig, ax = plt.subplots(2, 2, figsize=(11, 7), constrained_layout=True)
    ax[0, 0].plot(com[:, 0], com[:, 1], lw=1.5)
    ax[0, 0].set(xlabel="load x (m)", ylabel="load y (m)", title="load path (top view)")
    ax[0, 0].axis("equal")
    for k, name in enumerate("xyz"):
        ax[0, 1].plot(t, com[:, k] - com[0, k], label=name)
    ax[0, 1].set(xlabel="time (s)", ylabel="load CoM displacement (m)")
    ax[0, 1].legend(fontsize=8)
    for k, name in enumerate(("roll (about X)", "pitch", "yaw")):
        ax[1, 0].plot(t, rot[:, k], label=name)
    ax[1, 0].set(xlabel="time (s)", ylabel="load rotation (deg)")
    ax[1, 0].legend(fontsize=8)
    ax[1, 1].plot(t, p[:, 1] - p[0, 1], label="local y (m)")
    ax2 = ax[1, 1].twinx()
    ax2.plot(t, np.degrees(r[:, 1]), color="C1", label="local pitch (deg)")
    ax[1, 1].set(xlabel="time (s)", ylabel="robot 0: local y (m)", title="one robot's own frame")
    ax2.set_ylabel("robot 0: local pitch (deg)", color="C1")
    for a in ax.ravel()[1:]:
        a.axvline(a1, color="k", lw=0.8, ls="--")
        a.axvline(a2, color="k", lw=0.8, ls="-.")
    fig.suptitle(f"fig5: {len(run.agents)} robots, stage 1 (--) force along X, stage 2 (-.) torque about X")
    fig.savefig(path, dpi=110)
    plt.close(fig)
