"""`fig2` (paper Fig. 2, §6.1): pushes along rejected axes return, along followed axes stay.

For each push: the peak displacement along (or about) the pushed axis, and the fraction still
there 2 s after release. `follow_to_reject_ratio` is the smaller of yaw-vs-pitch (rad/N·m) and
y-vs-z (m/N) displacement per unit wrench; `cross_drift_max_*` is the largest displacement of the
followed coordinates (x, y, yaw) left by the rejected pushes, 2 s after release.
"""

from __future__ import annotations

import numpy as np

from launch.experiments.checks import Check, at_least, at_most
from launch.experiments.geometry import displacement, index_at
from launch.experiments.plotting import NULL, TASK, pyplot, shade, twin
from launch.scenarios.scenario import Scenario, event_ramp

AXES = ("x", "y", "z", "roll", "pitch", "yaw")
UNITS = ("m", "m", "m", "rad", "rad", "rad")
SETTLE = 2.0


def pushes(cfg: Scenario) -> list[dict]:
    """Each scripted push with its axis (the largest wrench component) and its time window."""
    out = []
    for ev in cfg.script:
        w = np.concatenate([ev.get("force", [0, 0, 0]), ev.get("torque", [0, 0, 0])])
        axis = int(np.argmax(np.abs(w)))
        ramp = event_ramp(ev)
        out.append(
            {
                "axis": axis,
                "name": AXES[axis],
                "magnitude": float(abs(w[axis])),
                "start": ev["t"],
                "released": ev["t"] + ev["duration"] + ramp,
            }
        )
    return out


def analyse(run) -> dict:
    t, pose = run.traj["t"], run.traj["load_pose"]
    d = np.array([float(c) for c in run.cfg.config.agent.switch.contexts[0]])
    result = {}
    for p in pushes(run.cfg):
        i0, i1 = index_at(t, p["start"] - 0.01), index_at(t, p["released"] + SETTLE)
        disp = displacement(pose[i0 : i1 + 1], 0)
        along = disp[:, p["axis"]]
        peak = float(np.abs(along).max())
        result[p["name"]] = {
            "followed": bool(d[p["axis"]]),
            "peak": peak,
            "per_unit": peak / p["magnitude"],
            "remaining": float(abs(along[-1]) / peak) if peak > 0 else 0.0,
            "cross_m": float(np.linalg.norm(disp[-1, :2])),
            "cross_rad": float(abs(disp[-1, 5])),
        }
    return result


def evaluate(runs) -> tuple[dict, list[Check]]:
    run = runs[0]
    c = run.cfg.checks
    res = analyse(run)
    metrics, checks = {}, []
    for name, r in res.items():
        metrics[f"{name}_peak_{UNITS[AXES.index(name)]}"] = r["peak"]
        metrics[f"{name}_remaining_frac"] = r["remaining"]
        if r["followed"]:
            checks.append(at_least(f"{name}_remaining_frac", r["remaining"], c.remain_followed_min))
        else:
            checks.append(at_most(f"{name}_remaining_frac", r["remaining"], c.remain_rejected_max))
    ratio = min(
        res["yaw"]["per_unit"] / res["pitch"]["per_unit"], res["y"]["per_unit"] / res["z"]["per_unit"]
    )
    rejected = [r for r in res.values() if not r["followed"]]
    metrics["follow_to_reject_ratio"] = ratio
    metrics["cross_drift_max_m"] = max(r["cross_m"] for r in rejected)
    metrics["cross_drift_max_rad"] = max(r["cross_rad"] for r in rejected)
    metrics.update(estimate_error(run))
    checks += [
        at_least("follow_to_reject_ratio", ratio, c.ratio_min),
        at_most("cross_drift_max_m", metrics["cross_drift_max_m"], c.cross_drift_max_m),
        at_most("cross_drift_max_rad", metrics["cross_drift_max_rad"], c.cross_drift_max_rad),
    ]
    return metrics, checks


def estimate_error(run) -> dict:
    """RMS error of the agent's guiding-wrench estimate against the leader's true wrench, over
    the pushes. One robot holds the load at its centre, standing at the world origin, so the
    leader's wrench about the load's CoM is the wrench at the TCP in the robot's base frame."""
    est = run.agents[0]["logs"]["wrench"]
    if not len(est):
        return {}
    t, truth = run.traj["t"], run.traj["leader_wrench"]
    idx = np.clip(np.searchsorted(t, est[:, 0] - 1e-9), 0, len(t) - 1)
    err = est[:, 1:] - truth[idx]
    active = np.linalg.norm(truth[idx], axis=1) > 0
    err = err[active]
    return {
        "estimate_rms_force_n": float(np.sqrt((err[:, :3] ** 2).sum(1).mean())),
        "estimate_rms_torque_nm": float(np.sqrt((err[:, 3:] ** 2).sum(1).mean())),
    }


def plot(runs, path) -> None:
    """Like the paper's Fig. 2: left the rejected (null) pushes, right the followed (task) ones."""
    run = runs[0]
    plt = pyplot()
    t, pose, wrench = run.traj["t"], run.traj["load_pose"], run.traj["leader_wrench"]
    res = analyse(run)
    order = sorted(pushes(run.cfg), key=lambda p: (res[p["name"]]["followed"], p["axis"] % 3))
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), constrained_layout=True)
    for ax, p in zip(axes.T.ravel(), order):
        i0, i1 = index_at(t, p["start"] - 0.3), index_at(t, p["released"] + SETTLE)
        span = slice(i0, i1 + 1)
        name, axis = p["name"], p["axis"]
        disp = displacement(pose[span], 0)[:, axis]
        unit = "N·m" if axis >= 3 else "N"
        followed = res[name]["followed"]
        shade(ax, [(t[i0], t[i1])], TASK if followed else NULL)
        twin(ax, t[span], wrench[span, axis], disp, f"{name} wrench ({unit})", f"{name} ({UNITS[axis]})")
        ax.set_title(
            f"{name} push: {'followed (task)' if followed else 'rejected (null)'}"
            f", {100 * res[name]['remaining']:.0f} % remains after 2 s"
        )
        ax.set_xlabel("time (s)")
    fig.suptitle("fig2: decoupled controller, d = " + run.cfg.config.agent.switch.contexts[0])
    fig.savefig(path, dpi=110)
    plt.close(fig)
