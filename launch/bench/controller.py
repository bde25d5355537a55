"""`swarm bench controller`: time the agent's full control step in-process.

The step timed is what an agent does per tick: decode the sensor message, update the model,
estimate the wrench, run the law, limit the torque, encode the command. Sensor messages come from
the real world running each scenario, so the configurations, contexts and switches are real.

The same run also times the step with the compiled kernels disabled (NUMBA_DISABLE_JIT=1: the
same code as plain Python, in a child process, over the first `off_ticks` messages) and gives the
ratio of the two p50s over those same ticks: what the compiled core is worth.

The step's floor is measured in the same run (launch/bench/floors.py): after each block of
`BLOCK` steps, a block of each floor (Pinocchio's `computeAllTerms` on the agent's own arm at the
same configurations, a trivial numba dispatch, a 7×7 `numpy.linalg.solve`), so that a drift of
the machine reaches both. Each scenario prints its step and floors (p50 / p99 µs) and the ratio
step p50 / computeAllTerms p50, the figure to compare across machines; a line describing the
machine (`floors.machine`) comes first. The JSON holds the same.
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
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.agent import Agent
from agents.load_belief import initial_belief
from agents.telemetry import Telemetry
from launch.bench import floors
from launch.run.inprocess import run_inprocess
from launch.run.plan import agent_configs
from launch.scenarios.scenario import load_scenario
from swarm import protocol
from swarm.config_agent import AgentConfig

SCENARIOS = ("fig2", "fig4", "fig5")  # fig5: a team member on a mobile base, estimating its share
BLOCK = 100  # steps timed between two blocks of floors


def record_messages(scenario: str, seconds: float | None = None) -> tuple[AgentConfig, list[bytes]]:
    """Robot 0's agent config and sensor messages over a closed-loop in-process run (of the whole
    team, for a collective scenario)."""
    cfg = load_scenario(scenario, duration=seconds)
    recorded: list[bytes] = []
    sim, _, _ = run_inprocess(cfg, 0, lambda i, payload: recorded.append(payload) if i == 0 else None)
    return agent_configs(cfg.config, sim.world)[0][1], recorded


class StepReplay:
    """A fresh agent (and its telemetry, the collector off) answering recorded messages in order,
    timed step by step: decode, step, record, encode."""

    def __init__(self, config: AgentConfig, messages: list[bytes]):
        self.agent = Agent(0, config)
        self.telemetry = Telemetry(self.agent)
        self.messages = messages

    def run(self, k0: int, k1: int, out: np.ndarray) -> None:
        """Answer messages k0..k1−1 (the next ones: the agent's state carries over), their times
        (µs each) into out[k0:k1]."""
        agent, telemetry, messages, clock = self.agent, self.telemetry, self.messages, time.perf_counter_ns
        for k in range(k0, k1):
            t0 = clock()
            s = protocol.decode_sensors(messages[k])
            action = agent.step(s)
            telemetry.record(s.t, action, 0.0)
            protocol.encode_command(s.seq, action.tau, action.status, action.base, action.grip)
            out[k] = (clock() - t0) / 1e3


def replay_times(config: AgentConfig, messages: list[bytes]) -> np.ndarray:
    """Per-tick step times (µs) of a fresh agent answering `messages`, with the collector off."""
    replay = StepReplay(config, messages)
    out = np.zeros(len(messages))
    gc.collect()
    gc.disable()
    try:
        replay.run(0, len(messages), out)
    finally:
        gc.enable()
    return out


def states(messages: list[bytes]) -> np.ndarray:
    """(n, 2, joints): q (rad) and q̇ (rad/s) of each sensor message."""
    readings = [protocol.decode_sensors(m) for m in messages]
    return np.array([(s.q, s.dq) for s in readings], dtype=float).reshape(len(readings), 2, -1)


def interleaved_times(
    config: AgentConfig, messages: list[bytes], block: int = BLOCK
) -> dict[str, np.ndarray]:
    """Per-call times (µs) of the step ("step", `replay_times`'s) and of each of `floors.FLOORS`,
    one per message each: a block of `block` steps, then a block of each floor at those steps'
    configurations, and so on to the end, with the collector off."""
    replay = StepReplay(config, messages)
    mass, com = initial_belief(config.load)
    floor = floors.Floors(config.model, mass, com, states(messages))
    n = len(messages)
    runs = {"step": replay.run} | {name: floor.runs[name] for name in floors.FLOORS}
    out = {name: np.zeros(n) for name in runs}
    gc.collect()
    gc.disable()
    try:
        for k0 in range(0, n, block):
            k1 = min(k0 + block, n)
            for name, run in runs.items():
                run(k0, k1, out[name])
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
    scenarios: Sequence[str] = SCENARIOS,
    seconds: float | None = None,
    json_path: Path | None = None,
    log: Callable[[str], None] = print,
    off_ticks: int = 1000,
) -> dict[str, Any]:
    """Time the step per scenario against its floors (interleaved, `interleaved_times`); with
    `off_ticks` > 0 also the kernel-off step over that many first ticks, and the on/off ratio of
    their p50s. Prints through `log` and writes `json_path`: the step's p50, p99 and samples
    (µs) overall and per scenario, each one's floors and ratios (`floors.summarize`) and the
    machine (`floors.machine`)."""
    machine = floors.machine()
    log(floors.machine_line(machine))
    runs: list[dict[str, np.ndarray]] = []
    per_scenario = {}
    for name in scenarios:
        config, messages = record_messages(name, seconds)
        times = interleaved_times(config, messages)
        t = times["step"]
        row: dict[str, Any] = {
            "p50_us": float(np.percentile(t, 50)),
            "p99_us": float(np.percentile(t, 99)),
            "samples": int(len(t)),
            "floors": floors.summarize(times),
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
        for text in floors.describe(row["floors"]):
            log(f"    {text}")
        runs.append(times)
    every = {k: np.concatenate([r[k] for r in runs]) for k in runs[0]}
    all_t = every["step"]
    result: dict[str, Any] = {
        "p50_us": float(np.percentile(all_t, 50)),
        "p99_us": float(np.percentile(all_t, 99)),
        "samples": int(len(all_t)),
        "floors": floors.summarize(every),
        "machine": machine,
        "scenarios": per_scenario,
    }
    ratio = result["floors"]["ratio"]
    log(
        f"controller step: p50 {result['p50_us']:.1f} µs, p99 {result['p99_us']:.1f} µs "
        f"over {result['samples']} steps; step / {floors.MAIN_FLOOR} ×{ratio['p50']:.2f} at p50 "
        f"(×{ratio['p99']:.2f} at p99)"
    )
    if json_path is not None:
        json_path.write_text(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":  # the kernel-off child: python -m launch.bench.controller MESSAGES TIMES
    config, messages = pickle.loads(Path(sys.argv[1]).read_bytes())
    np.save(sys.argv[2], replay_times(config, messages))
