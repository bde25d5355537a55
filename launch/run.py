"""`swarm run SCENARIO`: launch, play the scenario to completion, write DIR/summary.json (and
the scenario's figure, DIR/<scenario>.png). A scenario with `[[variants]]` runs once per
variant, each in DIR/<variant>/, and is judged on all of them together."""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from launch.experiments import Run, evaluate, plot
from launch.launcher import Placement, Swarm
from launch.scenario import Scenario, Variant

log = logging.getLogger("swarm")


def run_once(
    scn: Scenario, out: Path, seed: int, name: str, acl: bool = True, where: Placement | None = None
) -> Run:
    duration = scn.duration
    t0 = time.perf_counter()
    with Swarm(scn, out, seed=seed, duration=duration, acl=acl, where=where) as swarm:
        log.info(
            f"swarm: {scn.name}{'/' + name if name else ''}: server and {swarm.n} "
            f"agents ready ({time.perf_counter() - t0:.1f} s), running {duration:g} s of "
            "sim time"
        )
        swarm.wait_server()
    server = json.loads((out / "server.json").read_text())
    with np.load(out / "trajectory.npz") as f:
        traj = {k: f[k] for k in f.files}
    agents = []
    for i in range(scn.robots):
        stats = out / "agents" / f"agent{i}.stats.json"
        if not stats.is_file():  # the agent died (its robot's stop is in server.json)
            agents.append({"id": i, "lost": True, "switches": [], "logs": {}})
            continue
        a = json.loads(stats.read_text())
        logs = stats.with_suffix(".logs.npz")
        with np.load(logs) as f:
            a["logs"] = {k: f[k] for k in f.files}
        agents.append(a)
    return Run(name, scn, traj, server, agents)


def run_scenario(
    scn: Scenario, out: Path, seed: int, acl: bool = True, where: Placement | None = None
) -> dict:
    variants = scn.variants or (Variant(""),)
    runs = [
        run_once(scn.variant(v), out / v.name if v.name else out, seed, v.name, acl, where) for v in variants
    ]
    for r, v in zip(runs, variants):
        r.report_only = v.report_only
    kind = scn.kind
    metrics, checks = evaluate(kind, runs)
    figure = out / f"{scn.name}.png"
    has_figure = plot(kind, runs, figure)
    total = lambda key: sum(r.server[key] for r in runs)  # noqa: E731
    summary = {
        "scenario": scn.name,
        "robots": scn.robots,
        "mode": runs[0].server["mode"],
        "seed": seed,
        "sim_time_s": total("sim_time_s"),
        "wall_time_s": total("wall_time_s"),
        "rtf": metrics["rtf"],
        "ticks": total("ticks"),
        "missed_commands": total("missed_commands"),
        "late_commands": total("late_commands"),
        "clamped_commands": total("clamped_commands"),
        "duplicate_commands": total("duplicate_commands"),
        "rejected_messages": _merge_counts(r.server["rejected_messages"] for r in runs),
        "stopped_robots": {r.name or "run": r.server["stopped_robots"] for r in runs},
        "resets": {r.name or "run": r.server["resets"] for r in runs},
        "missed_by_robot": {r.name or "run": r.server["missed_by_robot"] for r in runs},
        "overruns": total("overruns"),
        "failures": [r.server["failure"] for r in runs if r.server.get("failure")],
        "agents_lost": {r.name or "run": [a["id"] for a in r.agents if a.get("lost")] for r in runs},
        "metrics": metrics,
        "checks": [{"name": n, "value": v, "limit": lim, "passed": bool(p)} for n, v, lim, p in checks],
        "passed": all(p for *_, p in checks),
        "switches": {
            r.name or "run": [s | {"robot": a["id"]} for a in r.agents for s in a["switches"]] for r in runs
        },
        "figure": str(figure) if has_figure else None,
        "access_control": acl,
        "runs": [
            {
                "name": r.name,
                "ticks": r.server["ticks"],
                "rtf": r.server["rtf"],
                "timing_us": r.server["timing"],
                "agents": [{k: v for k, v in a.items() if k != "logs"} for a in r.agents],
            }
            for r in runs
        ],
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def _merge_counts(counts: Iterable[dict[str, int]]) -> dict[str, int]:
    out: dict[str, int] = {}
    for c in counts:
        for k, v in c.items():
            out[k] = out.get(k, 0) + v
    return out
