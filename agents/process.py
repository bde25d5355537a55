"""The agent process: subscribes to its own robot's sensors only and answers every tick.

Zenoh keeps the sensor messages in a small ring channel (`agent.sensor_queue`: 2 in lockstep,
where the server runs one tick ahead, 1 in real time); a worker thread takes them oldest first,
steps the agent and replies. An agent that fell further behind answers the newest readings
kept rather than working through stale ones (docs/safety.md); the main thread only watches for
a stop signal and for the server's silence.

    python -m agents --id I [--config FILE] [--connect tcp/HOST:PORT] [--set agent.KEY=VALUE]
                     [--stats FILE] [--zenoh-config FILE]
"""

from __future__ import annotations

import argparse
import gc
import json
import logging
import os
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import zenoh

from agents.agent import Agent
from agents.kernel_cache import warm
from agents.telemetry import Telemetry
from swarm import keys, protocol, scheduling, session_wait, transport, wire
from swarm.config import MAX_ROBOTS, agent_config
from swarm.config_agent import AgentConfig
from swarm.config_course import CourseConfig
from swarm.config_tables import from_table
from swarm.errors import UsageError, one_line_errors, setup_logging, write_failure
from swarm.json_file import read_json

log = logging.getLogger("swarm.agent")


WAKE = b"wake"  # put locally on the agent's own sensor key at exit, to end the worker's recv()


def serve(sub: Any, responder: Responder, stop: threading.Event) -> None:
    """The agent's worker: answer the sensor messages until `stop`. The subscriber's handler is
    a ring channel: Zenoh keeps only the newest `agent.sensor_queue` messages, so an agent that
    fell behind (its process was not scheduled for a while) answers the recent ticks next
    instead of working through stale ones, and `recv()` waits without holding the GIL."""
    while True:
        payload = sub.recv().payload.to_bytes()
        if stop.is_set():
            return
        responder.handle(payload)


class Responder:
    """Sensor message in, command out. Repeats the last answer if a tick is offered twice."""

    def __init__(self, agent: Agent, publisher: Any, telemetry: Telemetry, reports: Any = None):
        """`reports`: the publisher of the agent's telemetry (its estimates, for the server's
        record), None for none."""
        self.agent, self.pub, self.telemetry, self.reports = agent, publisher, telemetry, reports
        self.last_seq = -1
        # the last two answers, (tick, bytes), newest last: a tick offered again repeats its own
        self.replies: list[tuple[int, bytes]] = [(-1, b""), (-1, b"")]
        self.rejected = 0
        self.errors = 0
        self.skipped = 0  # ticks never seen: a newer message replaced them in the ring
        self.last_rx: float | None = None  # monotonic time of the latest sensor message
        self.source = transport.source_info(publisher)  # so the server can tell two controllers apart
        self._clock = time.perf_counter
        # (steps, process CPU s) at the 11th step, the first mark past the server's ready phase,
        # and at the latest mark: one every 10th step (a CPU clock read is a system call)
        self.cpu_first: tuple[int, float] | None = None
        self.cpu_last: tuple[int, float] | None = None

    def __call__(self, sample: Any) -> None:
        self.handle(sample.payload.to_bytes())

    def _mark_cpu(self) -> None:
        """Note the steps so far and this process's CPU time (every thread's, s)."""
        mark = (self.telemetry.n, time.process_time())
        if self.cpu_first is None and mark[0] > 1:
            self.cpu_first = mark
        self.cpu_last = mark

    def loop_cpu(self) -> dict[str, float | int]:
        """The process's CPU time (s, user + sys of every thread) between the first and the last
        mark and the steps between them (`loop_cpu_s`, `loop_steps`); empty before two marks."""
        first, last = self.cpu_first, self.cpu_last
        if first is None or last is None or last[0] <= first[0]:
            return {}
        return {"loop_cpu_s": last[1] - first[1], "loop_steps": last[0] - first[0]}

    def handle(self, payload: bytes) -> None:
        """Answer one sensor message."""
        try:
            s = protocol.decode_sensors(payload, self.agent.joints)  # its own arm's joint count
        except wire.ProtocolError as exc:
            self.rejected += 1
            if self.rejected == 1:
                log.warning("swarm-agent %d: rejected sensor message: %s", self.agent.id, exc)
            return
        self.last_rx = time.monotonic()
        try:
            if s.seq > self.last_seq:
                if 0 <= self.last_seq < s.seq - 1:
                    self.skipped += s.seq - self.last_seq - 1
                t0 = self._clock()
                action = self.agent.step(s)
                self.telemetry.record(s.t, action, (self._clock() - t0) * 1e6)
                self.last_seq = s.seq
                reply = protocol.encode_command(s.seq, action.tau, action.status, action.base, action.grip)
                self.replies = [self.replies[1], (s.seq, reply)]
                self.pub.put(reply, source_info=self.source)
                if self.telemetry.report_due():
                    if self.reports is not None:
                        self.reports.put(self.telemetry.report(s.seq, s.t))
                    self._mark_cpu()
            else:
                for seq, reply in self.replies:
                    if seq == s.seq:  # a tick offered again: the same answer
                        self.pub.put(reply, source_info=self.source)
            # an older tick never answered: the controller does not go back in time
        except Exception as exc:  # never let a callback die silently
            self.errors += 1
            if self.errors == 1:
                log.error("swarm-agent %d: error: %s: %s", self.agent.id, type(exc).__name__, exc)


