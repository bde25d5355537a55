"""`leave_join` (issue 15): four robots on bases carry the beam while the leader pushes; one lets
go mid-carry and is asked back a few seconds later. Nobody tells anyone (docs/leave-join.md,
docs/share-adaptation.md).

Ground truth, for checking only: the vertical force each grasp's weld carries
(`grasp_wrenches`), over g, is what that robot supports (kg). From it:
- `leave_drop_m`: the load's largest drop after the release, until the join;
- `reshare_time_s`: from the release until every remaining robot's estimate is within 5 % of
  what it supports, for good (until the join is asked);
- `reshare_error_max_frac`: the largest of those errors over the last 0.5 s before the join;
- `join_time_s`: from the join being asked until the robot's grasp is closed again;
- `join_reshare_time_s`: from that close until every robot's estimate, the joiner's too, is
  within 5 % of what it supports, for good (to the end of the run); `join_reshare_error_max_frac`
  the largest of those errors over the run's last 0.5 s; `joined_share_kg` what the joiner
  supports then (it takes up the share it carried when it let go, and the team settles from
  there: docs/share-adaptation.md, "When one joins");
- `travel_m` along the leader's force, `lateral_drift_m` across it, `heading_error_deg`: the
  largest angle between the load's travel over each second of the push and the leader's force
  (`heading_error`), `internal_force_rms_n`;
- `load_yaw_deg`: the load's largest yaw from the carry's start, reported, not checked. A team
  that loses a helper on one side resists about the centre of the grasps left, which is off the
  load's CoM, so the leader's push at the CoM also turns the load. It does so as much with frozen
  shares (`load_yaw_frozen_deg`): it is the team's geometry, not the share estimate, and a leader
  who wants the load's heading kept corrects it with a torque (docs/leave-join.md).
The `frozen` variant (`agent.relearn_s = 1e9`, the estimator's old rule) is measured beside it
and not checked: its `reshare_error_max_frac_frozen` says what the test is for.
"""

from __future__ import annotations

import numpy as np

from launch.experiments.checks import Check, at_least, at_most
from launch.experiments.collective import estimated_shares, internal
from launch.experiments.geometry import rotation_from
from launch.experiments.plotting import from_above, pyplot, twin
from launch.scenarios.scenario import event_duration

BOUND = 0.05  # the shares' tolerance
GRAVITY = 9.81
WINDOW_S = 0.5  # s before the join over which the settled error is taken
HEADING_WINDOW_S = 1.0  # s: the heading is that of the load's travel over this long
HEADING_MIN_M = 0.005  # m: a window with less travel has no heading


def shares(run) -> dict:
    """(t, supported (T, N) kg, estimated (T, N) kg) of one run."""
    t = run.traj["t"]
    supported = np.abs(run.traj["grasp_wrenches"][:, :, 2]) / GRAVITY
    return {"t": t, "supported": supported, "estimated": estimated_shares(run)}


def settle_time(t: np.ndarray, err: np.ndarray, t0: float, t1: float = np.inf) -> float:
    """From `t0` until `err` (T,) stays within `BOUND` for good, before `t1` (s); inf if it
    never does, or nothing was sampled in between."""
    span = (t >= t0) & (t < t1)
    if not np.isfinite(t0) or not span.any():
        return float("inf")
    bad = np.flatnonzero(span & (err > BOUND))
    if not len(bad):
        return 0.0
    k = bad[-1] + 1
    return float(t[k] - t0) if k < len(t) and t[k] < t1 else float("inf")


