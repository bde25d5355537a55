"""`carry` (scaling): N robots carry a beam along a path with a turn.

From ground truth, for the checked (decoupled) team: `travel_m` (path length of the CoM),
`heading_error_deg` (largest angle between the CoM's velocity and the leader's force, while the
load moves faster than 2 cm/s in the straight part), `turn_deg` (yaw in the torque's
direction), `height_change_max_m`, internal force and moment, and the server's per-tick time.

Leader effort: in the straight part, with a constant leader force F, the team settles to a
steady speed v (mean over the last second of that part); `leader_force_at_0.2mps_<team>_n` is
F · 0.2 / v, the force that would move the load at 0.2 m/s if the team's resistance is viscous
(it is for decoupled, amplify and no_assist, decoupled with α = 0: the speed for a given force
is set by their damping, and the assist halves the force). For the
`free` team the speed is not steady (nothing but joint friction resists), so that figure is a
lower bound and is reported with its own steady-speed check.
"""

from __future__ import annotations

import numpy as np

from launch.experiments.checks import Check, at_least, at_most
from launch.experiments.collective import internal
from launch.experiments.geometry import index_at, rotation_from

SPEED = 0.2  # m/s


def straight(run) -> tuple[float, float, float]:
    """(leader force along X, mean X speed over the last second of the straight part, the
    relative change of speed over that second)."""
    ev = sorted(run.cfg.script, key=lambda e: e["t"])[0]
    t, v = run.traj["t"], run.traj["load_twist"][:, 0]
    end = min(ev["t"] + ev["duration"], float(t[-1]))
    k = (t >= end - 1.0) & (t <= end)
    speed = float(v[k].mean())
    half = int(k.sum()) // 2
    growth = float(abs(v[k][half:].mean() - v[k][:half].mean()) / max(abs(speed), 1e-9))
    force = float(run.traj["leader_wrench"][k, 0].mean())
    return force, speed, growth


def evaluate(runs) -> tuple[dict, list[Check]]:
    by = {r.name: r for r in runs}
    run = by.get("decoupled", runs[0])
    traj, cfg = run.traj, run.cfg
    t, com, twist = traj["t"], traj["load_com"], traj["load_twist"]
    events = sorted(cfg.script, key=lambda e: e["t"])
    i0 = index_at(t, events[0]["t"])
    i_turn = index_at(t, events[1]["t"]) if len(events) > 1 else len(t) - 1
    step = np.linalg.norm(np.diff(com[i0:], axis=0), axis=1)
    v = twist[i0:i_turn, :2]
    moving = np.linalg.norm(v, axis=1) > 0.02
    angle = np.degrees(np.abs(np.arctan2(v[moving, 1], v[moving, 0]))) if moving.any() else np.array([180.0])
    yaw = np.degrees(rotation_from(traj["load_pose"][:, 3:], traj["load_pose"][i_turn, 3:])[:, 2])
    timing = run.server.get("timing", {})
    metrics = {
        "travel_m": float(step.sum()),
        "heading_error_deg": float(angle.max()),
        "turn_deg": float(yaw[-1]),
        "height_change_max_m": float(np.abs(com[:, 2] - com[0, 2]).max()),
        **internal(run, float(t[i0]), float(t[-1])),
        "tick_p50_us": float(timing.get("tick_p50_us", float("nan"))),
        "tick_p99_us": float(timing.get("tick_p99_us", float("nan"))),
        "missed": int(run.server["missed_commands"]),
    }
    for name, r in by.items():
        force, speed, growth = straight(r)
        metrics[f"steady_speed_{name}_mps"] = speed
        metrics[f"leader_force_at_0.2mps_{name}_n"] = force * SPEED / speed if speed > 1e-6 else float("inf")
        metrics[f"speed_change_last_s_{name}"] = growth
    checks = [
        at_most("height_change_max_m", metrics["height_change_max_m"], 0.05),
        at_most("heading_error_deg", metrics["heading_error_deg"], 10.0),
        at_least("turn_deg", metrics["turn_deg"], 0.5),
        at_most("internal_force_rms_n", metrics["internal_force_rms_n"], 20.0),
    ]
    return metrics, checks


def plot(runs, path) -> None:
    """The checked team's path seen from above (the CoM: its sideways drift in mm against its
    travel in m, so that a straight path does not hide its drift, the leader's force as arrows),
    and against time: the leader's force and yaw torque (blue), the load's speed and yaw
    (orange). The other teams' speeds under the same straight push are dashed."""
    from launch.experiments.plotting import BLUE, ORANGE, from_above, pyplot

    by = {r.name: r for r in runs}
    run = by.get("decoupled", runs[0])
    traj = run.traj
    t, com, pose, w = traj["t"], traj["load_com"], traj["load_pose"], traj["leader_wrench"]
    yaw = np.degrees(rotation_from(pose[:, 3:], pose[0, 3:])[:, 2])
    plt = pyplot()
    fig = plt.figure(figsize=(12, 6.5), constrained_layout=True)
    grid = fig.add_gridspec(2, 2, width_ratios=[1, 1.3])
    top = fig.add_subplot(grid[:, 0])
    from_above(top, com, w)
    top.set_title("from above: the CoM's path (orange), the leader's force (blue)")
    ax = fig.add_subplot(grid[0, 1])
    ax.plot(t, w[:, 0], color=BLUE, lw=1.2, label="Fx (N)")
    ax.plot(t, w[:, 5], color=BLUE, ls="--", lw=1.2, label="torque z (N·m)")
    ax.set_ylabel("leader", color=BLUE)
    ax.legend(loc="upper left", fontsize=8)
    speed = fig.add_subplot(grid[1, 1], sharex=ax)
    v = np.linalg.norm(traj["load_twist"][:, :2], axis=1)
    speed.plot(t, v, color=ORANGE, lw=1.4, label=f"{run.name or 'team'} speed")
    for name, other in by.items():
        if other is not run:
            speed.plot(
                other.traj["t"], other.traj["load_twist"][:, 0], ls="--", lw=1.0, label=f"{name} x speed"
            )
    speed.set_ylabel("load speed (m/s)", color=ORANGE)
    speed.set_xlabel("time (s)")
    speed.legend(loc="upper left", fontsize=8)
    turn = speed.twinx()
    turn.plot(t, yaw, color=ORANGE, ls=":", lw=1.4)
    turn.set_ylabel("yaw (°, dotted)", color=ORANGE)
    fig.suptitle(f"carry: {run.cfg.robots} robots on mobile bases carry the beam straight, then turn it")
    fig.savefig(path, dpi=110)
    plt.close(fig)
