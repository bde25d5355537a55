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
from launch.experiments.plotting import ORANGE, pyplot, twin
from launch.scenarios.scenario import event_duration, event_ramp

CONTACT_N = 1.0  # N: a post force above this is a contact
BEFORE_S = 0.1  # s: the speed at contact is the mean over this long before it
SPEED = (0.15, 0.25)  # m/s: "about 0.2 m/s"
PUSH_AFTER = (0.7, 1.3)  # s: "keeps pushing for 1 s"
OTHER_COLOURS = ("#777777", "#9467bd")  # the free and amplify teams in the figure


def _push(run) -> dict:
    """The leader's push into the post: when it starts and ends, and its ramp (s)."""
    ev = min(run.cfg.script, key=lambda e: e["t"])
    t = float(ev["t"])
    return {"t": t, "end": t + event_duration(ev), "ramp": event_ramp(ev)}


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
                "speed_at_contact_mps contact_force_peak_n internal_force_max_n torque_step_max_nm "
                "limit_clamps agent_limit_clamps agent_rate_clamps context_switches drift_after_release_m"
            ).split()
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
    """The leader's force (blue) and the post's force on the load (orange), the load's travel,
    and the largest per-tick torque step of each robot, for the decoupled team; the free and
    amplify teams dashed (grey, purple). The post's force is on a log scale above 10 N: the free
    team's impact is several times the decoupled one's."""
    plt = pyplot()
    by = {r.name: r for r in runs}
    run = by.get("decoupled", runs[0])
    push = _push(run)
    m = measure(run)
    tr = run.traj
    t = tr["t"]
    fig, axes = plt.subplots(3, 1, figsize=(10, 8.5), sharex=True, constrained_layout=True)
    post = np.linalg.norm(tr["contact_force"], axis=1)
    ax2 = twin(axes[0], t, tr["leader_wrench"][:, 0], post, "leader Fx (N)", "post force on the load (N)")
    axes[1].plot(t, tr["load_com"][:, 0] - tr["load_com"][0, 0], color=ORANGE, lw=1.5, label=run.name)
    others = [r for r in by.values() if r is not run]
    for r, colour in zip(others, OTHER_COLOURS):
        o = r.traj
        style = {"ls": "--", "lw": 1.0, "color": colour}
        ax2.plot(o["t"], np.linalg.norm(o["contact_force"], axis=1), label=r.name, **style)
        axes[1].plot(o["t"], o["load_com"][:, 0] - o["load_com"][0, 0], label=r.name, **style)
        axes[2].plot(o["t"], o["cmd_step"].max(axis=1), label=f"{r.name} (largest)", **style)
    ax2.set_yscale("symlog", linthresh=10.0)
    if others:
        ax2.legend(fontsize=8, loc="upper right")
    for i in range(tr["cmd_step"].shape[1]):
        axes[2].plot(t, tr["cmd_step"][:, i], lw=0.9, color=ORANGE, alpha=0.4 + 0.6 / (i + 1))
    axes[2].axhline(run.cfg.checks.torque_step_max_nm, color="r", lw=0.8, ls=":")
    for ax in axes:
        ax.axvline(push["end"], color="k", lw=0.8, ls="--")
        if np.isfinite(m["contact_time_s"]):
            ax.axvline(m["contact_time_s"], color="k", lw=0.8, ls=":")
    axes[0].set_title(
        f"contact at {m['speed_at_contact_mps']:.2f} m/s (dotted line), the leader lets go (dashed); "
        f"peak {m['contact_force_peak_n']:.0f} N at the tick rate (samples: 100 Hz)"
    )
    axes[1].set_ylabel("load x (m)")
    axes[1].legend(fontsize=8, loc="upper left")
    axes[1].set_title(
        f"drift after the release {1000 * m['drift_after_release_m']:.2f} mm; "
        f"{m['context_switches']} context switches"
    )
    axes[2].set_ylabel("torque step (N·m)")
    axes[2].set_title("largest commanded torque change per tick: each decoupled robot (orange), 1 N·m (red)")
    axes[2].legend(fontsize=8, loc="upper left")
    axes[2].set_xlabel("time (s)")
    bases = "on mobile bases" if run.cfg.config.robot.mobile else "on fixed bases"
    fig.suptitle(f"bump: {run.cfg.robots} robots {bases} carry the beam into a post")
    fig.savefig(path, dpi=110)
    plt.close(fig)