def share_errors(run) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t (T,), supported (T, N) kg, each robot's relative share error (T, N):
    |estimated − supported| / supported)."""
    s = shares(run)
    sup = s["supported"]
    return s["t"], sup, np.abs(s["estimated"] - sup) / np.maximum(sup, 1e-3)


def _share_figures(run) -> dict:
    """The re-share after the leave, over the robots that stay, until the join is asked."""
    wc = run.cfg.config.world
    t, _, err = share_errors(run)
    err = np.delete(err, wc.leave_robot, axis=1)
    settled = (t >= wc.leave_s) & (t < wc.join_s) & (t >= wc.join_s - WINDOW_S)
    return {
        "reshare_time_s": settle_time(t, err.max(axis=1), wc.leave_s, wc.join_s),
        "reshare_error_max_frac": float(err[settled].mean(axis=0).max()),
    }


def heading_error(run, t0: float, t1: float) -> float:
    """The largest angle (deg) between the load's travel over each `HEADING_WINDOW_S` and the
    leader's force, between `t0` and `t1`, over the windows in which it travelled at least
    `HEADING_MIN_M`. Over a window, not from the instantaneous velocity as in `carry`: the fixed
    arms' carry is slow (1.4 cm/s), and the leave's transient moves the load sideways at about
    that speed for a moment, which says nothing about the path (the instantaneous angle was 54°
    there, and the path's drift 3 mm)."""
    t, com, f = run.traj["t"], run.traj["load_com"][:, :2], run.traj["leader_wrench"][:, :2]
    w = max(1, int(round(HEADING_WINDOW_S / (t[1] - t[0])))) if len(t) > 1 else 1
    k = np.flatnonzero((t >= t0 + HEADING_WINDOW_S) & (t <= t1))
    k = k[k >= w]
    d, g = com[k] - com[k - w], f[k]
    ok = (np.linalg.norm(d, axis=1) >= HEADING_MIN_M) & (np.linalg.norm(g, axis=1) > 0)
    if not ok.any():
        return 180.0
    cross = d[ok, 0] * g[ok, 1] - d[ok, 1] * g[ok, 0]
    return float(np.degrees(np.abs(np.arctan2(cross, (d[ok] * g[ok]).sum(axis=1)))).max())


def load_yaw(run, t0: float) -> float:
    """The load's largest yaw (deg) from its orientation at `t0`."""
    t, pose = run.traj["t"], run.traj["load_pose"]
    i0 = int(np.searchsorted(t, t0))
    return float(np.abs(np.degrees(rotation_from(pose[:, 3:], pose[i0, 3:])[i0:, 2])).max())


def _join_figures(run, t_grasp: float) -> dict:
    """The re-share after the joiner took hold at `t_grasp`, over every robot, to the end."""
    t, sup, err = share_errors(run)
    last = t >= t[-1] - WINDOW_S
    return {
        "join_reshare_time_s": settle_time(t, err.max(axis=1), t_grasp),
        "join_reshare_error_max_frac": float(err[last].max()),
        "joined_share_kg": float(sup[last, run.cfg.config.world.leave_robot].mean()),
    }


def evaluate(runs) -> tuple[dict, list[Check]]:
    by = {r.name: r for r in runs}
    run = by.get("adaptive", runs[0])
    traj, wc = run.traj, run.cfg.config.world
    t, com = traj["t"], traj["load_com"]
    i_leave = int(np.searchsorted(t, wc.leave_s))
    between = (t >= wc.leave_s) & (t < wc.join_s)
    grasped = np.asarray(traj["grasped"][:, wc.leave_robot]).astype(bool)
    closed = np.flatnonzero((t >= wc.join_s) & grasped)
    join = float(t[closed[0]] - wc.join_s) if len(closed) else float("inf")
    start = min(run.cfg.script, key=lambda e: e["t"])
    t_push = float(start["t"])
    i0 = int(np.searchsorted(t, t_push))
    moved = com[-1] - com[i0]
    metrics = {
        "leave_drop_m": float(com[i_leave, 2] - com[between, 2].min()),
        **_share_figures(run),
        "join_time_s": join,
        **_join_figures(run, wc.join_s + join),
        "travel_m": float(moved[0]),
        "lateral_drift_m": float(abs(moved[1])),
        "heading_error_deg": heading_error(run, t_push, t_push + event_duration(start)),
        "load_yaw_deg": load_yaw(run, t_push),
        **internal(run, float(t[i0]), float(t[-1])),
    }
    if "frozen" in by:
        frozen = by["frozen"]
        metrics["reshare_error_max_frac_frozen"] = _share_figures(frozen)["reshare_error_max_frac"]
        metrics["load_yaw_frozen_deg"] = load_yaw(frozen, t_push)
    c = run.cfg.checks
    checks = [
        at_most("leave_drop_m", metrics["leave_drop_m"], 0.03),
        at_most("reshare_time_s", metrics["reshare_time_s"], 3.0),
        at_most("reshare_error_max_frac", metrics["reshare_error_max_frac"], BOUND),
        at_most("join_time_s", metrics["join_time_s"], c.converge_max_s),
        at_most("join_reshare_time_s", metrics["join_reshare_time_s"], c.converge_max_s),
        at_most("join_reshare_error_max_frac", metrics["join_reshare_error_max_frac"], BOUND),
        at_least("travel_m", metrics["travel_m"], c.travel_min_m),
        at_most("lateral_drift_m", metrics["lateral_drift_m"], c.lateral_drift_max_m),
        at_most("heading_error_deg", metrics["heading_error_deg"], c.heading_error_max_deg),
        at_most("internal_force_rms_n", metrics["internal_force_rms_n"], 20.0),
    ]
    return metrics, checks


def plot(runs, path) -> None:
    """The adaptive team's path seen from above (the CoM, the leader's force as arrows), the
    leader's force (blue) and the load's height (orange) against time, and each robot's
    estimated share (solid) against what its grasp supports (dotted), adaptive and frozen."""
    plt = pyplot()
    by = {r.name: r for r in runs}
    run = by.get("adaptive", runs[0])
    wc = run.cfg.config.world
    traj = run.traj
    t, com, w = traj["t"], traj["load_com"], traj["leader_wrench"]
    fig = plt.figure(figsize=(13, 8), constrained_layout=True)
    grid = fig.add_gridspec(3, 2, width_ratios=[1, 1.5])
    top = fig.add_subplot(grid[:, 0])
    from_above(top, com, w)
    for x, mark in ((wc.leave_s, "v"), (wc.join_s, "^")):
        k = int(np.searchsorted(t, x))
        if k < len(t):
            top.plot(com[k, 0], 1000 * (com[k, 1] - com[0, 1]), mark, color="k", ms=8)
    top.set_title(
        "from above: the CoM (orange), the leader's force (blue);\n"
        f"robot {wc.leave_robot} leaves (▼), is asked back (▲)"
    )
    ax = fig.add_subplot(grid[0, 1])
    twin(ax, t, w[:, 0], 1000 * (com[:, 2] - com[0, 2]), "leader Fx (N)", "load height (mm)")
    ax.set_title("the leader's push, and the load's height: the drop when a helper leaves")
    panels = [fig.add_subplot(grid[1, 1], sharex=ax), fig.add_subplot(grid[2, 1], sharex=ax)]
    for axis, name in zip(panels, ("adaptive", "frozen")):
        r = by.get(name)
        if r is None:
            axis.set_visible(False)
            continue
        sh = shares(r)
        for i in range(sh["supported"].shape[1]):
            (line,) = axis.plot(sh["t"], sh["estimated"][:, i], lw=1.3, label=f"robot {i}")
            axis.plot(sh["t"], sh["supported"][:, i], color=line.get_color(), ls=":", lw=1.0)
        axis.set_ylabel("share (kg)")
        axis.set_title(f"{name}: each robot's estimate (solid), what its grasp supports (dotted)")
        axis.legend(fontsize=8, ncol=4, loc="upper left")
    for axis in (ax, *panels):
        for x, style in ((wc.leave_s, "--"), (wc.join_s, "-.")):
            axis.axvline(x, color="k", lw=0.8, ls=style)
    panels[-1].set_xlabel("time (s)")
    bases = "on mobile bases" if run.cfg.config.robot.mobile else "on fixed bases"
    fig.suptitle(
        f"leave_join: {run.cfg.robots} robots {bases}; robot {wc.leave_robot} lets go mid-carry and "
        "comes back, nobody told"
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)
