"""`swarm bench controller`: time the agent's full control step in-process.

The step timed is what an agent does per tick: decode the sensor message, update the model,
estimate the wrench, run the law, limit the torque, encode the command. Sensor messages come from
the real world running each scenario, so the configurations, contexts and switches are real.

The same run also times the step with the compiled kernels disabled (NUMBA_DISABLE_JIT=1: the
same code as plain Python, in a child process, over the first `off_ticks` messages) and gives the
ratio of the two p50s over those same ticks: what the compiled core is worth.
"""

from __future__ import annotations

import gc
import json
import os
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from agents.agent import Agent
from agents.telemetry import Telemetry
from launch.run.inprocess import run_inprocess
from launch.run.plan import agent_configs
from launch.scenarios.scenario import load_scenario
from swarm import protocol
from swarm.config_agent import AgentConfig

SCENARIOS = ("fig2", "fig4", "fig5")  # fig5: a team member on a mobile base, estimating its share


def record_messages(scenario: str, seconds: float | None = None) -> tuple[AgentConfig, list[bytes]]:
    """Robot 0's agent config and sensor messages over a closed-loop in-process run (of the whole
    team, for a collective scenario)."""
    cfg = load_scenario(scenario, duration=seconds)
    recorded: list[bytes] = []
    sim, _, _ = run_inprocess(cfg, 0, lambda i, payload: recorded.append(payload) if i == 0 else None)
    return agent_configs(cfg.config, sim.world)[0][1], recorded


def replay_times(config: AgentConfig, messages: list[bytes]) -> np.ndarray:
    """Per-tick step times (µs) of a fresh agent answering `messages`, with the collector off."""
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
            protocol.encode_command(s.seq, action.tau, action.status, action.base, action.grip)
            out[k] = (clock() - t0) / 1e3
    finally:
        gc.enable()
    return out


def kernel_off_times(config: AgentConfig, messages: list[bytes], timeout_s: float = 600.0) -> np.ndarray:
    """`replay_times` in a child process with NUMBA_DISABLE_JIT=1: the kernels as plain Python."""
    with tempfile.TemporaryDirectory() as tmp:
        inputs, outputs = Path(tmp) / "messages.pickle", Path(tmp) / "times.npy"
        inputs.write_bytes(pickle.dumps((config, messages)))
        env = os.environ | {"NUMBA_DISABLE_JIT": "1"}
        cmd = [sys.executable, "-m", "launch.bench.controller", str(inputs), str(outputs)]
        done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout_s)
        if done.returncode != 0:
            raise RuntimeError(f"the kernel-off replay failed: {done.stderr.strip().splitlines()[-1:]}")
        times: np.ndarray = np.load(outputs)
        return times


def bench_controller(
    scenarios=SCENARIOS,
    seconds: float | None = None,
    json_path: Path | None = None,
    log=print,
    off_ticks: int = 1000,
) -> dict:
    """Time the step per scenario; with `off_ticks` > 0 also the kernel-off step over that many
    first ticks, and the on/off ratio of their p50s."""
    samples = []
    per_scenario = {}
    for name in scenarios:
        config, messages = record_messages(name, seconds)
        t = replay_times(config, messages)
        row: dict = {
            "p50_us": float(np.percentile(t, 50)),
            "p99_us": float(np.percentile(t, 99)),
            "samples": int(len(t)),
        }
        line = (
            f"  {name}: {len(t)} steps, p50 {row['p50_us']:.1f} µs, p99 {row['p99_us']:.1f} µs, "
            f"max {t.max():.0f} µs"
        )
        if off_ticks > 0:
            n = min(off_ticks, len(messages))
            off = kernel_off_times(config, messages[:n])
            on = t[:n]
            row["kernel_off"] = {
                "ticks": n,
                "p50_us": float(np.percentile(off, 50)),
                "p99_us": float(np.percentile(off, 99)),
                "on_p50_us": float(np.percentile(on, 50)),  # the compiled step over the same ticks
                "ratio": float(np.percentile(off, 50) / np.percentile(on, 50)),
            }
            ko = row["kernel_off"]
            line += f"; kernels off (first {n}): p50 {ko['p50_us']:.0f} µs, ×{ko['ratio']:.1f}"
        per_scenario[name] = row
        log(line)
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


if __name__ == "__main__":  # the kernel-off child: python -m launch.bench.controller MESSAGES TIMES
    config, messages = pickle.loads(Path(sys.argv[1]).read_bytes())
    np.save(sys.argv[2], replay_times(config, messages))
