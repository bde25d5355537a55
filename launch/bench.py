"""`swarm bench controller`: time the agent's full control step in-process.

The step timed is what an agent does per tick: decode the sensor message, update the model,
estimate the wrench, run the law, limit the torque, encode the command. Sensor messages come from
the real world running each scenario, so the configurations, contexts and switches are real.
"""

from __future__ import annotations

import gc
import json
import time
from pathlib import Path

import numpy as np

from agents.agent import Agent
from agents.telemetry import Telemetry
from launch.inprocess import run_inprocess
from launch.plan import agent_configs
from launch.scenario import load_scenario
from swarm import protocol
from swarm.config import AgentConfig

SCENARIOS = ("fig2", "fig4", "fig5")  # fig5: a team member on a mobile base, estimating its share


def record_messages(
    scenario: str,
    seconds: float | None = None,
) -> tuple[AgentConfig, list[bytes]]:
    """Robot 0's agent config and sensor messages over a closed-loop in-process run (of the whole
    team, for a collective scenario)."""
    cfg = load_scenario(scenario, duration=seconds)
    recorded: list[bytes] = []
    sim, _, _ = run_inprocess(cfg, 0, lambda i, payload: recorded.append(payload) if i == 0 else None)
    return agent_configs(cfg.config, sim.world)[0][1], recorded


def time_steps(scenario: str, seconds: float | None = None) -> np.ndarray:
    """Per-tick step times (µs) of a fresh agent replaying robot 0's recorded messages: the same
    inputs, so the same torques, as in the closed loop, without the physics in between."""
    config, messages = record_messages(scenario, seconds)
    agent = Agent(0, config)
    telemetry = Telemetry(agent)
    out = np.zeros(len(messages))
    clock = time.perf_counter_ns
    gc.collect()
    gc.disable()
    try:
        for k, payload in enumerate(messages):
            t0 = clock()
            s = protocol.decode_sensors(payload)
            action = agent.step(s)
            telemetry.record(s.t, action, 0.0)
            protocol.encode_command(s.seq, action.tau, action.status, action.base)
            out[k] = (clock() - t0) / 1e3
    finally:
        gc.enable()
    return out


def bench_controller(
    scenarios=SCENARIOS, seconds: float | None = None, json_path: Path | None = None, log=print
) -> dict:
    samples = []
    per_scenario = {}
    for name in scenarios:
        t = time_steps(name, seconds)
        per_scenario[name] = {
            "p50_us": float(np.percentile(t, 50)),
            "p99_us": float(np.percentile(t, 99)),
            "samples": int(len(t)),
        }
        log(
            f"  {name}: {len(t)} steps, p50 {np.percentile(t, 50):.1f} µs, "
            f"p99 {np.percentile(t, 99):.1f} µs, max {t.max():.0f} µs"
        )
        samples.append(t)
    all_t = np.concatenate(samples)
    result = {
        "p50_us": float(np.percentile(all_t, 50)),
        "p99_us": float(np.percentile(all_t, 99)),
        "samples": int(len(all_t)),
        "scenarios": per_scenario,
    }
    log(
        f"controller step: p50 {result['p50_us']:.1f} µs, p99 {result['p99_us']:.1f} µs "
        f"over {result['samples']} steps"
    )
    if json_path is not None:
        json_path.write_text(json.dumps(result, indent=2))
    return result
