"""The physics server process: the spine under Zenoh.

Lockstep loop per 1 ms tick k: publish every robot's sensors for k, wait (up to the timeout) for
every command answering k, apply them and step. In `realtime` mode the wait ends at the tick's
wall-clock deadline instead. A late or missing command reuses the last torque and is counted.

    python -m physics_server --config FILE [--seed K] [--listen tcp/HOST:PORT] [--out DIR]
                             [--duration S] [--zenoh-config FILE]

`FILE` is a resolved configuration (`SwarmConfig` tables, as the launcher writes `config.json`).
"""

from __future__ import annotations

import argparse
import json
import logging
import queue
import signal
import threading
import time
from pathlib import Path

import numpy as np

from physics_server.simulation import Simulation
from swarm import keys, transport
from swarm.config import SwarmConfig
from swarm.errors import UsageError, one_line_errors, setup_logging

log = logging.getLogger("swarm.server")


class CommandInbox:
    """Zenoh callback side: hands each command to the spine and wakes the loop when all are in."""

    def __init__(self, sim: Simulation):
        self.sim = sim
        self.lock = threading.Lock()
        self.all_in = threading.Event()

    def __call__(self, sample) -> None:
        try:
            robot = keys.robot_of(str(sample.key_expr))
        except ValueError:
            with self.lock:
                self.sim.rejected["range"] += 1
            return
        payload = sample.payload.to_bytes()
        with self.lock:
            if self.sim.command(robot, payload) and self.sim.received.all():
                self.all_in.set()


class TickTimer:
    """Per-tick wall time of each phase, in a ring buffer (µs)."""

    PHASES = ("publish", "wait", "step", "tick")

    def __init__(self, size: int = 1 << 16):
        self.buf = np.zeros((size, len(self.PHASES)))
        self.n = 0

    def add(self, *durations: float) -> None:
        self.buf[self.n % len(self.buf)] = durations
        self.n += 1

    def summary(self) -> dict:
        b = self.buf[: min(self.n, len(self.buf))] * 1e6
        if not len(b):
            return {}
        return {
            f"{p}_{stat}_us": float(f(b[:, j]))
            for j, p in enumerate(self.PHASES)
            for stat, f in (("p50", np.median), ("p99", lambda x: np.percentile(x, 99)), ("mean", np.mean))
        }


