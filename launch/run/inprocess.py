"""Run the server's spine and every agent in one process, through the same wire messages.

For tests and determinism checks: no transport, no processes, identical physics and control.
The ground truth and the agents' telemetry go where a distributed run's go: into a record file
(`record=PATH`) or, by default, into memory (`Simulation.sink`, a `MemorySink`).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from agents.agent import Agent
from agents.telemetry import Telemetry
from launch.experiments import Run
from launch.run.plan import agent_configs, agent_courses, script_messages
from launch.run.runner import load_run
from launch.scenarios.scenario import Scenario
from physics_server.record_writer import RecordWriter
from physics_server.simulation import Simulation
from swarm import protocol, telemetry_codec
from swarm import record_format as fmt


def run_inprocess(
    scn: Scenario,
    seed: int = 0,
    on_sensors: Callable[[int, bytes], None] | None = None,
    record: Path | None = None,
    delay: CommandDelay | None = None,
) -> tuple[Simulation, list[Agent], list[Telemetry]]:
    """Run the scenario to its end; `on_sensors(i, payload)` sees every sensor message. With
    `record`, the run's record is written there (as the server writes it) and closed. With
    `delay`, each command reaches the world that many ticks after the tick it answers (a
    latency between the robot's controller and its joints; see `CommandDelay`)."""
    sim = Simulation(scn.config, seed)
    lines = [delay.line() for _ in range(sim.n)] if delay is not None else None
    sink: RecordWriter | fmt.MemorySink = (
        fmt.MemorySink() if record is None else RecordWriter(record, scn.config, sim.world, seed)
    )
    sim.attach(sink)
    courses = agent_courses(scn.config, sim.world)
    agents = [Agent(i, a, courses.get(i)) for i, a in agent_configs(scn.config, sim.world)]
    telemetry = [Telemetry(a) for a in agents]
    try:
        for push in script_messages(scn):
            err = sim.leader_message(push)
            if err:
                raise ValueError(err)
        ticks = round(scn.duration / sim.world.model.opt.timestep)
        for _ in range(ticks):
            for i, (agent, payload) in enumerate(zip(agents, sim.sensor_messages())):
                if on_sensors is not None:
                    on_sensors(i, payload)
                s = protocol.decode_sensors(payload, agent.joints)
                action = agent.step(s)
                telemetry[i].record(s.t, action, 0.0)
                if telemetry[i].report_due():
                    msg, events = fmt.agent_report(
                        i, telemetry_codec.decode_telemetry(telemetry[i].report(s.seq, s.t))
                    )
                    sink.agent_log(i, s.t, msg)
                    for e in events:
                        sink.event(e)
                if lines is None:
                    sim.command(
                        i, protocol.encode_command(s.seq, action.tau, action.status, action.base, action.grip)
                    )
                else:
                    lines[i].send(s.seq, action)
            for i, line in enumerate(lines or ()):
                due = line.due(sim.tick)  # the newest command that has arrived, if any
                if due is not None:  # due at this step, whatever the server's own latency
                    seq = sim.window.due_tick(i, sim.tick)
                    sim.command(i, protocol.encode_command(seq, due.tau, due.status, due.base, due.grip))
            sim.step()
    finally:
        if isinstance(sink, RecordWriter):
            sink.close(sim.stats(), sim.time)
    return sim, agents, telemetry


def play_inprocess(
    scn: Scenario, folder: Path, seed: int = 0, name: str = "", delay: CommandDelay | None = None
) -> Run:
    """One run of `scn` in-process into `folder`, leaving what a run over processes leaves there
    (the record, `server.json`, each agent's `agents/agent<i>.stats.json`), read back as that
    run is: `launch.run.runner.run_scenario(..., play=play_inprocess)` judges a scenario on the
    same messages without processes."""
    folder.mkdir(parents=True, exist_ok=True)
    starts: list[float] = []  # each tick's start: its first sensor message

    def tick_started(i: int, _: bytes) -> None:
        if i == 0:
            starts.append(time.perf_counter())

    t0 = time.perf_counter()
    sim, _, telemetry = run_inprocess(scn, seed, tick_started, record=folder / fmt.RECORD_FILE, delay=delay)
    wall = time.perf_counter() - t0
    stats: dict[str, Any] = sim.stats() | {"wall_time_s": wall, "rtf": sim.time / wall, "robots": sim.n}
    tick_us = np.diff(starts) * 1e6  # a whole tick here: every agent's step and the world's
    if len(tick_us):
        stats["timing"] = {
            "tick_p50_us": float(np.median(tick_us)),
            "tick_p99_us": float(np.percentile(tick_us, 99)),
        }
    (folder / "server.json").write_text(json.dumps(stats | {"failure": None}))
    (folder / "agents").mkdir(exist_ok=True)
    for i, t in enumerate(telemetry):
        (folder / "agents" / f"agent{i}.stats.json").write_text(json.dumps(t.stats()))
    return load_run(folder, scn, name, wall=wall)


class CommandDelay:
    """Commands that arrive late: each reaches the world `low` to `high` ticks (uniform, drawn
    per command from `seed`) after the tick it answers, never before a command sent earlier (a
    stream keeps its order, as TCP does). At each tick the newest command that has arrived is
    applied; a robot with none that tick keeps its last torque, as a Panda does, and the tick
    counts as missed. `CommandDelay(1, 1)` is a fixed one-tick latency; (1, 3) is a network of
    1 to 3 ms one way at the 1 kHz control period."""

    def __init__(self, low: int, high: int | None = None, seed: int = 0):
        high = low if high is None else high
        if not 0 <= low <= high:
            raise ValueError(f"command delay must be 0 <= low <= high ticks, got {low}, {high}")
        self.low, self.high = low, high
        self.rng = np.random.default_rng([seed, 1 << 20])

    def line(self) -> _Line:
        """One robot's link: its own order, the shared draw of delays."""
        return _Line(self)


class _Line:
    def __init__(self, delay: CommandDelay):
        self.delay = delay
        self.queue: list[tuple[int, Any]] = []  # (arrival tick, action), arrivals nondecreasing

    def send(self, tick: int, action: Any) -> None:
        d = self.delay
        arrive = tick + int(d.rng.integers(d.low, d.high + 1))
        if self.queue:
            arrive = max(arrive, self.queue[-1][0])
        self.queue.append((arrive, action))

    def due(self, tick: int) -> Any:
        newest = None
        while self.queue and self.queue[0][0] <= tick:
            newest = self.queue.pop(0)[1]
        return newest


def trajectory(sim: Simulation) -> dict[str, np.ndarray]:
    """The ground truth of an in-process run kept in memory (`swarm.record_format.trajectory`)."""
    sink = sim.sink
    if not isinstance(sink, fmt.MemorySink):
        raise TypeError("the run was not kept in memory (read its record file instead)")
    w = sim.world
    return fmt.trajectory(sink.messages, sim.n, w.hand_mass, w.layout.load_half_size)
