"""Run the server's spine and every agent in one process, through the same wire messages.

For tests and determinism checks: no transport, no processes, identical physics and control.
"""

from __future__ import annotations

from collections.abc import Callable

from agents.agent import Agent
from agents.telemetry import Telemetry
from launch.plan import agent_configs, script_messages
from launch.scenario import Scenario
from physics_server.simulation import Simulation
from swarm import protocol


def run_inprocess(
    scn: Scenario,
    seed: int = 0,
    on_sensors: Callable[[int, bytes], None] | None = None,
) -> tuple[Simulation, list[Agent], list[Telemetry]]:
    """Run the scenario to its end; `on_sensors(i, payload)` sees every sensor message."""
    sim = Simulation(scn.config, seed)
    agents = [Agent(i, a) for i, a in agent_configs(scn.config, sim.world)]
    telemetry = [Telemetry(a) for a in agents]
    for msg in script_messages(scn):
        err = sim.leader_message(msg)
        if err:
            raise ValueError(err)
    ticks = round(scn.duration / sim.world.model.opt.timestep)
    for _ in range(ticks):
        for i, agent in enumerate(agents):
            payload = sim.sensor_message(i)
            if on_sensors is not None:
                on_sensors(i, payload)
            s = protocol.decode_sensors(payload)
            action = agent.step(s)
            telemetry[i].record(s.t, action, 0.0)
            sim.command(i, protocol.encode_command(s.seq, action.tau, action.status, action.base))
        sim.step()
    return sim, agents, telemetry