def serve(
    cfg: SwarmConfig,
    seed: int,
    listen: list[str],
    out_dir: Path | None,
    duration: float | None,
    expect_script: int = 0,
    zenoh_config: Path | None = None,
) -> int:
    """Run the world until `duration` (None: until SIGINT/SIGTERM). Returns an exit code."""
    sim = Simulation(cfg, seed)
    world, n = cfg.scenario.world, sim.n
    scfg = cfg.server
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    leader_q: queue.SimpleQueue[bytes] = queue.SimpleQueue()
    inbox = CommandInbox(sim)
    timer = TickTimer()
    errors: list[str] = []
    session = (
        transport.open_from_file(zenoh_config)
        if zenoh_config is not None
        else transport.open_session(listen=listen)
    )
    with session:
        sensor_pubs = [transport.fast_publisher(session, keys.sensors(world, i)) for i in range(n)]
        state_pub = session.declare_publisher(keys.world_state(world))
        # one subscription per robot, not a wildcard: under access control a robot may only
        # learn of subscribers on its own command key, and a publisher that hears of none drops
        subs = [session.declare_subscriber(keys.cmd(world, i), inbox) for i in range(n)]
        subs.append(
            session.declare_subscriber(
                keys.leader_wrench(world), lambda s: leader_q.put(s.payload.to_bytes())
            )
        )
        where = f"via {zenoh_config}" if zenoh_config is not None else ", ".join(listen)
        log.info(f"swarm-server: listening on {where} world={world} robots={n}")

        def drain_leader() -> int:
            got = 0
            while True:
                try:
                    payload = leader_q.get_nowait()
                except queue.Empty:
                    return got
                with inbox.lock:
                    err = sim.leader_message(payload)
                if err:
                    errors.append(err)
                    log.error(f"swarm-server: rejected leader message: {err}")
                got += 1

        # Ready: offer tick 0 until every agent has answered it (and the script has arrived).
        t_ready = time.monotonic()
        scripted = 0
        with inbox.lock:  # read once: re-reading would draw new noise and break determinism
            offer = [sim.sensor_message(i) for i in range(n)]
        while not stop.is_set():
            scripted += drain_leader()
            with inbox.lock:
                for i in range(n):
                    if not sim.received[i]:
                        sensor_pubs[i].put(offer[i])
            if inbox.all_in.wait(0.05) and scripted >= expect_script:
                break
            if time.monotonic() - t_ready > scfg.ready_timeout_s:
                log.error(
                    f"swarm-server: error: only {int(sim.received.sum())} of {n} agents answered "
                    f"within {scfg.ready_timeout_s} s"
                )
                return 1
        if stop.is_set():
            return 0
        log.info(f"swarm-server: ready, {n} agents answering")
        ticks = None if duration is None else round(duration / sim.world.model.opt.timestep)
        timeout, realtime = scfg.command_timeout_s, scfg.mode == "realtime"
        dt = sim.world.model.opt.timestep
        wall0 = time.perf_counter()
        first, failure = True, None
        try:
            while not stop.is_set() and (ticks is None or sim.tick < ticks):
                t0 = time.perf_counter()
                drain_leader()
                if not first:  # tick 0's sensors went out and were answered in the ready phase
                    inbox.all_in.clear()
                    for i in range(n):
                        sensor_pubs[i].put(sim.sensor_message(i))
                first = False
                t1 = time.perf_counter()
                wait = (wall0 + (sim.tick + 1) * dt - t1) if realtime else timeout
                inbox.all_in.wait(max(wait, 0.0))
                t2 = time.perf_counter()
                with inbox.lock:
                    sim.step()
                    if sim.tick % sim.record_every == 0:
                        state_pub.put(sim.world_state_message())
                t3 = time.perf_counter()
                timer.add(t1 - t0, t2 - t1, t3 - t2, t3 - t0)
                if realtime and (lag := wall0 + sim.tick * dt - time.perf_counter()) > 0:
                    time.sleep(lag)
        except Exception as exc:  # keep what was recorded, report in one line, exit non-zero
            failure = f"{type(exc).__name__}: {exc}"
            log.error(f"swarm-server: error at t={sim.time:.3f} s: {failure}")
        wall = time.perf_counter() - wall0
        for s in subs:
            s.undeclare()
    stats = sim.stats() | {
        "wall_time_s": wall,
        "rtf": sim.time / wall if wall > 0 else 0.0,
        "mode": scfg.mode,
        "seed": seed,
        "robots": n,
        "leader_errors": errors,
        "timing": timer.summary(),
        "failure": failure,
    }
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        sim.recorder.save(out_dir / "trajectory.npz")
        (out_dir / "server.json").write_text(json.dumps(stats, indent=2))
    log.info(
        f"swarm-server: stopped at t={sim.time:.3f} s, rtf {stats['rtf']:.2f}, "
        f"missed {sim.missed}, clamped {stats['clamped_commands']}"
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
    return p


def read_config(path: Path) -> SwarmConfig:
    """A resolved configuration from a JSON file of `SwarmConfig` tables."""
    try:
        tables = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise UsageError(f"cannot read config {path}: {exc}") from None
    return SwarmConfig.from_tables(tables, str(path))


def run(cfg: SwarmConfig, args: argparse.Namespace) -> int:
    """Serve `cfg` with the process options in `args` (as `parser()` gives them)."""
    if args.zenoh_config is not None and not args.zenoh_config.is_file():
        raise UsageError(f"zenoh config {args.zenoh_config} not found")
    transport.use_endpoint_runtime()
    return serve(
        cfg,
        args.seed,
        [args.listen or transport.DEFAULT_ENDPOINT],
        args.out,
        args.duration,
        args.expect_script,
        args.zenoh_config,
    )


def main(argv: list[str] | None = None, prog: str = "swarm") -> int:
    """The server process's entry point; returns its exit code."""
    setup_logging()

    def call() -> int:
        args = parser(prog).parse_args(argv)
        return run(read_config(args.config), args)

    return one_line_errors(prog, call)
