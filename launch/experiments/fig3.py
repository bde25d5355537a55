"""`fig3` (paper Fig. 3, §6.1): roll under a human-like wrench, decoupled against free.

The same wrench runs on both variants until the load has turned 90° (or 10 s). Reported: the
roll reached, and the largest y/z translation of the held object's centre (the controlled
point) until then.
"""

from __future__ import annotations

import numpy as np

from launch.experiments.checks import Check, at_least, at_most
from launch.experiments.geometry import displacement, index_at
from launch.experiments.plotting import BLUE, ORANGE, TASK, pyplot, shade


def roll_run(run) -> dict:
    t, pose, wrench = run.traj["t"], run.traj["load_pose"], run.traj["leader_wrench"]
    push = run.cfg.script[0]
    i0 = index_at(t, push["t"] - 0.01)
    active = np.flatnonzero(np.abs(wrench[:, 3]) > 1e-9)
    i1 = int(active[-1]) if len(active) else len(t) - 1  # the leader lets go (90° or time out)
    disp = displacement(pose[i0 : i1 + 1], 0)
    return {
        "t": t[i0 : i1 + 1],
        "roll": disp[:, 3],
        "offaxis": np.linalg.norm(disp[:, 1:3], axis=1),
        "wrench": wrench[i0 : i1 + 1],
    }


def evaluate(runs) -> tuple[dict, list[Check]]:
    by = {r.name: roll_run(r) for r in runs}
    c = runs[0].cfg.checks
    dec, free = by["decoupled"], by["free"]
    metrics = {
        "roll_decoupled_deg": float(np.degrees(dec["roll"].max())),
        "roll_free_deg": float(np.degrees(free["roll"].max())),
        "offaxis_decoupled_m": float(dec["offaxis"].max()),
        "offaxis_free_m": float(free["offaxis"].max()),
        "roll_time_decoupled_s": float(dec["t"][-1] - dec["t"][0]),
    }
    ratio = metrics["offaxis_decoupled_m"] / max(metrics["offaxis_free_m"], 1e-12)
    metrics["offaxis_ratio"] = ratio
    checks = [
        at_least("roll_decoupled_deg", metrics["roll_decoupled_deg"], c.roll_min_deg),
        at_most("offaxis_decoupled_m", metrics["offaxis_decoupled_m"], c.offaxis_max_m),
        at_most("offaxis_ratio", ratio, c.offaxis_ratio_max),
    ]
    return metrics, checks


def plot(runs, path) -> None:
    plt = pyplot()
    fig, axes = plt.subplots(2, len(runs), figsize=(11, 6.5), constrained_layout=True, squeeze=False)
    for col, run in enumerate(runs):
        r = roll_run(run)
        top, bottom = axes[0, col], axes[1, col]
        shade(top, [(r["t"][0], r["t"][-1])], TASK)
        top.plot(r["t"], r["wrench"][:, 3], color=BLUE, label="roll torque (N·m)")
        top.plot(r["t"], r["wrench"][:, 1], color=BLUE, ls="--", lw=0.8, label="y force (N)")
        top.plot(r["t"], r["wrench"][:, 2], color=BLUE, ls=":", lw=0.8, label="z force (N)")
        ax2 = top.twinx()
        ax2.plot(r["t"], np.degrees(r["roll"]), color=ORANGE, label="roll (°)")
        ax2.set_ylabel("roll (°)", color=ORANGE)
        top.set_ylabel("leader wrench")
        top.legend(loc="upper left", fontsize=8)
        top.set_title(f"{run.name}: {np.degrees(r['roll'].max()):.0f}° of roll")
        bottom.plot(r["t"], 1000 * r["offaxis"], color=ORANGE)
        bottom.set_ylabel("y/z translation of the object (mm)", color=ORANGE)
        bottom.set_xlabel("time (s)")
        bottom.set_title(f"largest off-axis motion {1000 * r['offaxis'].max():.1f} mm")
    fig.suptitle("fig3: a 90° roll, decoupled (d = 000110) against a free-floating arm")
    fig.savefig(path, dpi=110)
    plt.close(fig)
