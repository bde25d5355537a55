"""The variants of `swarm bench transport` (launch/bench/transport.py, the harness), each a process
the bench starts as `python -m launch.bench.transport_variants ROLE`: the hub that plays the
server's side of a tick, the echoes that answer it, the `zenoh-router` variant's router."""

from __future__ import annotations

import argparse
import logging
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from swarm.errors import LaunchError

log = logging.getLogger("swarm.bench")

VARIANTS = ("udp", "zenoh-peer", "zenoh-router", "zenoh-acl", "project")
TICK_BYTES = 420  # a tick's payload (udp and the raw zenoh variants)
ANSWER_BYTES = 110  # an answer's payload
WARMUP = 200  # rounds before timing
TICKS = 2000  # timed rounds per row
WORLD = "bench"  # the world in the keys (swarm/<world>/robot/<i>/...)
READY_TIMEOUT_S = 60.0  # s: every echo answers the first tick within this, or the row fails
ROUND_TIMEOUT_S = 5.0  # s: one timed round longer than this fails the row
OFFER_PERIOD_S = 0.05  # s: the first tick is offered again this often until every echo answered
_SEQ = 8  # bytes: a raw payload starts with its round's number, little-endian int64


def split_items(text: str) -> list[str]:
    return [v.strip() for v in text.split(",") if v.strip()]


def _raw_tick(seq: int) -> bytes:
    return seq.to_bytes(_SEQ, "little", signed=True) + bytes(TICK_BYTES - _SEQ)


def _raw_seq(payload: bytes) -> int:
    return int.from_bytes(payload[:_SEQ], "little", signed=True)


def _zenoh_config(args: argparse.Namespace, role: str) -> Any:
    """The session config of a hub (`role` "hub") or echo ("robot<i>") for the row's variant."""
    import zenoh

    from swarm import transport

    ep = [args.endpoint]
    if args.variant in ("zenoh-acl", "project"):
        name = "router" if role == "hub" else role
        conf = zenoh.Config.from_file(str(Path(args.zenoh_dir) / f"{name}.json5"))
    elif args.variant == "zenoh-router":
        conf = transport.config(connect=ep, mode="client")
    elif role == "hub":
        conf = transport.config(listen=ep)
    else:
        conf = transport.config(connect=ep)
    if "lowlatency" in args.settings:
        conf.insert_json5("transport/unicast/lowlatency", "true")
        conf.insert_json5("transport/unicast/qos/enabled", "false")
    return conf


def _publisher(session: Any, key: str, settings: Sequence[str]) -> Any:
    import zenoh

    from swarm import transport

    if "no-express" in settings:
        return session.declare_publisher(key, express=False, congestion_control=zenoh.CongestionControl.BLOCK)
    return transport.fast_publisher(session, key)


class Answers:
    """The hub's answers to the current round: a callback per robot marks its answer, and the
    loop waits on `done`, set when all have answered (as the server's CommandInbox does)."""

    def __init__(self, n: int, seq_of: Callable[[bytes], int]):
        self.n, self.seq_of = n, seq_of
        self.lock = threading.Lock()
        self.done = threading.Event()
        self.seq = -1
        self.got = [False] * n
        self.count = 0

    def expect(self, seq: int) -> None:
        with self.lock:
            self.seq, self.got, self.count = seq, [False] * self.n, 0
            self.done.clear()

    def take(self, robot: int, payload: bytes) -> None:
        seq = self.seq_of(payload)
        with self.lock:
            if seq == self.seq and not self.got[robot]:
                self.got[robot] = True
                self.count += 1
                if self.count == self.n:
                    self.done.set()

    def callback(self, robot: int) -> Callable[[Any], None]:
        return lambda sample: self.take(robot, sample.payload.to_bytes())


def _hub_messages(args: argparse.Namespace) -> tuple[Callable[[int, int], bytes], Callable[[bytes], int]]:
    """How the hub makes robot i's tick `seq`, and reads the round an answer belongs to."""
    if args.variant != "project":
        return (lambda seq, i: _raw_tick(seq)), _raw_seq
    from swarm import protocol

    rng = np.random.default_rng(0)
    state = [
        (rng.normal(0, 0.5, 7), rng.normal(0, 0.1, 7), rng.normal(0, 5, 7), rng.normal(0, 3, 6))
        for _ in range(args.robots)
    ]
    gravity = np.array([0.0, 0.0, -1.0])

    def tick(seq: int, i: int) -> bytes:
        q, dq, tau, ft = state[i]
        return protocol.encode_sensors(seq, seq * 1e-3, q, dq, tau, ft, gravity)

    return tick, lambda payload: protocol.decode_command(payload).seq


