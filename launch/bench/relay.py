"""A TCP relay on loopback that holds every chunk for a delay: network latency made in user space,
since this kernel has no netem (docs/relay.md).

Each accepted connection gets one of its own to the target, and both directions are forwarded.
A chunk read from either side is written `delay_ms ± jitter_ms` (uniform, seeded) after it
arrived, never before the chunk ahead of it (release = max(previous release, arrival + drawn
delay)): a stream keeps its order. At most `cap_bytes` are held per direction of a connection;
when that is full the relay reads nothing more from that side until its writes drain, so TCP's
own flow control pushes back on the sender (nothing is dropped). An end of stream is passed on
after the bytes ahead of it (a half-close stays a half-close); a reset or a failed write closes
the connection both ways. At most MAX_CONNECTIONS are relayed at once; another is closed at once.

    python -m launch.bench.relay --listen PORT --to HOST:PORT --delay D --jitter J [--seed K]
                                 [--stats FILE]

D and J are ms, one way. Its first line says where it listens. SIGTERM, SIGINT or the end of
its parent process ends it, with its measured holds in one line (and, with `--stats FILE`, JSON).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import ipaddress
import json
import logging
import math
import os
import random
import selectors
import signal
import sys
import threading
from array import array
from pathlib import Path
from typing import Any

from swarm.errors import UsageError, one_line_errors, setup_logging

log = logging.getLogger("swarm.relay")

CHUNK_BYTES = 64 * 1024  # the most read at once
DEFAULT_CAP_BYTES = 4 * 1024 * 1024  # held per direction of a connection
MAX_DELAY_MS = 10_000.0
MAX_CONNECTIONS = 64  # at once: select() takes descriptors below 1024
MAX_SAMPLES = 1_000_000  # holds kept per direction (8 MB); past it, a seeded uniform sample
CONNECT_TIMEOUT_S = 5.0
THREAD_TIMEOUT_S = 10.0  # to come up, and to go down
PARENT_POLL_S = 0.2  # how often the process looks whether its parent is still there


def loopback(host: str, what: str) -> str:
    """`host` (an IP literal, or "localhost" for 127.0.0.1) if it is loopback, else ValueError."""
    name = "127.0.0.1" if host == "localhost" else host.strip("[]")
    with contextlib.suppress(ValueError):
        if ipaddress.ip_address(name).is_loopback:
            return name
    raise ValueError(f"the relay works on loopback only: {what} {host!r} is not a loopback address")


class Holds:
    """One direction's counts: chunks, bytes, the hold of each chunk and the most bytes held."""

    def __init__(self, seed: int):
        self.chunks = self.bytes = self.peak_held = 0
        self.min_s, self.max_s = math.inf, 0.0
        self._samples = array("d")
        self._rng, self._lock = random.Random(seed), threading.Lock()

    def record(self, size: int, hold_s: float) -> None:
        """Count one chunk of `size` bytes, held `hold_s` seconds from arrival to write."""
        with self._lock:
            self.chunks, self.bytes = self.chunks + 1, self.bytes + size
            self.min_s, self.max_s = min(self.min_s, hold_s), max(self.max_s, hold_s)
            if len(self._samples) < MAX_SAMPLES:
                self._samples.append(hold_s)
            elif (k := self._rng.randrange(self.chunks)) < MAX_SAMPLES:
                self._samples[k] = hold_s

    def summary(self) -> dict[str, Any]:
        """Chunks, bytes, peak bytes held, and the hold's p50, p99, min, max (ms; None if no chunk)."""
        with self._lock:
            s, low, high = sorted(self._samples), self.min_s, self.max_s
            out = {"chunks": self.chunks, "bytes": self.bytes, "peak_held_bytes": self.peak_held}
        names = ("hold_p50_ms", "hold_p99_ms", "hold_min_ms", "hold_max_ms")
        if not s:
            return out | dict.fromkeys(names)
        holds = (s[len(s) // 2], s[min(len(s) - 1, int(0.99 * len(s)))], low, high)
        return out | {k: round(1e3 * v, 4) for k, v in zip(names, holds)}


class Relay:
    """The relay in a thread of its own with its own event loop: `start()` returns the bound
    port, `stop()` closes every socket and joins the thread; or `with Relay(...) as relay:`."""

    def __init__(
        self,
        *,
        target_host: str,
        target_port: int,
        delay_ms: float,
        jitter_ms: float = 0.0,
        listen_port: int = 0,
        listen_host: str = "127.0.0.1",
        seed: int = 0,
        cap_bytes: int = DEFAULT_CAP_BYTES,
    ):
        """A relay, not started yet; ValueError, in one line, on a bad value.

        Args:
            target_host: the address each connection is forwarded to (loopback).
            target_port: its port.
            delay_ms: each chunk's mean hold (ms, 0 to MAX_DELAY_MS).
            jitter_ms: the hold is uniform in delay ± jitter (ms, 0 to `delay_ms`).
            listen_port: where clients connect (0: a free one, `port` once started).
            listen_host: the address it listens on (loopback).
            seed: of the drawn holds.
            cap_bytes: the most held per direction of a connection (bytes, CHUNK_BYTES to 1 GiB).
        """
        self.target_host, self.listen_host = loopback(target_host, "target"), loopback(listen_host, "listen")
        checks = [
            (0 < target_port <= 65535, f"the target port must be 1 to 65535, got {target_port}"),
            (0 <= listen_port <= 65535, f"the listen port must be 0 to 65535, got {listen_port}"),
            (0 <= jitter_ms <= delay_ms <= MAX_DELAY_MS, f"need 0 ≤ jitter ≤ delay ≤ {MAX_DELAY_MS:g} ms"),
            (CHUNK_BYTES <= cap_bytes <= 1 << 30, f"cap_bytes must be {CHUNK_BYTES} to 1 GiB"),
        ]
        for ok, why in checks:  # NaN fails the comparisons
            if not ok:
                raise ValueError(f"{why} (delay {delay_ms} ± {jitter_ms} ms, cap {cap_bytes} B)")
        self.target_port, self.port, self.cap = target_port, listen_port, cap_bytes
        self.delay_ms, self.jitter_ms, self.seed = delay_ms, jitter_ms, seed
        # client → target, target → client, and both together
        self.up, self.down, self.both = Holds(seed + 1), Holds(seed + 2), Holds(seed + 3)
        self.connections = 0  # accepted and forwarded, so far
        self._rng = random.Random(seed)
        self._thread: threading.Thread | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stopping: asyncio.Event | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._tasks: set[asyncio.Task[Any]] = set()

    def __enter__(self) -> Relay:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def start(self) -> int:
        """Listen and forward in the background; the bound port. OSError if it cannot listen."""
        if self._thread is not None:
            raise RuntimeError("the relay runs already")
        self._thread = threading.Thread(target=self._run, name="relay", daemon=True)
        self._thread.start()
        if not self._ready.wait(THREAD_TIMEOUT_S) or self._error is not None:
            self.stop()
            raise self._error or RuntimeError("the relay did not come up")
        return self.port

    def stop(self) -> None:
        """Close the listening socket and every connection, end the loop and join its thread."""
        thread, loop, stopping = self._thread, self._loop, self._stopping
        if thread is None:
            return
        if loop is not None and stopping is not None:
            with contextlib.suppress(RuntimeError):  # the loop has closed already
                loop.call_soon_threadsafe(stopping.set)
        thread.join(THREAD_TIMEOUT_S)
        self._thread = None

    def stats(self) -> dict[str, Any]:
        """The settings, the connections so far, `Holds.summary()` of both directions together,
        and of each (`up`: client to target, `down`: back)."""
        settings = {"delay_ms": self.delay_ms, "jitter_ms": self.jitter_ms, "connections": self.connections}
        return settings | self.both.summary() | {"up": self.up.summary(), "down": self.down.summary()}

    def draw_s(self) -> float:
        """One chunk's hold (s)."""
        return 1e-3 * self._rng.uniform(self.delay_ms - self.jitter_ms, self.delay_ms + self.jitter_ms)

    def _run(self) -> None:  # select(): its timeouts are µs, epoll's whole ms (1 ms would hold 2)
        self._loop = loop = asyncio.SelectorEventLoop(selectors.SelectSelector())
        try:
            loop.run_until_complete(self._main())
        except BaseException as exc:  # reported by start(), never a crash
            self._error = self._error or exc
        finally:
            loop.close()
            self._ready.set()

    async def _main(self) -> None:
        self._stopping = asyncio.Event()
        try:
            server = await asyncio.start_server(self._serve, self.listen_host, self.port)
        except OSError as exc:
            self._error = OSError(
                f"the relay cannot listen on {self.listen_host}:{self.port}: {exc.strerror}"
            )
            return
        self.port = server.sockets[0].getsockname()[1]
        self._ready.set()
        await self._stopping.wait()
        server.close()
        for task in list(self._tasks):
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        for _ in range(3):  # aborted transports close their sockets on the next turns of the loop
            await asyncio.sleep(0)

    async def _serve(self, client_r: asyncio.StreamReader, client_w: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        if task is None or len(self._tasks) >= MAX_CONNECTIONS:
            log.warning(f"relay: {MAX_CONNECTIONS} connections already; refused another")
            client_w.transport.abort()
            return
        self._tasks.add(task)
        writers, target, clean = [client_w], f"{self.target_host}:{self.target_port}", True
        try:
            opening = asyncio.open_connection(self.target_host, self.target_port)
            target_r, target_w = await asyncio.wait_for(opening, CONNECT_TIMEOUT_S)
            writers.append(target_w)
            self.connections += 1
            pipes = [_Pipe(self, client_r, target_w, self.up), _Pipe(self, target_r, client_w, self.down)]
            ends = [asyncio.create_task(p.write_loop()) for p in pipes]
            reads = [asyncio.create_task(p.read_loop()) for p in pipes]
            try:  # until both directions have ended cleanly, or one has failed
                pending: set[asyncio.Task[bool]] = set(ends)
                while pending and clean:
                    done, pending = await asyncio.wait(pending, return_when=asyncio.FIRST_COMPLETED)
                    clean = all(t.result() for t in done)
            finally:
                for t in ends + reads:
                    t.cancel()
                await asyncio.gather(*ends, *reads, return_exceptions=True)
        except (OSError, asyncio.TimeoutError) as exc:
            log.info(f"relay: the target {target} is unreachable ({exc or 'timeout'}); closed the client")
        except asyncio.CancelledError:  # stop(): ends here (3.11's stream callback reads a cancelled task)
            clean = False
        finally:
            for w in writers:  # after what is buffered; on a failure or a stop at once
                w.close() if clean and not self._stopping_now() else w.transport.abort()
            self._tasks.discard(task)

    def _stopping_now(self) -> bool:
        return self._stopping is not None and self._stopping.is_set()


class _Pipe:
    """One direction of one connection: `read_loop` queues each chunk with its release time,
    `write_loop` writes it then; `held` counts the bytes read and not yet drained (at most the
    relay's cap, so the queue is bounded too)."""

    def __init__(self, relay: Relay, src: asyncio.StreamReader, dst: asyncio.StreamWriter, holds: Holds):
        self.relay, self.src, self.dst, self.holds = relay, src, dst, holds
        self.queue: asyncio.Queue[tuple[float, float, bytes] | None] = asyncio.Queue()
        self.held, self.last_release, self.room = 0, 0.0, asyncio.Event()
        self.reset = False  # the source ended with an error, not an end of stream

    async def read_loop(self) -> None:
        """Read chunks as they come (while fewer than the cap are held) and queue each with its
        release time; then None, for the end of the stream."""
        clock = asyncio.get_running_loop().time
        try:
            while True:
                while self.held >= self.relay.cap:  # full: read nothing until the writes drain
                    self.room.clear()
                    await self.room.wait()
                data = await self.src.read(min(CHUNK_BYTES, self.relay.cap - self.held))
                if not data:
                    break
                now = clock()
                self.last_release = max(self.last_release, now + self.relay.draw_s())
                self.held += len(data)
                self.holds.peak_held = max(self.holds.peak_held, self.held)
                self.relay.both.peak_held = max(self.relay.both.peak_held, self.held)
                self.queue.put_nowait((self.last_release, now, data))
        except OSError:  # reset by the peer
            self.reset = True
        self.queue.put_nowait(None)

    async def write_loop(self) -> bool:
        """Write each queued chunk at its release time, then pass the end of the stream on; True
        if the stream ended cleanly, False if its source was reset or its sink failed."""
        clock = asyncio.get_running_loop().time
        try:
            while (item := await self.queue.get()) is not None:
                release, arrival, data = item
                if (wait := release - clock()) > 0:
                    await asyncio.sleep(wait)
                self.dst.write(data)
                hold = clock() - arrival
                self.holds.record(len(data), hold)
                self.relay.both.record(len(data), hold)
                await self.dst.drain()
                self.held -= len(data)
                self.room.set()
            if self.reset:
                return False
            if self.dst.can_write_eof():
                self.dst.write_eof()  # after what is buffered: the peer sees a half-close
            return True
        except OSError:  # the sink has gone
            return False


def hold_line(stats: dict[str, Any]) -> str:
    """`Relay.stats()` in one line."""
    parts = [f"relay: stopped after {stats['connections']} connection(s)"]
    for way in ("up", "down"):
        d = stats[way]
        holds = ", ".join(f"{k} {d[f'hold_{k}_ms']}" for k in ("p50", "p99", "min", "max"))
        parts.append(f"{way} {d['chunks']} chunks, {d['bytes']} B, hold {holds} ms")
    return "; ".join(parts)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(message)


def main(argv: list[str] | None = None) -> int:
    """The relay as a process, until SIGTERM, SIGINT or its parent's end; its exit code (0, 2 on
    bad options, 1 if it cannot listen)."""
    setup_logging()

    def call() -> int:
        p = _Parser(prog="python -m launch.bench.relay", description=__doc__.split("\n")[0])
        p.add_argument("--listen", type=int, default=0, metavar="PORT", help="on 127.0.0.1 (0: a free one)")
        p.add_argument("--to", required=True, metavar="HOST:PORT", help="the target, on loopback")
        p.add_argument(
            "--delay",
            "--delay-ms",
            dest="delay_ms",
            type=float,
            required=True,
            metavar="D",
            help="each chunk's mean hold (ms, one way)",
        )
        p.add_argument(
            "--jitter",
            "--jitter-ms",
            dest="jitter_ms",
            type=float,
            default=0.0,
            metavar="J",
            help="the hold is uniform in D ± J (ms)",
        )
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--stats", type=Path, help="write the measured holds here as JSON at the end")
        args = p.parse_args(argv)
        host, _, port = args.to.rpartition(":")
        if not host or not port.isdigit():
            raise UsageError(f"--to is HOST:PORT, got {args.to!r}")
        try:
            relay = Relay(
                target_host=host,
                target_port=int(port),
                delay_ms=args.delay_ms,
                jitter_ms=args.jitter_ms,
                listen_port=args.listen,
                seed=args.seed,
            )
        except ValueError as exc:
            raise UsageError(str(exc)) from None
        done, parent = threading.Event(), os.getppid()
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, lambda *_: done.set())
        with relay:
            where = f"{relay.listen_host}:{relay.port} → {host}:{port}"
            log.info(f"relay: listening on {where}, delay {args.delay_ms:g} ± {args.jitter_ms:g} ms")
            while not done.wait(PARENT_POLL_S):
                if os.getppid() != parent:  # re-parented: whoever started it has gone
                    log.info(f"relay: its parent (pid {parent}) has exited; stopping")
                    break
        log.info(hold_line(relay.stats()))
        if args.stats is not None:
            args.stats.write_text(json.dumps(relay.stats(), indent=2))
        return 0

    return one_line_errors("relay", call)


if __name__ == "__main__":
    sys.exit(main())
