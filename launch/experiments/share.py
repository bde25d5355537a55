"""`share`: N robots take over a load of unknown mass, each estimating its own share.

Ground truth (for checking only): the vertical force each robot's wrist actually carries, minus
its hand, from the noise-free sensor readings. Reported at the end (mean over the last 0.2 s):
`share_sum_error_frac` (Σ m̂_i against the true mass), `share_error_max_frac` (each m̂_i against
what its robot supports); `settle_time_s` from the moment the support starts to drop until both
stay inside 5 %; `load_drop_max_m`; `max_torque_step_nm` (commanded, per tick).
"""

from __future__ import annotations

import numpy as np

from launch.experiments.checks import Check, at_most
from launch.experiments.collective import estimated_shares
from launch.experiments.plotting import pyplot

BOUND = 0.05


def shares(run) -> dict:
    t = run.traj["t"]
    supported = run.traj["ft_world"][:, :, 2] / 9.81 - run.traj["hand_mass"]
    return {"t": t, "supported": supported, "estimated": estimated_shares(run)}


def evaluate(runs) -> tuple[dict, list[Check]]:
    run = runs[0]
    s, cfg = shares(run), run.cfg
    t, sup, est = s["t"], s["supported"], s["estimated"]
    mass = cfg.config.load_mass
    end = t >= t[-1] - 0.2
    sum_err = abs(est[end].sum(axis=1).mean() - mass) / mass
    each_err = np.abs(est[end].mean(axis=0) - sup[end].mean(axis=0)) / np.maximum(sup[end].mean(axis=0), 1e-3)
    err_t = np.maximum(
        np.abs(est.sum(axis=1) - mass) / mass, (np.abs(est - sup) / np.maximum(sup, 1e-3)).max(axis=1)
    )
    t0 = cfg.config.world.support_lower_s
    bad = np.flatnonzero((err_t > BOUND) & (t >= t0))
    settle = (
        float(t[bad[-1] + 1] - t0)
        if len(bad) and bad[-1] + 1 < len(t)
        else (0.0 if not len(bad) else float("inf"))
    )
    z = run.traj["load_pose"][:, 2]
    metrics = {
        "share_sum_error_frac": float(sum_err),
        "share_error_max_frac": float(each_err.max()),
        "settle_time_s": settle,
        "load_drop_max_m": float(z[0] - z.min()),
        "load_final_offset_m": float(abs(z[-1] - z[0])),
        "max_torque_step_nm": float(run.traj["cmd_step"].max()),
    }
    c = cfg.checks
    checks = [
        at_most("share_sum_error_frac", metrics["share_sum_error_frac"], BOUND),
        at_most("share_error_max_frac", metrics["share_error_max_frac"], BOUND),
        at_most("settle_time_s", settle, c.converge_max_s),
        # the rate limiter's own bound, to its rounding
        at_most("max_torque_step_nm", metrics["max_torque_step_nm"], c.torque_step_max_nm, rel=1e-9),
    ]
    return metrics, checks


def plot(runs, path) -> None:
    plt = pyplot()
    run = runs[0]
    s = shares(run)
    fig, ax = plt.subplots(figsize=(9, 4.5), constrained_layout=True)
    for i in range(s["supported"].shape[1]):
        (line,) = ax.plot(s["t"], s["estimated"][:, i], lw=1.3, label=f"robot {i} estimate")
        ax.plot(s["t"], s["supported"][:, i], color=line.get_color(), ls=":", lw=1.0)
    ax.axvline(run.cfg.config.world.grasp_close_s, color="k", lw=0.8, ls="--")
    ax.axvline(run.cfg.config.world.support_lower_s, color="k", lw=0.8, ls="-.")
    ax.set_xlabel("time (s): grasps close (--), support lowered (-.)")
    ax.set_ylabel("share (kg): estimated (solid), supported (dotted)")
    ax.set_title(f"share: {len(run.agents)} robots take over {run.cfg.config.load_mass:g} kg")
    if s["supported"].shape[1] <= 8:
        ax.legend(fontsize=8, ncol=2)
    fig.savefig(path, dpi=110)
    plt.close(fig)