def _hub_zenoh(args: argparse.Namespace) -> np.ndarray:
    import zenoh

    from swarm import keys

    n, settings = args.robots, args.settings
    tick, seq_of = _hub_messages(args)
    answers = Answers(n, seq_of)
    channel = "fifo" in settings or "ring" in settings
    with zenoh.open(_zenoh_config(args, "hub")) as session:
        pubs = [_publisher(session, keys.sensors(WORLD, i), settings) for i in range(n)]
        if channel:
            subs = [session.declare_subscriber(keys.cmd(WORLD, i), _channel(settings)) for i in range(n)]
        else:
            subs = [session.declare_subscriber(keys.cmd(WORLD, i), answers.callback(i)) for i in range(n)]
        log.info(f"bench-hub: listening ({args.variant}, {n} robots)")
        try:
            # the first tick, offered again until every echo has answered it (as the server's
            # ready phase does): an echo's publisher drops its answers until it knows of ours
            answers.expect(0)
            deadline = time.monotonic() + READY_TIMEOUT_S
            while not answers.done.is_set():
                if time.monotonic() > deadline:
                    raise LaunchError(
                        f"{answers.count} of {n} echoes answered in {READY_TIMEOUT_S:g} s", "hub"
                    )
                for i, p in enumerate(pubs):
                    if not answers.got[i]:
                        p.put(tick(0, i))
                if channel:
                    _poll(subs, answers, OFFER_PERIOD_S)
                else:
                    answers.done.wait(OFFER_PERIOD_S)
            out = np.zeros(args.ticks)
            clock = time.perf_counter_ns
            for k in range(1, args.warmup + args.ticks + 1):
                t0 = clock()
                if channel:
                    for i, p in enumerate(pubs):
                        p.put(tick(k, i))
                    for s in subs:  # blocking: the parent's deadline ends a hub that hangs here
                        while seq_of(s.recv().payload.to_bytes()) != k:
                            pass
                else:
                    answers.expect(k)
                    for i, p in enumerate(pubs):
                        p.put(tick(k, i))
                    if not answers.done.wait(ROUND_TIMEOUT_S):
                        raise LaunchError(
                            f"round {k}: {answers.count} of {n} answers in {ROUND_TIMEOUT_S:g} s", "hub"
                        )
                t1 = clock()
                if k > args.warmup:
                    out[k - args.warmup - 1] = (t1 - t0) / 1e3
        finally:
            for s in subs:
                s.undeclare()
    return out


def _channel(settings: Sequence[str]) -> Any:
    """A command subscriber's channel: a FIFO of 16 samples, or a ring that keeps the newest."""
    import zenoh

    if "fifo" in settings:
        return zenoh.handlers.FifoChannel(16)
    return zenoh.handlers.RingChannel(1)


def _poll(subs: Sequence[Any], answers: Answers, period: float) -> None:
    """Channel subscribers in the ready phase: drain what has come, for `period` s."""
    end = time.monotonic() + period
    while time.monotonic() < end and not answers.done.is_set():
        idle = True
        for i, s in enumerate(subs):
            sample = s.try_recv()
            if sample is not None:
                answers.take(i, sample.payload.to_bytes())
                idle = False
        if idle:
            time.sleep(0.001)


def _recv(sock: socket.socket, failure: str, *values: object) -> tuple[bytes, Any]:
    """One datagram, or a LaunchError saying `failure % values` when the socket's timeout
    passes (formatted only then: the hub's timed loop calls this)."""
    try:
        return sock.recvfrom(2048)
    except TimeoutError:
        raise LaunchError(failure % values, "hub") from None


def _hub_udp(args: argparse.Namespace) -> np.ndarray:
    n = args.robots
    host, port = _udp_address(args.endpoint)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind((host, port))
        log.info(f"bench-hub: listening (udp, {n} robots)")
        sock.settimeout(READY_TIMEOUT_S)
        echoes: dict[Any, int] = {}
        while len(echoes) < n:  # every echo says hello once it has bound its socket
            data, addr = _recv(sock, "%d of %d echoes said hello in %g s", len(echoes), n, READY_TIMEOUT_S)
            if data.startswith(b"hello"):
                echoes[addr] = int(data[5:])
        addrs = list(echoes)
        sock.settimeout(ROUND_TIMEOUT_S)
        out = np.zeros(args.ticks)
        clock = time.perf_counter_ns
        for k in range(1, args.warmup + args.ticks + 1):
            t0 = clock()
            payload = _raw_tick(k)
            for a in addrs:
                sock.sendto(payload, a)
            got: set[Any] = set()
            while len(got) < n:
                data, addr = _recv(
                    sock, "round %d: %d of %d answers in %g s", k, len(got), n, ROUND_TIMEOUT_S
                )
                if _raw_seq(data) == k:
                    got.add(addr)
            t1 = clock()
            if k > args.warmup:
                out[k - args.warmup - 1] = (t1 - t0) / 1e3
    return out


