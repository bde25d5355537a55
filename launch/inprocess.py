"""Run the server's spine and every agent in one process, through the same wire messages.

For tests and determinism checks: no transport, no processes, identical physics and control.
"""

from __future__ import annotations

from agents.agent import Agent
from launch.plan import agent_configs, script_messages
from physics_server.simulation import Simulation
from swarm import protocol


def run_inprocess(cfg: dict, seed: int = 0, on_sensors=None) -> tuple[Simulation, list[Agent]]:
    """Run the scenario to its end; `on_sensors(i, payload)` sees every sensor message."""
    sim = Simulation(cfg, seed)
    agents = [Agent(c["id"], c["agent"]) for c in agent_configs(cfg, sim.world)]
    for msg in script_messages(cfg):
        err = sim.leader_message(msg, cfg["leader"])
        if err:
            raise ValueError(err)
    ticks = round(cfg["scenario"]["duration"] / sim.world.model.opt.timestep)
    for _ in range(ticks):
        for i, agent in enumerate(agents):
            payload = sim.sensor_message(i)
            if on_sensors is not None:
                on_sensors(i, payload)
            s = protocol.decode_sensors(payload)
            tau, status = agent.step(s)
            sim.command(i, protocol.encode_command(s["seq"], tau, status, agent.base_cmd))
        sim.step()
    return sim, agents
