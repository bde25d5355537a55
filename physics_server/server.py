"""The physics server process: the spine under Zenoh.

Lockstep loop per 1 ms tick k: publish every robot's sensors for k, wait (up to the timeout) for
every command due at step k, apply them and step. With `server.latency_ticks = 1` (the default)
the commands due at step k answer tick k−1: the agents computed them while the server stepped.
In `realtime` mode the wait ends at the tick's wall-clock deadline instead, and each robot's
newest command young enough is applied (physics_server/command_window.py). A robot with none
keeps its last torque, and that is counted.

    python -m physics_server --config FILE [--seed K] [--listen tcp/HOST:PORT] [--out DIR]
                             [--duration S] [--zenoh-config FILE] [--foxglove [HOST:]PORT]

`FILE` is a resolved configuration (`SwarmConfig` tables, as the launcher writes `config.json`).
"""

from __future__ import annotations

import argparse
import functools
import gc
import json
import logging
import math
import queue
import signal
import threading
import time
import traceback
from pathlib import Path
from typing import Any

from physics_server import lockstep
from physics_server.foxglove_live import LiveServer, parse_address
from physics_server.leader import ERROR_LINES
from physics_server.record_writer import RecordWriter
from physics_server.simulation import Simulation
from swarm import keys, protocol, scheduling, session_wait, telemetry_codec, transport, wire
from swarm import record_format as fmt
from swarm.config import SwarmConfig
from swarm.errors import UsageError, one_line_errors, setup_logging, write_failure
from swarm.json_file import read_json

log = logging.getLogger("swarm.server")

# A stopped robot's agent, perhaps frozen, gets its sensors every this many ticks only: enough to
# know the server lives, too few to flood a process that does not read them.
STOPPED_SENSOR_EVERY = 100
# Leader and operator messages waiting for the loop (it drains them every tick, or every 0.5 s
# while a lockstep tick waits): more are dropped and counted, so a flood cannot fill memory.
INBOX_LIMIT = 1000


def serve(
    cfg: SwarmConfig,
    seed: int,
    listen: list[str],
    out_dir: Path | None,
    duration: float | None,
    expect_script: int = 0,
    zenoh_config: Path | None = None,
    foxglove: tuple[str, int] | None = None,
) -> int:
    """Run the world until `duration` (None: until SIGINT/SIGTERM). Returns an exit code. With
    `out_dir`, the run's record streams to `out_dir/record.mcap` and its counters go to
    `out_dir/server.json` at the end; the record is closed whatever happens. With `foxglove`
    (host, port) too, the record's channels are served live on Foxglove's WebSocket protocol
    (physics_server/foxglove_live.py)."""
    if foxglove is not None and out_dir is None:
        raise UsageError("--foxglove serves the run's record live: it needs --out DIR")
    sim = Simulation(cfg, seed)
    writer = live = None
    if out_dir is not None:
        writer = RecordWriter(out_dir / fmt.RECORD_FILE, cfg, sim.world, seed)
    try:
        if writer is not None and foxglove is not None:
            try:
                live = LiveServer(writer, *foxglove, name=f"force-swarm world {cfg.scenario.world}")
            except UsageError:
                writer.discard()  # the run never started: no record of it
                raise
            log.info(f"swarm-server: foxglove live on {live.url}")
        return _serve(cfg, sim, seed, listen, out_dir, duration, expect_script, zenoh_config, writer)
    finally:
        if live is not None:
            live.stop()
        if writer is not None:
            try:
                writer.close()  # a no-op after a clean end
            except Exception:  # a write that failed already said so, in one line (`_serve`)
                writer.closed = True