def _udp_address(endpoint: str) -> tuple[str, int]:
    host, _, port = endpoint.split("/", 1)[1].rpartition(":")
    return host, int(port)


def _echo_udp(args: argparse.Namespace) -> None:
    hub = _udp_address(args.endpoint)
    answer_pad = bytes(ANSWER_BYTES - _SEQ)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind((hub[0], 0))
        sock.sendto(b"hello%d" % args.id, hub)
        log.info(f"bench-echo {args.id}: ready (udp)")
        while True:  # until SIGTERM (the default action)
            data = sock.recv(2048)
            sock.sendto(data[:_SEQ] + answer_pad, hub)


def _echo_zenoh(args: argparse.Namespace) -> None:
    import zenoh

    from swarm import keys

    i = args.id
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    with zenoh.open(_zenoh_config(args, f"robot{i}")) as session:
        pub = _publisher(session, keys.cmd(WORLD, i), args.settings)
        if args.variant == "project":
            from swarm import protocol

            zeros = np.zeros(7)

            def answer(sample: Any) -> None:
                s = protocol.decode_sensors(sample.payload.to_bytes())
                pub.put(protocol.encode_command(s.seq, zeros))
        else:
            pad = bytes(ANSWER_BYTES - _SEQ)

            def answer(sample: Any) -> None:
                pub.put(sample.payload.to_bytes()[:_SEQ] + pad)

        sub = session.declare_subscriber(keys.sensors(WORLD, i), answer)
        log.info(f"bench-echo {i}: ready ({args.variant})")
        stop.wait()
        sub.undeclare()


def _router(args: argparse.Namespace) -> None:
    """The `zenoh-router` variant's router: a session in router mode from `--config` until
    SIGTERM, as `swarm.transport.run_router` is, without its idle check: with `lowlatency`,
    zenoh 1.10's `session.info.transports()` panics ("there is no reactor running")."""
    from swarm import transport

    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    with transport.open_from_file(args.config):
        log.info("bench-router: up")
        stop.wait()


def _child_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m launch.bench.transport_variants",
        description="a hub or an echo of swarm bench transport",
    )
    p.add_argument("role", choices=("hub", "echo", "router"))
    p.add_argument("--variant", choices=VARIANTS, required=True)
    p.add_argument("--endpoint", required=True, help="tcp/HOST:PORT (udp: the hub's port)")
    p.add_argument("--settings", type=lambda s: tuple(split_items(s)), default=())
    p.add_argument("--zenoh-dir", help="the write_configs folder (zenoh-acl, project)")
    p.add_argument("--robots", type=int, default=1)
    p.add_argument("--id", type=int, default=0)
    p.add_argument("--ticks", type=int, default=TICKS)
    p.add_argument("--warmup", type=int, default=WARMUP)
    p.add_argument("--out", type=Path, help="the hub's round trips (µs), as .npy")
    p.add_argument("--config", type=Path, help="the router's config (zenoh-router)")
    return p


def main(argv: list[str] | None = None) -> int:
    """A child of the bench: `hub` (writes its round trips to --out) or `echo` (until SIGTERM)."""
    from swarm import transport
    from swarm.errors import one_line_errors, setup_logging

    args = _child_parser().parse_args(argv)
    setup_logging(logging.INFO)
    if args.role == "router":
        transport.use_router_runtime()
    elif "default-runtime" not in args.settings:
        transport.use_endpoint_runtime()

    def run() -> int:
        if args.role == "router":
            _router(args)
            return 0
        if args.role == "echo":
            (_echo_udp if args.variant == "udp" else _echo_zenoh)(args)
            return 0
        samples = (_hub_udp if args.variant == "udp" else _hub_zenoh)(args)
        np.save(args.out, samples)
        log.info(f"bench-hub: done, {len(samples)} rounds, p50 {np.median(samples):.0f} µs")
        return 0

    return one_line_errors(f"bench-{args.role}", run)


if __name__ == "__main__":
    sys.exit(main())
