"""The lockstep loop's parts (physics_server/server.py): the command inbox a tick waits on, the
lockstep wait with its re-offers and watchdog, real time's pacing and overruns, the record's writes
deferred to while the agents compute, and the per-phase tick timer."""

from __future__ import annotations

import functools
import logging
import math
import queue
import threading
import time
import warnings
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from physics_server.record_writer import RecordWriter
from physics_server.simulation import Simulation
from swarm import keys
from swarm import record_format as fmt
from swarm.config import ServerConfig

log = logging.getLogger("swarm.server")


class CommandInbox:
    """Zenoh callback side: hands each command to the spine and wakes the loop when every
    robot the tick waits for has answered."""

    def __init__(self, sim: Simulation):
        self.sim = sim
        self.lock = threading.Lock()
        self.all_in = threading.Event()
        # for the timing's `answer`: when each tick's sensors went out, and its last answer came
        self.sent: dict[int, float] = {}
        self.last_in: dict[int, float] = {}

    def __call__(self, sample: Any) -> None:
        try:
            robot = keys.robot_of(str(sample.key_expr))
        except ValueError:
            with self.lock:
                self.sim.rejected["range"] += 1
            return
        payload = sample.payload.to_bytes()
        info = sample.source_info
        source = str(info.source_id) if info is not None else None
        with self.lock:
            if self.sim.command(robot, payload, source):
                self.last_in[self.sim.arrived] = time.perf_counter()
                if not self.sim.waiting_for.any():
                    self.all_in.set()

    def answer_time(self, tick: int) -> float:
        """Seconds from tick `tick`'s sensors going out to its last accepted answer (NaN if
        either is unknown: the ready phase's tick, or a robot that did not answer); forgets
        that tick and every older one."""
        sent, last = self.sent.pop(tick, math.nan), self.last_in.pop(tick, math.nan)
        for d in (self.sent, self.last_in):
            for k in [k for k in d if k < tick]:
                del d[k]
        return last - sent


class Deferred:
    """Samples and events of the spine, held until the loop has sent the next tick's sensors:
    they are written while the agents compute, not between a command and the next step."""

    def __init__(self, writer: RecordWriter):
        self.writer = writer
        self.items: list[Callable[[], None]] = []
        # its own lock, not the spine's: the loop writes every tick, and the spine's lock is then
        # busy with the commands coming in
        self.lock = threading.Lock()

    def sample(self, s: fmt.Sample) -> None:
        with self.lock:
            self.items.append(functools.partial(self.writer.sample, s))

    def event(self, e: fmt.Event) -> None:
        with self.lock:
            self.items.append(functools.partial(self.writer.event, e))

    def write(self) -> None:
        """Write what is held, in the order it came."""
        with self.lock:
            items, self.items = self.items, []
        for write in items:
            write()


def drained(q: queue.Queue[Any]) -> Iterator[Any]:
    """Every item waiting in `q` now, without blocking."""
    while True:
        try:
            yield q.get_nowait()
        except queue.Empty:
            return


class Overruns:
    """Real time: which of the last `window` ticks overran their period."""

    def __init__(self, window: int):
        self.ring = np.full(window, False)
        self.k = 0
        self.total = 0

    def add(self, overran: bool) -> None:
        self.ring[self.k % len(self.ring)] = overran
        self.k += 1
        self.total += overran

    def fraction(self) -> float:
        """Over the last full window (0 before one has passed)."""
        return float(self.ring.mean()) if self.k >= len(self.ring) else 0.0


class TickTimer:
    """Per-tick wall time of each phase, in a ring buffer (µs)."""

    # publish, wait and step split the tick; `work` is the server's own (publish + step);
    # `answer` is from a tick's sensors going out to the last answer to it (the agents' side)
    PHASES = ("publish", "wait", "step", "tick", "work", "answer")

    def __init__(self, size: int = 1 << 16):
        self.buf = np.full((size, len(self.PHASES)), 0.0)  # written now: memory flat from the start
        self.n = 0

    def add(self, *durations: float) -> None:
        self.buf[self.n % len(self.buf)] = durations
        self.n += 1

    def summary(self) -> dict:
        b = self.buf[: min(self.n, len(self.buf))] * 1e6
        if not len(b):
            return {}
        with warnings.catch_warnings():  # a phase never measured (all NaN) is NaN, quietly
            warnings.simplefilter("ignore", RuntimeWarning)
            return self._stats(b)

    def _stats(self, b: np.ndarray) -> dict:
        return {
            f"{p}_{stat}_us": float(f(b[:, j]))
            for j, p in enumerate(self.PHASES)
            for stat, f in (
                ("p50", np.nanmedian),
                ("p99", lambda x: np.nanpercentile(x, 99)),
                ("mean", np.nanmean),
            )
        }


def wait_lockstep(
    sim: Simulation,
    inbox: CommandInbox,
    pubs: list[Any],
    offers: list[list[bytes]],
    cfg: ServerConfig,
    router_gone: Callable[[], bool],
) -> bool:
    """Lockstep: wait for every active robot's command due at this step. Every
    `command_timeout_s` the sensors of the ticks not yet answered (`offers`, oldest first: with
    one tick of latency, the previous tick's and this one's) go out again to every active robot,
    the same bytes: a lost message is re-offered, and the agents that answered hear from the
    server. After `watchdog_s` the robots still silent are latched into a safe stop and the rest
    go on. False if the router is gone."""
    t_start = time.monotonic()
    while not inbox.all_in.wait(cfg.command_timeout_s):
        waited = time.monotonic() - t_start
        with inbox.lock:
            silent = np.flatnonzero(sim.waiting_for)
            if not len(silent):
                return True
            if waited >= cfg.watchdog_s:
                for i in silent:
                    sim.stop(int(i), f"no answer for {cfg.watchdog_s:g} s")
                return True
            active = np.flatnonzero(~sim.guards.stopped)
        for offer in offers:
            for i in active:
                pubs[i].put(offer[i])
        if router_gone():
            return False
    return True


STEP_GUARD_S = 100e-6  # s: beside twice the step's running mean, the room left for the step


def step_room(step_estimate: float) -> float:
    """Real time: how long before the deadline the wait for commands ends (s), so the step
    still fits. The step's running mean alone left no room for its tail: each answer that came
    at the edge of the wait made the tick overrun. With one tick of latency an answer that misses
    this step is applied at the next, two ticks old."""
    return 2.0 * step_estimate + STEP_GUARD_S


def pace(start: float, dt: float, overruns: Overruns, limit: float) -> tuple[float, str | None]:
    """Real time: the next tick's start, and a failure once the machine cannot keep up. A tick
    that ran past its period is an overrun: the schedule slips (the next tick starts now), it
    never runs a burst of ticks to catch up."""
    now = time.perf_counter()
    deadline = start + dt
    overran = now > deadline
    overruns.add(overran)
    if overran:
        if overruns.total == 1:
            log.warning("swarm-server: a tick overran its period; the schedule slips (counted as overruns)")
        frac = overruns.fraction()
        if frac > limit:
            return now, (
                f"real time not held: {100 * frac:.0f} % of the ticks of the last second overran; "
                "use lockstep or fewer robots"
            )
        return now, None
    time.sleep(max(deadline - time.perf_counter(), 0.0))
    return deadline, None
