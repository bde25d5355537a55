"""Each scenario kind's metrics, checks and figure, computed from ground truth after the run."""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass

import numpy as np

from launch.experiments.checks import Check, at_most, exactly
from launch.scenarios.scenario import Scenario


@dataclass
class Run:
    """One run of a scenario (a scenario may have several variants)."""

    name: str
    cfg: Scenario  # this run's own configuration (the scenario with the variant's overrides)
    traj: dict  # the server's ground truth, from the record (swarm.record_format.trajectory)
    server: dict  # the server's counters (server.json)
    agents: list  # each agent's own counters and switch log
    report_only: bool = False  # a variant that is measured but not checked (e.g. an ablation)
    failure: dict | None = None  # who failed, what happened, when (None: nothing failed)
    complete: bool = True  # the run reached its end and its record is whole


def held_fraction(runs: list[Run]) -> float:
    """The fraction of the runs' robot-ticks that held a torque for want of a command young
    enough (the server's `command_ages`: its `held` column over every column)."""
    ages = [a for r in runs for a in r.server.get("command_ages", [])]
    total = sum(sum(a.values()) for a in ages)
    return sum(a.get("held", 0) for a in ages) / total if total else 0.0


def common_checks(runs: list[Run], metrics: dict) -> list[Check]:
    """Every run finite, with no missed command (in real time: no more robot-ticks holding a
    torque than `checks.held_max_frac`) and no robot stopped beyond what the scenario expects
    (`checks.expected_stops`)."""
    finite = all(
        all(np.isfinite(v).all() for v in r.traj.values()) and not r.server["nonfinite_state"] for r in runs
    ) and all(math.isfinite(v) for v in metrics.values())
    missed = sum(r.server["missed_commands"] for r in runs)
    diverged = sum(sum(r.server.get("physics_warnings", {}).values()) for r in runs)
    stops = sum(len(r.server.get("stopped_robots", [])) for r in runs)
    expected = sum(r.cfg.checks.expected_stops for r in runs)
    failed = [r.server["failure"] for r in runs if r.server.get("failure")]
    realtime = any(r.cfg.config.server.mode == "realtime" for r in runs)
    return [
        exactly("finite", int(finite), 1),
        at_most("stopped_robots", stops, expected),
        exactly("server_failures", len(failed), 0),
        exactly("missed_commands", missed, 0)
        if not realtime
        else at_most("held_ticks_frac", held_fraction(runs), min(r.cfg.checks.held_max_frac for r in runs)),
        exactly("physics_diverged", diverged, 0),
    ]


def team_report(runs: list[Run]) -> list[dict]:
    """Each robot of the checked run (the first that is checked) on its own, for a team of
    different arms above all (issue 16): its arm and joints; the load it carried (its wrist's
    vertical force over g, less its hand) and the share it believed (None if it estimated none:
    a share it was given), both at the end of the
    first leader push, or at the end of the run without one; its internal force (the part of
    its grasp's wrench that cancels across the team) as an RMS over the run from the first push;
    its first context switch and how far that lies from the team's median switch (s)."""
    from launch.experiments.collective import estimated_shares
    from launch.scenarios.scenario import event_duration
    from swarm.internal_wrench import characteristic_length, decompose

    run = next((r for r in runs if not r.report_only), runs[0])
    traj, t = run.traj, run.traj["t"]
    if not len(t):
        return []
    first = min(run.cfg.script, key=lambda e: e["t"], default=None)  # the first leader push
    start = first["t"] if first is not None else 0.0
    end = float(t[-1]) if first is None else min(float(t[-1]), start + event_duration(first))
    k_end = min(int(np.searchsorted(t, end)), len(t) - 1)
    carried = traj["ft_world"][:, :, 2] / 9.81 - traj["hand_mass"]
    believed = estimated_shares(run)
    k = t >= start
    d = decompose(
        traj["grasp_wrenches"][k],
        traj["grasp_points"][k],
        traj["load_com"][k],
        characteristic_length(traj["load_half_size"][0]),
    )
    force = np.linalg.norm(d["internal"][..., :3], axis=-1)  # (T, N)
    rms = np.sqrt((force**2).mean(axis=0)) if len(force) else np.zeros(len(run.agents))
    switched = [next((s["t"] for s in a["switches"]), None) for a in run.agents]
    times = [s for s in switched if s is not None]
    median = float(np.median(times)) if times else None
    models = run.cfg.config.models
    return [
        {
            "robot": i,
            "model": models[i],
            "carried_kg": float(carried[k_end, i]),
            # none logged: its share was given, not estimated (agent.share = known)
            "believed_kg": float(believed[k_end, i]) if len(run.agents[i]["logs"]["inertial"]) else None,
            "internal_force_rms_n": float(rms[i]),
            "first_switch_s": s,
            "switch_offset_s": None if s is None or median is None else float(s - median),
        }
        for i, s in enumerate(switched)
    ]


def _module(kind: str):
    return importlib.import_module(f"launch.experiments.{kind}")


def evaluate(kind: str, runs: list[Run]) -> tuple[dict, list[Check]]:
    metrics, checks = _module(kind).evaluate(runs)
    wall = sum(r.server["wall_time_s"] for r in runs)
    metrics["rtf"] = sum(r.server["sim_time_s"] for r in runs) / wall if wall > 0 else 0.0
    return metrics, checks + common_checks(runs, metrics)


def plot(kind: str, runs: list[Run], path) -> bool:
    """Draw the scenario's figure (PNG); False if the kind has none."""
    module = _module(kind)
    if not hasattr(module, "plot"):
        return False
    module.plot(runs, path)
    return True
