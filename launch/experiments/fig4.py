"""`fig4` (paper §6.2, eq. 14): the key task, with distractors and a force-signalled switch.

Reported: `switch_delay_s` from the onset of the real signal, `false_switches` (any switch other
than the one the signal causes), `roll_rejected_max_deg` (roll while still in d0),
`max_torque_step_nm` (the largest per-tick change of any commanded torque within ±0.5 s of the
switch, as the server received it), and `key_turn_deg` (the roll after the switch).
"""

from __future__ import annotations

import numpy as np

from launch.experiments.checks import Check, at_least, at_most, exactly, within
from launch.experiments.geometry import displacement, index_at
from launch.experiments.plotting import NULL, TASK, pyplot, shade, twin


def analyse(run) -> dict:
    t, pose = run.traj["t"], run.traj["load_pose"]
    script = run.cfg.script
    signal = next(ev for ev in script if ev.get("label") == "signal")
    first_roll = min(ev["t"] for ev in script if abs(ev.get("torque", [0, 0, 0])[0]) > 0)
    switches = run.agents[0]["switches"]
    true = [s for s in switches if s["t"] >= signal["t"]][:1]
    t_switch = true[0]["t"] if true else None
    roll = displacement(pose, index_at(t, first_roll - 0.01))[:, 3]
    in_d0 = (t >= first_roll) & (t < (t_switch if t_switch is not None else t[-1]))
    after = t >= (t_switch if t_switch is not None else t[-1])
    window = np.abs(t - (t_switch if t_switch is not None else -10)) <= 0.5
    return {
        "t": t,
        "roll": roll,
        "signal": signal,
        "t_switch": t_switch,
        "switches": switches,
        "false": len(switches) - len(true),
        "roll_rejected": float(np.degrees(np.abs(roll[in_d0]).max())) if in_d0.any() else 0.0,
        "key_turn": float(np.degrees(roll[after].max() - roll[after][0])) if after.any() else 0.0,
        "step": float(run.traj["cmd_step"][window, 0].max()) if window.any() else 0.0,
    }


def evaluate(runs) -> tuple[dict, list[Check]]:
    run = runs[0]
    a, c = analyse(run), run.cfg.checks
    delay = a["t_switch"] - a["signal"]["t"] if a["t_switch"] is not None else float("inf")
    metrics = {
        "switch_delay_s": delay,
        "false_switches": a["false"],
        "robots_switched": int(a["t_switch"] is not None),
        "roll_rejected_max_deg": a["roll_rejected"],
        "max_torque_step_nm": a["step"],
        "key_turn_deg": a["key_turn"],
    }
    t_th = run.cfg.config.agent.switch.t_th
    checks = [
        exactly("switched", metrics["robots_switched"], 1),
        within("switch_delay_s", delay, t_th, t_th + 0.5),
        exactly("false_switches", a["false"], 0),
        at_most("roll_rejected_max_deg", a["roll_rejected"], c.roll_rejected_max_deg),
        # the rate limiter's own bound, to its rounding
        at_most("max_torque_step_nm", a["step"], c.torque_step_max_nm, rel=1e-9),
        at_least("key_turn_deg", a["key_turn"], c.key_turn_min_deg),
    ]
    return metrics, checks


def plot(runs, path) -> None:
    run = runs[0]
    a = analyse(run)
    plt = pyplot()
    t, wrench, pose = a["t"], run.traj["leader_wrench"], run.traj["load_pose"]
    fig, axes = plt.subplots(3, 1, figsize=(11, 8), constrained_layout=True, sharex=True)
    end = a["t_switch"] if a["t_switch"] is not None else t[-1]
    disp = displacement(pose, 0)
    d0, d1 = run.cfg.config.agent.switch.contexts[:2]
    for ax, (j, name, unit) in zip(axes, ((3, "roll", "N·m"), (0, "x", "N"), (2, "z", "N"))):
        shade(ax, [(t[0], end)], TASK if d0[j] == "1" else NULL)
        shade(ax, [(end, t[-1])], TASK if d1[j] == "1" else NULL)
        scale, runit = (np.degrees, "°") if j >= 3 else ((lambda x: 1000 * x), "mm")
        twin(ax, t, wrench[:, j], scale(disp[:, j]), f"{name} wrench ({unit})", f"{name} ({runit})")
        if a["t_switch"] is not None:
            ax.axvline(a["t_switch"], color="k", lw=0.8, ls="--")
    axes[0].set_title(
        f"roll: distractors rejected ({a['false']} false switches), switch "
        f"{a['t_switch'] - a['signal']['t']:.2f} s after the signal, then a "
        f"{a['key_turn']:.0f}° turn"
        if a["t_switch"]
        else "no switch"
    )
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(
        f"fig4: the key task, d0 = {d0} (insert) → d1 = {d1} (turn); green: followed, grey: rejected"
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)
