"""`swarm run SCENARIO`: launch, play the scenario to completion, write DIR/summary.json."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from launch.launcher import Swarm
from launch.metrics import evaluate


def run_scenario(cfg: dict, out: Path, seed: int, log=print) -> dict:
    duration = cfg["scenario"]["duration"]
    t0 = time.perf_counter()
    with Swarm(cfg, out, seed=seed, duration=duration) as swarm:
        log(f"swarm: {cfg['scenario']['name']}: server and {swarm.n} agents ready "
            f"({time.perf_counter() - t0:.1f} s), running {duration:g} s of sim time", flush=True)
        swarm.wait_server()
    server = json.loads((out / "server.json").read_text())
    with np.load(out / "trajectory.npz") as f:
        traj = {k: f[k] for k in f.files}
    metrics, checks = evaluate(traj, cfg, server)
    agent_stats = [json.loads(p.read_text()) for p in sorted((out / "agents").glob("*.stats.json"))]
    summary = {
        "scenario": cfg["scenario"]["name"], "robots": cfg["robots"]["count"],
        "mode": server["mode"], "seed": seed, "sim_time_s": server["sim_time_s"],
        "wall_time_s": server["wall_time_s"], "rtf": server["rtf"], "ticks": server["ticks"],
        "missed_commands": server["missed_commands"], "late_commands": server["late_commands"],
        "clamped_commands": server["clamped_commands"],
        "rejected_messages": server["rejected_messages"],
        "metrics": metrics,
        "checks": [{"name": n, "value": v, "limit": lim, "passed": bool(p)} for n, v, lim, p in checks],
        "passed": all(p for *_, p in checks),
        "timing_us": server["timing"],
        "agents": agent_stats,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary
