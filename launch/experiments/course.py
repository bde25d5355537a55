"""`course` and `course_fixed` (issue 28): one robot knows the course and leads the team along it
by force alone; the helpers know nothing of it, nor of the posts.

From ground truth (the load's reference point: its frame's origin, relative to where it
started), for checking only:
- `goal_error_m`, `goal_error_deg`: where the load ends against the course's last waypoint;
- `path_error_rms_m`, `path_error_max_m`: its distance (horizontal) from the course's polyline,
  from the leader's start to its arrival;
- `clearance_min_m`: the smallest gap between the load's footprint and any post (negative if
  they overlap), and `contact_force_peak_n` (the posts' force on the load; 0 N without a touch);
- `time_s` (from the course's start to the goal, first within its tolerances) against
  `length_time_s`, the straight segments' length at cruise speed;
- each helper's context switches against the leader's signals (`switches_at_signals`: from
  t_th after a signal's start to 1.5 s after its end; `switches_elsewhere`), with their times;
- the internal force, RMS and max, and the leader's own peak force and moment.
"""

from __future__ import annotations

import math

import numpy as np

from launch.experiments.checks import Check, at_least, at_most, exactly
from launch.experiments.collective import internal
from launch.experiments.geometry import rotation_from

SWITCH_WINDOW_S = 1.5  # s after a signal ends in which a helper's switch still counts as its answer


def course_points(run) -> np.ndarray:
    """(K, 4) the course's waypoints as x, y, yaw (rad), z, relative to the load's start."""
    return np.array(run.cfg.config.course.points)


def reference(run) -> tuple[np.ndarray, np.ndarray]:
    """The load's reference point relative to its start (T, 3, m, world axes) and its yaw
    change (T,, rad)."""
    pose = run.traj["load_pose"]
    yaw = rotation_from(pose[:, 3:], pose[0, 3:])[:, 2]
    return pose[:, :3] - pose[0, :3], yaw