def run(
    robot_id: int,
    cfg: AgentConfig,
    world: str,
    connect: list[str],
    stats_path: Path | None = None,
    zenoh_config: Path | None = None,
    course: CourseConfig | None = None,
) -> int:
    """Run robot `robot_id`'s agent until SIGINT/SIGTERM, the launcher's death, or the server's
    silence: no first sensor message within `start_timeout_s`, or none for `sensor_timeout_s`
    after it (then it says so in one line and exits with 1)."""
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    parent = os.getppid()
    # before the session opens, so Zenoh's threads inherit it (swarm/scheduling.py)
    fifo = None if cfg.rt_priority == 0 else scheduling.set_fifo(cfg.rt_priority)
    if fifo is not None:
        log.error("swarm-agent %d: agent.rt_priority=%d not applied: %s", robot_id, cfg.rt_priority, fifo)
    policy = scheduling.current_policy()
    # a server not up yet is waited for, visibly, up to agent.start_timeout_s (swarm/session_wait.py)
    session = session_wait.open_waiting(
        connect,
        who=f"swarm-agent {robot_id}",
        timeout_s=cfg.start_timeout_s,
        stop=stop.is_set,
        credentials=zenoh_config,
    )
    with session:
        agent = Agent(robot_id, cfg, course)  # built once the server answers (the wait says so at once)
        telemetry = Telemetry(agent)
        pub = transport.fast_publisher(session, keys.cmd(world, robot_id))
        reports = transport.report_publisher(session, keys.telemetry(world, robot_id))
        responder = Responder(agent, pub, telemetry, reports)
        done = threading.Event()
        key = keys.sensors(world, robot_id)
        gc.collect()
        gc.freeze()  # start-up objects leave the collector's view: shorter pauses in the loop
        sub = session.declare_subscriber(key, zenoh.handlers.RingChannel(cfg.sensor_queue))
        worker = threading.Thread(target=serve, args=(sub, responder, done), daemon=True)
        worker.start()
        kernel = warm()  # the Agent made it ready: this reads how
        log.info(
            "swarm-agent %d: up, share %.3f kg (kernel: %s in %.2f s)",
            robot_id,
            agent.model.share_mass,
            "filled the cache" if kernel.filled else "loaded",
            kernel.seconds,
        )
        code = _watch(robot_id, cfg, responder, stop, parent, lambda: transport.matched(pub))
        done.set()
        # a blocked recv() holds the subscriber: wake it with a message that never leaves this
        # session, then undeclare (a live subscriber can hang the interpreter at exit)
        session.put(key, WAKE, allowed_destination=zenoh.Locality.SESSION_LOCAL)
        worker.join(1.0)
        if not worker.is_alive():
            sub.undeclare()  # type: ignore[no-untyped-call]
    stats = (
        telemetry.stats()
        | {
            "rejected_messages": responder.rejected,
            "errors": responder.errors,
            "stale_sensor_messages_skipped": responder.skipped,
            "scheduling": {"policy": policy[0], "priority": policy[1], "error": fifo},
        }
        | responder.loop_cpu()
    )
    if stats_path is not None:
        try:
            stats_path.parent.mkdir(parents=True, exist_ok=True)
            stats_path.write_text(json.dumps(stats, indent=2))
        except OSError as exc:  # a full disk: said in one line; the run's record has the rest
            log.error("swarm-agent %d: error: %s", robot_id, write_failure(exc, stats_path))
    return code


SERVER_GONE_S = 1.0  # s: the server's command subscription gone this long means it has ended


