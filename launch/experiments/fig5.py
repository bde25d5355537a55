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
from launch.experiments.plotting import BLUE, ORANGE, pyplot
from launch.scenarios.scenario import Scenario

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
    """The load from above (its sideways drift in mm against its travel, so a straight path
    shows its drift, with the leader's force as arrows); the leader's wrench (blue) and the
    load's travel (orange) against time; the load's rotation with each robot's own context
    switch marked; and robot 0's view of the same motion in its own frame."""
    plt = pyplot()
    run = runs[0]
    traj = run.traj
    t, com, w = traj["t"], traj["load_com"], traj["leader_wrench"]
    (a1, _), (a2, _) = stages(run.cfg, float(t[-1]))
    rot = np.degrees(rotation_from(traj["load_pose"][:, 3:], traj["load_pose"][0, 3:]))
    p, r = local_pose(traj, 0)
    fig, ax = plt.subplots(2, 2, figsize=(12, 7.5), constrained_layout=True)
    top = ax[0, 0]
    side = 1000 * (com[:, 1] - com[0, 1])
    top.plot(com[:, 0] - com[0, 0], side, color=ORANGE, lw=1.6)
    every = max(1, len(t) // 30)
    k = slice(None, None, every)
    top.quiver(com[k, 0] - com[0, 0], side[k], w[k, 0], w[k, 1], color=BLUE, width=0.004, angles="xy")
    top.set(
        xlabel="x, travel (m)", ylabel="y, sideways (mm)", title="the load from above: path, leader's force"
    )
    lead = ax[0, 1]
    lead.plot(t, w[:, 0], color=BLUE, lw=1.2, label="force x (N)")
    lead.plot(t, w[:, 3], color=BLUE, ls="--", lw=1.2, label="torque about X (N·m)")
    lead.set_ylabel("leader's wrench", color=BLUE)
    lead.legend(loc="upper left", fontsize=8)
    travel = lead.twinx()
    travel.plot(t, com[:, 0] - com[0, 0], color=ORANGE, lw=1.4)
    travel.set_ylabel("load travel along X (m)", color=ORANGE)
    lead.set(xlabel="time (s)", title="the leader and what it moved")
    turn = ax[1, 0]
    for j, name in enumerate(("roll (about X)", "pitch", "yaw")):
        turn.plot(t, rot[:, j], color=ORANGE, ls=("-", "--", ":")[j], lw=1.4, label=name)
    switched = [s["t"] for a in run.agents for s in a.get("switches", [])]
    for n, ts in enumerate(switched):
        turn.axvline(ts, color="#2ca02c", lw=0.9, alpha=0.8, label="a robot's own switch" if n == 0 else None)
    turn.set(
        xlabel="time (s)",
        ylabel="load rotation (°)",
        title=f"rotation; {len(switched)} switches, each robot alone",
    )
    turn.legend(fontsize=8, loc="upper left")
    own = ax[1, 1]
    own.plot(t, 1000 * (p[:, 1] - p[0, 1]), color=ORANGE, lw=1.2, label="local y (mm)")
    ax2 = own.twinx()
    ax2.plot(t, np.degrees(r[:, 1]), color=ORANGE, ls="--", lw=1.2)
    own.set(xlabel="time (s)", ylabel="robot 0: local y (mm)", title="one robot's own frame")
    ax2.set_ylabel("robot 0: local pitch (°, dashed)", color=ORANGE)
    for a in (lead, turn, own):
        a.axvline(a1, color="k", lw=0.8, ls="--")
        a.axvline(a2, color="k", lw=0.8, ls="-.")
    fig.suptitle(f"fig5: {len(run.agents)} robots, stage 1 (--) force along X, stage 2 (-.) torque about X")
    fig.savefig(path, dpi=110)
    plt.close(fig)