def _serve(
    cfg: SwarmConfig,
    sim: Simulation,
    seed: int,
    listen: list[str],
    out_dir: Path | None,
    duration: float | None,
    expect_script: int,
    zenoh_config: Path | None,
    writer: RecordWriter | None,
) -> int:
    world, n = cfg.scenario.world, sim.n
    scfg = cfg.server
    # before the session opens: Zenoh's threads, started with it, inherit the class, and the
    # commands arrive on one of them (physics_server/scheduling.py)
    fifo = None if scfg.rt_priority == 0 else scheduling.set_fifo(scfg.rt_priority)
    if fifo is not None:
        log.error(f"swarm-server: server.rt_priority={scfg.rt_priority} not applied: {fifo}")
    policy = scheduling.current_policy()
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    # bounded between drains: a flood beyond them is dropped and counted (`rate`)
    leader_q: queue.Queue[bytes] = queue.Queue(maxsize=INBOX_LIMIT)
    operator_q: queue.Queue[bytes] = queue.Queue(maxsize=INBOX_LIMIT)
    inbox = lockstep.CommandInbox(sim)
    timer = lockstep.TickTimer()
    telemetry_q: queue.Queue[tuple[int, bytes]] = queue.Queue(maxsize=INBOX_LIMIT)
    contexts = [-1] * sim.n  # each robot's context as its telemetry last said (for monitors)
    deferred = lockstep.Deferred(writer) if writer is not None else None
    wrote_ok = True  # the record is being written (False once a write failed: `record_failed`)
    if deferred is not None:
        sim.attach(deferred)
    # a client of a separate router must notice the router leaving; a session that is the
    # router itself (the server enforcing access control) has none to lose
    via_router = zenoh_config is not None and transport.config_mode(zenoh_config) == "client"
    if via_router:  # the router not up yet is waited for, visibly (swarm/session_wait.py)
        session = session_wait.open_waiting(
            who="swarm-server",
            peer="the router",
            timeout_s=scfg.ready_timeout_s,
            stop=stop.is_set,
            credentials=zenoh_config,
        )
    elif zenoh_config is not None:
        session = transport.open_from_file(zenoh_config)
    else:
        session = transport.open_session(listen=listen)
    with session:
        sensor_pubs = [transport.fast_publisher(session, keys.sensors(world, i)) for i in range(n)]
        state_pub = session.declare_publisher(keys.world_state(world))
        # one subscription per robot, not a wildcard: under access control a robot may only
        # learn of subscribers on its own command key, and a publisher that hears of none drops
        # every callback here only checks and stores: it runs on Zenoh's network thread
        direct = transport.on_network_thread
        subs = [session.declare_subscriber(keys.cmd(world, i), direct(inbox)) for i in range(n)]
        subs.append(
            session.declare_subscriber(keys.leader_wrench(world), direct(lambda s: enqueue(leader_q, s)))
        )
        subs.append(
            session.declare_subscriber(keys.operator(world), direct(lambda s: enqueue(operator_q, s)))
        )
        # what a viewer rebuilds the world from (launch/viz/view.py): the resolved config, on query
        description = protocol.encode_description(world, cfg.to_tables())
        describer = session.declare_queryable(
            keys.world_description(world), lambda q: q.reply(q.key_expr, description)
        )
        where = ", ".join(listen)
        if zenoh_config is not None:
            where = f"via {zenoh_config}" if via_router else f"{zenoh_config} (its own router)"
        log.info(f"swarm-server: listening on {where} world={world} robots={n}")

        def enqueue(q: queue.Queue[Any], sample: Any, robot: int | None = None) -> None:
            """A message into its bounded inbox (robot i's telemetry tagged with i); a flood
            beyond the bound is dropped and counted (`rate`)."""
            payload = sample.payload.to_bytes()
            try:
                q.put_nowait(payload if robot is None else (robot, payload))
            except queue.Full:
                with inbox.lock:
                    sim.rejected["rate"] += 1

        if deferred is not None:  # each agent's own telemetry, for the record
            for i in range(n):
                key = keys.telemetry(world, i)
                subs.append(
                    session.declare_subscriber(key, direct(functools.partial(enqueue, telemetry_q, robot=i)))
                )

        def record_failed(exc: Exception) -> str:
            """The record could not be written: every active robot braked, one line, the raw
            error after it in this log; returns the run's failure."""
            path = writer.path if writer is not None else "the record"
            what = write_failure(exc, path) + "; every robot braked, the run ends"
            for i in range(n):
                if not sim.guards.stopped[i]:
                    sim.stop(i, "the record could not be written")
            log.error(f"swarm-server: error at t={sim.time:.3f} s: {what}")
            log.info(f"swarm-server: (the writer said: {type(exc).__name__}: {exc})")
            nonlocal wrote_ok
            wrote_ok = False
            return what

        def write_record() -> None:
            """What the spine and the agents' telemetry produced since the last call."""
            if deferred is None:
                return
            deferred.write()
            for i, payload in lockstep.drained(telemetry_q):
                try:
                    rep = telemetry_codec.decode_telemetry(payload)
                except wire.ProtocolError as exc:
                    with inbox.lock:
                        sim.rejected[exc.reason] += 1
                    continue
                if rep.switches:
                    contexts[i] = rep.switches[-1].target
                elif contexts[i] < 0:  # its first report: every agent starts in context 0
                    contexts[i] = 0
                msg, events = fmt.agent_report(i, rep)
                deferred.writer.agent_log(i, rep.t, msg)
                for e in events:
                    deferred.writer.event(e)

        def drain_leader() -> int:
            got = 0
            for payload in lockstep.drained(leader_q):
                with inbox.lock:
                    err = sim.leader_message(payload)
                    count = sim.leader.error_count
                if err and count <= ERROR_LINES:  # the first few in a line each, then only counted
                    log.error(f"swarm-server: rejected leader message: {err}")
                    if count == ERROR_LINES:
                        log.error("swarm-server: further rejected leader messages are only counted")
                got += 1
            return got

        def drain_operator() -> None:
            for payload in lockstep.drained(operator_q):
                try:
                    cmd = protocol.decode_operator(payload)
                except wire.ProtocolError as exc:
                    with inbox.lock:
                        sim.rejected[exc.reason] += 1
                    continue
                with inbox.lock:
                    err = sim.operator(cmd)
                if err:
                    log.error(f"swarm-server: operator {cmd.action} refused: {err}")

        def router_gone() -> bool:
            return via_router and not session.info.routers_zid()

        gc.collect()
        gc.freeze()  # start-up objects leave the collector's view: shorter pauses in the loop
        # Ready: offer tick 0 until every agent has answered it (and the script has arrived).
        sim.realtime = False  # in lockstep until the warm-up ends (below)
        t_ready = time.monotonic()
        scripted = 0
        with inbox.lock:  # read once: re-reading would draw new noise and break determinism
            offer = sim.sensor_messages()
        last_offer = -math.inf
        while not stop.is_set():
            scripted += drain_leader()
            now = time.monotonic()
            with inbox.lock:  # the unanswered at once; everyone now and then, to keep them alive
                everyone = now - last_offer >= scfg.command_timeout_s
                for i in range(n):
                    if everyone or not sim.received[i]:
                        sensor_pubs[i].put(offer[i])
                last_offer = now if everyone else last_offer
            if inbox.all_in.wait(0.05) and scripted >= expect_script:
                break
            if now - t_ready > scfg.ready_timeout_s:
                log.error(
                    f"swarm-server: error: only {int(sim.received.sum())} of {n} agents answered "
                    f"within {scfg.ready_timeout_s:g} s"
                )
                return 1
            if router_gone():
                log.error("swarm-server: error: the router is gone")
                return 1
        if stop.is_set():
            return 0
        log.info(f"swarm-server: ready, {n} agents answering")
        ticks = None if duration is None else round(duration / sim.world.model.opt.timestep)
        dt = sim.world.model.opt.timestep
        realtime = False  # real time starts after a short lockstep warm-up (every path hot)
        warmup_ticks = round(scfg.realtime_warmup_s / dt) if scfg.mode == "realtime" else None
        overruns = lockstep.Overruns(round(1.0 / dt))
        step_estimate = 0.0  # s: a running estimate of the time a step takes (real time)
        wall0 = time.perf_counter()
        cpu0 = time.process_time()  # this process's CPU (every thread's), from here to the loop's end
        start = wall0  # real time: when the current tick is scheduled to start
        first, failure = True, None
        prev_offer = offer  # the sensors of the tick before (re-offered with this one's)
        latent = scfg.latency_ticks > 0
        try:
            while not stop.is_set() and (ticks is None or sim.tick < ticks):
                if warmup_ticks is not None and not realtime and sim.tick >= warmup_ticks:
                    realtime = sim.realtime = True
                    start = time.perf_counter()
                t0 = time.perf_counter()
                drain_leader()
                drain_operator()
                if not first:  # tick 0's sensors went out and were answered in the ready phase
                    inbox.all_in.clear()
                    with inbox.lock:
                        prev_offer, offer = offer, sim.sensor_messages()
                        quiet = sim.tick % STOPPED_SENSOR_EVERY and sim.guards.stopped.any()
                        skip = sim.guards.stopped.tolist() if quiet else None
                    for i in range(n):  # a stopped robot's agent hears from the server at 10 Hz
                        if skip is None or not skip[i]:
                            sensor_pubs[i].put(offer[i])
                    inbox.sent[sim.tick] = time.perf_counter()
                first = False
                try:
                    write_record()  # while the agents compute
                except Exception as exc:  # a full disk, say: brake every robot and end, in one line
                    failure = record_failed(exc)
                    break
                t1 = time.perf_counter()
                with inbox.lock:
                    waiting = bool(sim.waiting_for.any())  # no active robot: nothing to wait for
                if not waiting:
                    pass
                elif realtime:  # wait at most until the tick's deadline, less room for the step
                    inbox.all_in.wait(max(start + dt - lockstep.step_room(step_estimate) - t1, 0.0))
                elif not lockstep.wait_lockstep(
                    sim, inbox, sensor_pubs, [prev_offer, offer] if latent else [offer], scfg, router_gone
                ):
                    failure = "the router is gone"
                    log.error(f"swarm-server: error at t={sim.time:.3f} s: {failure}; ending the run")
                    break
                t2 = time.perf_counter()
                answer = inbox.answer_time(sim.window.due_tick(0, sim.tick))
                with inbox.lock:
                    sim.step()
                    if sim.tick % sim.record_every == 0:
                        state_pub.put(sim.world_state_message(contexts))
                t3 = time.perf_counter()
                timer.add(t1 - t0, t2 - t1, t3 - t2, t3 - t0, t1 - t0 + t3 - t2, answer)
                if realtime:
                    step_estimate += 0.05 * (t3 - t2 - step_estimate)
                    start, failure = lockstep.pace(start, dt, overruns, scfg.overrun_limit)
                    if failure is not None:
                        log.error(f"swarm-server: {failure}")
                        break
                if sim.tick % 500 == 0 and router_gone():
                    failure = "the router is gone"
                    log.error(f"swarm-server: error at t={sim.time:.3f} s: {failure}; ending the run")
                    break
        except Exception as exc:  # keep what was recorded, report in one line, exit non-zero
            failure = f"an internal error stopped the loop ({exc or 'no message'}; a bug: please report it)"
            log.error(f"swarm-server: error at t={sim.time:.3f} s: {failure}")
            where = "; ".join(
                f"{f.filename}:{f.lineno} {f.name}" for f in traceback.extract_tb(exc.__traceback__)[-3:]
            )
            log.info(f"swarm-server: (the error was {type(exc).__name__}: {exc}, at {where})")
        wall = time.perf_counter() - wall0
        loop_cpu = time.process_time() - cpu0
        for s in subs:
            s.undeclare()
        describer.undeclare()
        if wrote_ok:
            try:
                write_record()
            except Exception as exc:
                failure = failure or record_failed(exc)
    stats = sim.stats() | {
        "wall_time_s": wall,
        "loop_cpu_s": loop_cpu,  # user + sys of every thread over the stepping loop (`ticks`)
        "rtf": sim.time / wall if wall > 0 else 0.0,
        "mode": scfg.mode,
        "seed": seed,
        "robots": n,
        "leader_errors": sim.leader.errors,
        "timing": timer.summary(),
        "overruns": overruns.total,
        "scheduling": {"policy": policy[0], "priority": policy[1], "error": fifo},
        "failure": failure,
    }
    if out_dir is not None:
        try:
            out_dir.mkdir(parents=True, exist_ok=True)
            (out_dir / "server.json").write_text(json.dumps(stats, indent=2))
        except OSError as exc:
            log.error(f"swarm-server: error: {write_failure(exc, out_dir / 'server.json')}")
    if writer is not None and wrote_ok:
        try:
            writer.close(stats, sim.time)
        except Exception as exc:  # what reached the disk stays readable to its last chunk
            log.error(f"swarm-server: error: {write_failure(exc, writer.path)}")
            log.info(f"swarm-server: (the writer said: {type(exc).__name__}: {exc})")
    stopped_robots: list[int] = stats["stopped_robots"]  # type: ignore[assignment]
    n_stopped = len(stopped_robots)
    log.info(
        f"swarm-server: stopped at t={sim.time:.3f} s, rtf {stats['rtf']:.2f}, "
        f"missed {sim.missed}, clamped {stats['clamped_commands']}"
        + (f", overran {overruns.total} ticks" if realtime else "")
        + (f", {n_stopped} robot(s) in a safe stop" if n_stopped else "")
    )
    return 0 if failure is None else 1


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(message)


def parser(prog: str = "python -m physics_server") -> argparse.ArgumentParser:
    p = _Parser(prog=prog, description="the physics server")
    p.add_argument(
        "--config", type=Path, required=True, help="a resolved configuration (the launcher's config.json)"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--listen", default=None, help=f"endpoint (default {transport.DEFAULT_ENDPOINT})")
    p.add_argument("--out", type=Path)
    p.add_argument("--duration", type=float, help="sim seconds (default: run until stopped)")
    p.add_argument("--expect-script", type=int, default=0, help=argparse.SUPPRESS)
    p.add_argument("--zenoh-config", type=Path, help="a complete Zenoh config (e.g. a router client)")
    p.add_argument(
        "--foxglove",
        type=_foxglove_address,
        metavar="[HOST:]PORT",
        help="serve the record's channels live over Foxglove's WebSocket protocol (needs --out; 0: any port)",
    )
    return p


def _foxglove_address(text: str) -> tuple[str, int]:
    """`--foxglove`'s value (`parse_address`), refused as argparse refuses a bad option."""
    try:
        return parse_address(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def read_config(path: Path) -> SwarmConfig:
    """A resolved configuration from a JSON file of `SwarmConfig` tables."""
    return SwarmConfig.from_tables(read_json(path, "config"), str(path))


def run(cfg: SwarmConfig, args: argparse.Namespace) -> int:
    """Serve `cfg` with the process options in `args` (as `parser()` gives them)."""
    if args.zenoh_config is not None:
        transport.read_config_file(args.zenoh_config)  # missing or unreadable: one line, exit 2
    transport.use_endpoint_runtime()
    return serve(
        cfg,
        args.seed,
        [args.listen or transport.DEFAULT_ENDPOINT],
        args.out,
        args.duration,
        args.expect_script,
        args.zenoh_config,
        getattr(args, "foxglove", None),  # `swarm server` has no --foxglove
    )


def main(argv: list[str] | None = None, prog: str = "swarm") -> int:
    """The server process's entry point; returns its exit code (its errors begin "swarm-server:")."""
    setup_logging()

    def call() -> int:
        args = parser(prog).parse_args(argv)
        return run(read_config(args.config), args)

    return one_line_errors("swarm-server", call)
