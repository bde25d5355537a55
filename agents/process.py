"""The agent process: subscribes to its own robot's sensors only and answers every tick.

The Zenoh callback decodes, steps the agent and replies directly (the lowest-latency pattern on
the replying side, NOTES §7); the main thread only waits for a stop signal.
"""

from __future__ import annotations

import gc
import json
import os
import signal
import threading
from pathlib import Path

import numpy as np

from agents.agent import Agent
from swarm import keys, protocol, transport


class Responder:
    """Sensor message in, command out. Repeats the last answer if a tick is offered twice."""

    def __init__(self, agent: Agent, publisher, log=print):
        self.agent, self.pub, self.log = agent, publisher, log
        self.last_seq, self.last_reply = -1, b""
        self.rejected = 0
        self.errors = 0

    def __call__(self, sample) -> None:
        try:
            s = protocol.decode_sensors(sample.payload.to_bytes())
        except protocol.ProtocolError as exc:
            self.rejected += 1
            if self.rejected == 1:
                self.log(f"swarm-agent {self.agent.id}: rejected sensor message: {exc}", flush=True)
            return
        try:
            if s["seq"] != self.last_seq:
                tau, status = self.agent.step(s)
                self.last_seq, self.last_reply = s["seq"], protocol.encode_command(s["seq"], tau, status,
                                                                           self.agent.base_cmd)
            self.pub.put(self.last_reply)
        except Exception as exc:  # never let a callback die silently
            self.errors += 1
            if self.errors == 1:
                self.log(f"swarm-agent {self.agent.id}: error: {type(exc).__name__}: {exc}", flush=True)


def run(robot_id: int, agent_cfg: dict, world: str, connect: list[str],
        stats_path: Path | None = None, log=print, zenoh_config: Path | None = None) -> int:
    agent = Agent(robot_id, agent_cfg)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    parent = os.getppid()
    session = (transport.open_from_file(zenoh_config) if zenoh_config is not None
               else transport.open_session(connect=connect))
    with session:
        pub = transport.fast_publisher(session, keys.cmd(world, robot_id))
        responder = Responder(agent, pub, log)
        gc.collect()
        gc.freeze()  # start-up objects leave the collector's view: shorter pauses in the loop
        sub = session.declare_subscriber(keys.sensors(world, robot_id), responder)
        log(f"swarm-agent {robot_id}: up, share {agent.model.share_mass:.3f} kg", flush=True)
        while not stop.wait(0.2):
            if os.getppid() != parent:  # the launcher died: do not linger as an orphan
                break
        sub.undeclare()
    stats = agent.stats() | {"rejected_messages": responder.rejected, "errors": responder.errors}
    if stats_path is not None:
        stats_path.parent.mkdir(parents=True, exist_ok=True)
        stats_path.write_text(json.dumps(stats, indent=2))
        np.savez(stats_path.with_suffix(".logs.npz"), **agent.logs())
    return 0

