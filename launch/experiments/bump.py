"""`bump` (issue 15): the team carries the beam at about 0.2 m/s into a fixed post; the leader
keeps pushing for about a second after the contact, then lets go.

A bump is a transient the team must ride out: no context switch (it is not a leader's signal),
no stop, no torque step beyond the limit, and once the leader lets go the load stays where the
post left it. Ground truth, for checking only:

- `contact_time_s`: when the post's force on the load first exceeds `CONTACT_N`;
- `speed_at_contact_mps`: the load's horizontal speed just before it;
- `push_after_contact_s`: from the contact until the leader starts letting go;
- `contact_force_peak_n`: the largest force of the post on the load, over every tick (the
  server's `post_force_peak_n`: an impact may fall between two samples);
- `internal_force_max_n`: the largest internal (squeezing) force, from the push on;
- `torque_step_max_nm`: the largest per-tick change of any robot's commanded torque, from the
  push on (the server's `cmd_step`);
- `limit_clamps`, `rate_clamps`: the server's torque-limit and torque-rate clamps, and
  `agent_limit_clamps`, `agent_rate_clamps` the agents' own (each agent limits its command
  before it is sent; the first ticks' rate clamps, as the command ramps up from the brakes'
  release, are counted in every scenario); `slew_clamps`: the ticks at which an agent's law
  followed its wrench estimate at its slew limit (agents/controller.py), summed over agents;
- `context_switches`: every agent's switches;
- `drift_after_release_m`: the load's largest displacement from where it was once the leader's
  release ramp has ended, until the end.

The `free` and `amplify` teams run the same bump, measured and not checked (`_free`,
`_amplify` suffixes): what a team without the decoupled law does when its load hits something.
"""

from __future__ import annotations

import numpy as np

from launch.experiments.checks import Check, at_least, at_most, exactly, within
from launch.experiments.collective import internal
from launch.experiments.plotting import pyplot

CONTACT_N = 1.0  # N: a post force above this is a contact
BEFORE_S = 0.1  # s: the speed at contact is the mean over this long before it
SPEED = (0.15, 0.25)  # m/s: "about 0.2 m/s"
PUSH_AFTER = (0.7, 1.3)  # s: "keeps pushing for 1 s"


def _push(run) -> dict:
    ev = sorted(run.cfg.script, key=lambda e: e["t"])[0]
    ramp = float(ev.get("ramp", 0.0))
    return {"t": float(ev["t"]), "end": float(ev["t"] + ev["duration"]), "ramp": ramp}


def measure(run) -> dict:
    """The bump's figures for one run (any team)."""
    traj = run.traj
    t, com = traj["t"], traj["load_com"]
    push = _push(run)
    force = np.linalg.norm(traj["contact_force"], axis=1)
    touching = np.flatnonzero(force > CONTACT_N)
    t_contact = float(t[touching[0]]) if len(touching) else float("inf")
    before = (t >= t_contact - BEFORE_S) & (t < t_contact)
    speed = float(np.linalg.norm(traj["load_twist"][before, :2], axis=1).mean()) if before.any() else 0.0
    on = t >= push["t"]
    released = push["end"] + push["ramp"]
    after = t >= released
    drift = np.linalg.norm(com[after] - com[after][0], axis=1).max() if after.any() else float("inf")
    server = run.server
    return {
        "contact_time_s": t_contact,
        "speed_at_contact_mps": speed,
        "push_after_contact_s": push["end"] - t_contact,
        "contact_force_peak_n": float(server.get("post_force_peak_n", force.max() if len(force) else 0.0)),
        "internal_force_max_n": internal(run, push["t"], float(t[-1]))["internal_force_max_n"],
        "torque_step_max_nm": float(traj["cmd_step"][on].max()) if on.any() else 0.0,
        "limit_clamps": int(server.get("limit_clamps", 0)),
        "rate_clamps": int(server.get("rate_clamps", 0)),
        "agent_limit_clamps": sum(int(a.get("limit_clamps", 0)) for a in run.agents),
        "agent_rate_clamps": sum(int(a.get("rate_clamps", 0)) for a in run.agents),
        "slew_clamps": sum(int(a.get("slew_clamps", 0)) for a in run.agents),
        "context_switches": sum(len(a.get("switches", [])) for a in run.agents),
        "drift_after_release_m": float(drift),
    }


def evaluate(runs) -> tuple[dict, list[Check]]:
    by = {r.name: r for r in runs}
    run = by.get("decoupled", runs[0])
    metrics = measure(run)
    for name in ("free", "amplify"):
        if name in by:
            m = measure(by[name])
            keys = (
                "speed_at_contact_mps",
                "contact_force_peak_n",
                "internal_force_max_n",
                "torque_step_max_nm",
                "limit_clamps",
                "agent_limit_clamps",
                "agent_rate_clamps",
                "context_switches",
                "drift_after_release_m",
            )
            metrics.update({f"{k}_{name}": m[k] for k in keys})
    c = run.cfg.checks
    checks = [
        at_least("contact_force_peak_n", metrics["contact_force_peak_n"], CONTACT_N * 5),
        within("speed_at_contact_mps", metrics["speed_at_contact_mps"], *SPEED),
        within("push_after_contact_s", metrics["push_after_contact_s"], *PUSH_AFTER),
        exactly("context_switches", metrics["context_switches"], 0),
        at_most("torque_step_max_nm", metrics["torque_step_max_nm"], c.torque_step_max_nm),
        at_most("drift_after_release_m", metrics["drift_after_release_m"], c.bump_drift_max_m),
    ]
    return metrics, checks


def plot(runs, path) -> None:
    plt = pyplot()
    by = {r.name: r for r in runs}
    run = by.get("decoupled", runs[0])
    push = _push(run)
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True, constrained_layout=True)
    for name, r in by.items():
        tr = r.traj
        axes[0].plot(tr["t"], np.linalg.norm(tr["contact_force"], axis=1), lw=1.2, label=name)
        axes[1].plot(tr["t"], tr["load_com"][:, 0] - tr["load_com"][0, 0], lw=1.2, label=name)
    tr = run.traj
    for i in range(tr["cmd_step"].shape[1]):
        axes[2].plot(tr["t"], tr["cmd_step"][:, i], lw=0.9, label=f"robot {i}")
    axes[2].axhline(run.cfg.checks.torque_step_max_nm, color="r", lw=0.8, ls=":")
    m = measure(run)
    for ax in axes:
        ax.axvline(push["end"], color="k", lw=0.8, ls="--")
        if np.isfinite(m["contact_time_s"]):
            ax.axvline(m["contact_time_s"], color="k", lw=0.8, ls=":")
    axes[0].set_ylabel("post force (N)")
    axes[0].set_title(
        f"bump: contact at {m['speed_at_contact_mps']:.2f} m/s (:), the leader lets go (--); "
        f"{m['context_switches']} switches"
    )
    axes[1].set_ylabel("load x (m)")
    axes[2].set_ylabel("torque step (N·m)")
    axes[2].set_title("decoupled team: largest commanded torque change per tick, each robot")
    axes[2].set_xlabel("time (s)")
    for ax in axes:
        ax.legend(fontsize=8, ncol=4)
    fig.savefig(path, dpi=110)
    plt.close(fig)