def _watch(
    robot_id: int,
    cfg: AgentConfig,
    responder: Responder,
    stop: threading.Event,
    parent: int,
    server_listens: Callable[[], bool] = lambda: True,
) -> int:
    """Wait for a stop; 1 if the server fell silent or ended, 0 otherwise. Time this process
    itself did not run (it was suspended, e.g. SIGSTOP) does not count as the server's silence.
    `server_listens` says whether the server subscribes to this robot's commands: once it has,
    its subscription gone for `SERVER_GONE_S` means the server ended, even before its first
    sensor message."""
    t_start = last_note = resumed = before = time.monotonic()
    seen_server, unseen_since = False, None
    while not stop.wait(0.2):
        if os.getppid() != parent:  # the launcher died: do not linger as an orphan
            return 0
        now = time.monotonic()
        if now - before > 1.0:  # this loop did not run for a while: we were suspended
            resumed = now
        before = now
        if server_listens():
            seen_server, unseen_since = True, None
        elif seen_server:
            unseen_since = unseen_since if unseen_since is not None else now
            if now - unseen_since > SERVER_GONE_S:
                log.error(
                    "swarm-agent %d: the server no longer listens for this robot; the server is gone. "
                    "Exiting",
                    robot_id,
                )
                return 1
        last = responder.last_rx
        if last is not None:
            last = max(last, resumed)
        if last is None:
            if now - t_start > cfg.start_timeout_s:
                log.error(
                    "swarm-agent %d: no sensor message within %g s; is the server running? Exiting",
                    robot_id,
                    cfg.start_timeout_s,
                )
                return 1
            if now - last_note >= 10.0:
                log.info("swarm-agent %d: waiting for the server's first sensor message", robot_id)
                last_note = now
        elif now - last > cfg.sensor_timeout_s:
            log.error(
                "swarm-agent %d: no sensor message for %g s; the server is gone. Exiting",
                robot_id,
                cfg.sensor_timeout_s,
            )
            return 1
    return 0


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(message)


def parser(prog: str = "python -m agents") -> argparse.ArgumentParser:
    a = _Parser(prog=prog, description="one robot's agent")
    a.add_argument("--id", type=int, required=True)
    a.add_argument("--config", type=Path, help="the agent's own JSON config, from the launcher")
    a.add_argument("--connect", default=None, help=f"server endpoint (default {transport.DEFAULT_ENDPOINT})")
    a.add_argument("--world", default=None)
    a.add_argument("--set", dest="sets", action="append", default=[], metavar="agent.KEY=VALUE")
    a.add_argument("--stats", type=Path, help="write the agent's timing and counters here on exit")
    a.add_argument("--zenoh-config", type=Path, help="the agent's own client config with credentials")
    return a


def read_config(path: Path | None, sets: list[str]) -> tuple[AgentConfig, str, CourseConfig | None]:
    """The agent's configuration, world name and course (a leader's only), from the launcher's
    file (or the defaults)."""
    table: Any = {}
    world = keys.DEFAULT_WORLD
    course = None
    if path is not None:
        c = read_json(path, "agent config")
        try:
            table, world = c["agent"], c["world"]
        except (KeyError, TypeError):
            raise UsageError(f"agent config {path} has no [agent] table or world name") from None
        if "course" in c:
            course = from_table(CourseConfig, c["course"], "course", str(path))
    return agent_config(table, sets), world, course


def _main(args: argparse.Namespace) -> int:
    cfg, world, course = read_config(args.config, args.sets)
    if not 0 <= args.id < MAX_ROBOTS:
        raise UsageError(f"--id must be between 0 and {MAX_ROBOTS - 1}, got {args.id}")
    if args.zenoh_config is not None:
        transport.read_config_file(args.zenoh_config)  # missing or unreadable: one line, exit 2
    transport.use_endpoint_runtime()
    return run(
        args.id,
        cfg,
        args.world or world,
        [args.connect or transport.DEFAULT_ENDPOINT],
        args.stats,
        zenoh_config=args.zenoh_config,
        course=course,
    )


def main(argv: list[str] | None = None, prog: str = "python -m agents", errors: str = "swarm") -> int:
    """The agent process's entry point; returns its exit code. `prog` names it in its usage,
    `errors` prefixes its one-line errors."""
    setup_logging()
    call: Callable[[], int] = lambda: _main(parser(prog).parse_args(argv))  # noqa: E731
    return one_line_errors(errors, call)