def distance_to_polyline(p: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """(T,) horizontal distance of each point of `p` (T, 2) from the polyline `pts` (K, 2)."""
    best = np.full(len(p), np.inf)
    for a, b in zip(pts[:-1], pts[1:]):
        ab = b - a
        n2 = float(ab @ ab)
        s = np.zeros(len(p)) if n2 < 1e-12 else np.clip((p - a) @ ab / n2, 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(p - (a + s[:, None] * ab), axis=1))
    return best


def _corners(center: np.ndarray, half: np.ndarray, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    R = np.array([[c, -s], [s, c]])
    local = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * half
    return center + local @ R.T


def _inside(p: np.ndarray, poly: np.ndarray) -> bool:
    """Whether `p` lies in the convex polygon `poly` (counter-clockwise corners)."""
    for a, b in zip(poly, np.roll(poly, -1, axis=0)):
        if (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) < 0:
            return False
    return True


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    s = float(np.clip((p - a) @ ab / float(ab @ ab), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + s * ab)))


def polygon_gap(P: np.ndarray, Q: np.ndarray) -> float:
    """The gap (m) between two convex polygons; a negative value, their overlap's smallest
    corner depth, when they overlap."""
    overlap = [v for v in P if _inside(v, Q)] + [v for v in Q if _inside(v, P)]
    edges = lambda X: list(zip(X, np.roll(X, -1, axis=0)))  # noqa: E731
    if overlap:
        return -min(
            min(_segment_distance(v, a, b) for a, b in edges(Q if _inside(v, Q) else P)) for v in overlap
        )
    d = [_segment_distance(v, a, b) for v in P for a, b in edges(Q)]
    d += [_segment_distance(v, a, b) for v in Q for a, b in edges(P)]
    return min(d)


def clearance(run, every: int = 5) -> float:
    """The smallest gap (m) between the load's footprint and any post over the run."""
    from physics_server.build import build_world

    cfg = run.cfg.config
    posts = np.array(cfg.world.posts, dtype=float).reshape(-1, 2)
    if not len(posts):
        return float("inf")
    half = build_world(cfg).load_spec.half_size[:2]
    pose = run.traj["load_pose"]
    start = pose[0, :2]
    yaws = rotation_from(pose[:, 3:], np.array([1.0, 0, 0, 0]))[:, 2]
    squares = [_corners(start + q, np.full(2, cfg.world.post_half_m), 0.0) for q in posts]
    return min(
        polygon_gap(_corners(pose[k, :2], half, float(yaws[k])), sq)
        for k in range(0, len(pose), every)
        for sq in squares
    )


def leader_report(run) -> dict:
    """The leader's own account (its signals, its peak push): the leader robot's stats, or the
    server's for the external course leader."""
    team = run.cfg.config.team
    if team.leader == "external":
        return dict(run.server.get("course", {}))
    leader: dict = next((a for a in run.agents if a.get("id") == team.leader_robot), {})
    return dict(leader.get("course", {}))


def switch_report(run) -> tuple[list[dict], int, int, int]:
    """Each helper's switches against the leader's signals: (rows, switches at a signal,
    switches elsewhere, helpers that missed a signal)."""
    t_th = run.cfg.config.agent.switch.t_th
    end = run.cfg.config.course.signal_s + SWITCH_WINDOW_S  # from a signal's start
    signals = [s["t"] for s in leader_report(run).get("signals", [])]
    lead = run.cfg.config.team.leader_robot if run.cfg.config.team.leader == "robot" else -1
    rows, at, elsewhere, missed = [], 0, 0, 0
    for a in run.agents:
        if a.get("id") == lead or a.get("lost"):
            continue
        times = [s["t"] for s in a.get("switches", [])]
        matched = [any(s + t_th <= t <= s + end for t in times) for s in signals]
        near = [t for t in times if any(s + t_th <= t <= s + end for s in signals)]
        at += len(near)
        elsewhere += len(times) - len(near)
        missed += matched.count(False)
        rows.append({"robot": a.get("id"), "switches": times, "signals": signals})
    return rows, at, elsewhere, missed


def evaluate(runs) -> tuple[dict, list[Check]]:
    run = runs[0]
    cfg = run.cfg.config
    course = cfg.course
    t = run.traj["t"]
    p, yaw = reference(run)
    pts = course_points(run)
    start = course.start_s
    goal = pts[-1]
    pos_err = np.linalg.norm(p[:, :2] - goal[:2], axis=1)
    yaw_err = np.degrees(np.abs((yaw - goal[2] + math.pi) % (2 * math.pi) - math.pi))
    at_goal = (pos_err <= course.goal_tol_m) & (yaw_err <= course.goal_tol_deg) & (t >= start)
    k_goal = int(np.argmax(at_goal)) if at_goal.any() else len(t) - 1
    span = (t >= start) & (np.arange(len(t)) <= k_goal)
    path = distance_to_polyline(p[span, :2], pts[:, :2])
    rows, at, elsewhere, missed = switch_report(run)
    lead = leader_report(run)
    peak = run.traj["leader_wrench"]
    contact = np.linalg.norm(run.traj["contact_force"], axis=1)
    metrics = {
        "reached": float(at_goal.any()),
        "goal_error_m": float(pos_err[-1]),
        "goal_error_deg": float(yaw_err[-1]),
        "path_error_rms_m": float(np.sqrt(np.mean(path**2))) if len(path) else float("nan"),
        "path_error_max_m": float(path.max()) if len(path) else float("nan"),
        "contact_force_peak_n": float(
            run.server.get("post_force_peak_n", contact.max() if len(contact) else 0.0)
        ),
        "time_s": float(t[k_goal] - start) if at_goal.any() else float("inf"),
        "length_time_s": course.length_m / course.cruise_speed,
        "time_ratio": (float(t[k_goal] - start) if at_goal.any() else float("inf"))
        / (course.length_m / course.cruise_speed),
        "signals": float(len(rows[0]["signals"]) if rows else 0),
        "switches_at_signals": float(at),
        "switches_elsewhere": float(elsewhere),
        "helpers_missing_a_signal": float(missed),
        **internal(run, start, float(t[k_goal])),
        "leader_peak_force_n": float(lead.get("peak_force_n", np.linalg.norm(peak[:, :3], axis=1).max())),
        "leader_peak_torque_nm": float(lead.get("peak_torque_nm", np.linalg.norm(peak[:, 3:], axis=1).max())),
    }
    if cfg.world.posts:  # the gap to the nearest post, where there are posts
        metrics["clearance_min_m"] = clearance(run)
    limits = cfg.leader
    checks = [
        exactly("reached", metrics["reached"], 1),
        at_most("goal_error_m", metrics["goal_error_m"], course.goal_tol_m),
        at_most("goal_error_deg", metrics["goal_error_deg"], course.goal_tol_deg),
        at_most("path_error_max_m", metrics["path_error_max_m"], run.cfg.checks.path_error_max_m),
        *([at_least("clearance_min_m", metrics["clearance_min_m"], 1e-6)] if cfg.world.posts else []),
        at_most("time_ratio", metrics["time_ratio"], run.cfg.checks.time_ratio_max),
        exactly("helpers_missing_a_signal", metrics["helpers_missing_a_signal"], 0),
        exactly("switches_elsewhere", metrics["switches_elsewhere"], 0),
        at_most("leader_peak_force_n", metrics["leader_peak_force_n"], limits.max_force),
        at_most("leader_peak_torque_nm", metrics["leader_peak_torque_nm"], limits.max_torque),
    ]
    return metrics, checks


def plot(runs, path) -> None:
    """The course from above: the posts (blue squares), the course (dashed), the load's path
    (orange), where the leader signalled (red) and the goal's tolerance; against time, the
    load's speed and yaw, with the signals and each helper's switches marked."""
    from matplotlib.patches import Circle, Rectangle

    from launch.experiments.plotting import BLUE, ORANGE, pyplot

    run = runs[0]
    cfg = run.cfg.config
    t = run.traj["t"]
    p, yaw = reference(run)
    pts = course_points(run)
    rows, *_ = switch_report(run)
    signals = rows[0]["signals"] if rows else []
    plt = pyplot()
    fig = plt.figure(figsize=(12, 6.5), constrained_layout=True)
    grid = fig.add_gridspec(2, 2, width_ratios=[1.2, 1])
    top = fig.add_subplot(grid[:, 0])
    h = cfg.world.post_half_m
    for x, y in np.array(cfg.world.posts, dtype=float).reshape(-1, 2):
        top.add_patch(Rectangle((x - h, y - h), 2 * h, 2 * h, color=BLUE))
    top.plot(pts[:, 0], pts[:, 1], "k--", lw=1.0, label="the course (the leader's alone)")
    top.plot(p[:, 0], p[:, 1], color=ORANGE, lw=1.8, label="the load's reference point")
    for s in signals:
        k = int(np.searchsorted(t, s))
        top.plot(p[k, 0], p[k, 1], "o", color="red", ms=7)
    top.add_patch(Circle(tuple(pts[-1, :2]), cfg.course.goal_tol_m, fill=False, color="green"))
    top.set_aspect("equal")
    top.set_xlabel("x (m, from the start)")
    top.set_ylabel("y (m)")
    top.legend(loc="best", fontsize=8)
    top.set_title("from above: posts, course, path; red: the leader's signals")
    speed = fig.add_subplot(grid[0, 1])
    speed.plot(t, np.linalg.norm(run.traj["load_twist"][:, :2], axis=1), color=ORANGE)
    speed.set_ylabel("load speed (m/s)")
    turn = fig.add_subplot(grid[1, 1], sharex=speed)
    turn.plot(t, np.degrees(yaw), color=ORANGE)
    turn.set_ylabel("load yaw (deg)")
    turn.set_xlabel("t (s)")
    for ax in (speed, turn):
        for s in signals:
            ax.axvline(s, color="red", lw=1.0)
        for r in rows:
            for ts in r["switches"]:
                ax.axvline(ts, color="grey", ls=":", lw=1.0)
    n = cfg.robots.count
    fig.suptitle(
        f"course: robot {cfg.team.leader_robot} of {n} leads ({cfg.team.leader}); grey: the helpers' switches"
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)
