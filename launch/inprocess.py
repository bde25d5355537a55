"""Run the server's spine and every agent in one process, through the same wire messages.

For tests and determinism checks: no transport, no processes, identical physics and control.
The ground truth and the agents' telemetry go where a distributed run's go: into a record file
(`record=PATH`) or, by default, into memory (`Simulation.sink`, a `MemorySink`).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from agents.agent import Agent
from agents.telemetry import Telemetry
from launch.plan import agent_configs, script_messages
from launch.scenario import Scenario
from physics_server.record_writer import RecordWriter
from physics_server.simulation import Simulation
from swarm import protocol
from swarm import record_format as fmt


def run_inprocess(
    scn: Scenario,
    seed: int = 0,
    on_sensors: Callable[[int, bytes], None] | None = None,
    record: Path | None = None,
) -> tuple[Simulation, list[Agent], list[Telemetry]]:
    """Run the scenario to its end; `on_sensors(i, payload)` sees every sensor message. With
    `record`, the run's record is written there (as the server writes it) and closed."""
    sim = Simulation(scn.config, seed)
    sink: RecordWriter | fmt.MemorySink = (
        fmt.MemorySink() if record is None else RecordWriter(record, scn.config, sim.world, seed)
    )
    sim.attach(sink)
    agents = [Agent(i, a) for i, a in agent_configs(scn.config, sim.world)]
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
                s = protocol.decode_sensors(payload)
                action = agent.step(s)
                telemetry[i].record(s.t, action, 0.0)
                if telemetry[i].report_due():
                    msg, events = fmt.agent_report(
                        i, protocol.decode_telemetry(telemetry[i].report(s.seq, s.t))
                    )
                    sink.agent_log(i, s.t, msg)
                    for e in events:
                        sink.event(e)
                sim.command(i, protocol.encode_command(s.seq, action.tau, action.status, action.base))
            sim.step()
    finally:
        if isinstance(sink, RecordWriter):
            sink.close(sim.stats(), sim.time)
    return sim, agents, telemetry


def trajectory(sim: Simulation) -> dict[str, np.ndarray]:
    """The ground truth of an in-process run kept in memory (`swarm.record_format.trajectory`)."""
    sink = sim.sink
    if not isinstance(sink, fmt.MemorySink):
        raise TypeError("the run was not kept in memory (read its record file instead)")
    w = sim.world
    return fmt.trajectory(sink.messages, sim.n, w.hand_mass, w.layout.load_half_size)
