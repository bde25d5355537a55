"""`swarm bench transport`: the messaging floor of a lockstep tick, with no physics and no control.

One hub process plays the physics server's side of a tick: it sends a tick to each of N echo
processes (one per robot) and waits until all N have answered it. One round trip is timed from
just before the hub sends (encodes, for `project`) the first tick to the moment its loop sees the
last of the N answers, with `perf_counter_ns` in the hub. Each echo answers at once, from its
receive callback (or its blocking `recv` for UDP): it stands for an agent whose control step
takes no time (a real agent also hands each message to a worker thread: not part of the
floor). Every process is a real separate process on loopback, started by the bench and stopped
by PID; the bench itself only starts, waits and reads the hub's samples.

Variants, all measured in the same run, one after the other at each team size:
- `udp`: plain UDP sockets, a 420-byte tick and a 110-byte answer: the floor of floors;
- `zenoh-peer`: Zenoh sessions with the project's settings (`swarm.transport.config`, lockstep
  publishers as `fast_publisher` makes them, the endpoint runtime `ENDPOINT_RUNTIME` through
  `ZENOH_RUNTIME`); the hub listens, the echoes connect as peers; same payload sizes as `udp`;
- `zenoh-router`: the same through a separate router process, a session in router mode with the
  router's runtime (`ROUTER_RUNTIME`, `transport.router_env`) as `swarm router` runs it; the hub
  and echoes are clients;
- `zenoh-acl`: the hub's own session is the router, opened from the `router` config that
  `swarm.acl.write_configs` writes (access control, user/password); each echo is a client with
  its own `robot<i>` config from the same call, on the project's keys (`swarm.keys.sensors`,
  `keys.cmd`): the router-less access-controlled path;
- `project`: the project's messages over the `zenoh-acl` path: the hub encodes each robot's
  sensors with `protocol.encode_sensors` and decodes every answer with `protocol.decode_command`;
  each echo decodes with `protocol.decode_sensors` and answers `encode_command(seq, zeros(7))`
  (about 386 and 94 bytes).

Settings, each an extra row on top of a variant (`--settings`, `VARIANT:SETTING+SETTING`,
the variant `zenoh-acl` when omitted), applied in every process of that row:
- `lowlatency`: `transport/unicast/lowlatency` true, which zenoh 1.x accepts only with
  `transport/unicast/qos/enabled` false (both are set);
- `no-express`: lockstep publishers without `express` (batched), still `CongestionControl.BLOCK`;
- `default-runtime`: no `ZENOH_RUNTIME` in the hub and echoes (zenoh's own threaded runtime)
  instead of the project's `ENDPOINT_RUNTIME` (the router keeps `ROUTER_RUNTIME`);
- `fifo`, `ring`: the hub reads the answers with a blocking `recv()` on each command
  subscriber's `zenoh.handlers.FifoChannel` (capacity 16) or `RingChannel` (capacity 1) in its
  own loop, instead of a callback that wakes the loop with an event (as the server does).

Each row runs `warmup` rounds first (untimed), then `ticks` timed rounds, and reports p50, p99
and mean (µs) and the ratio of its p50 to `udp`'s at the same N. The figures printed at the
end are `project`/`zenoh-acl` (the cost of the project's messages) and `zenoh-acl`/`udp` (the
cost of Zenoh with access control over bare sockets). Wall-clock times on a shared machine: the
hub and N echoes share its cores, as the server and N agents do.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import socket
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from swarm.errors import LaunchError, UsageError

log = logging.getLogger("swarm.bench")

VARIANTS = ("udp", "zenoh-peer", "zenoh-router", "zenoh-acl", "project")
ZENOH_VARIANTS = VARIANTS[1:]
SETTINGS = ("lowlatency", "no-express", "default-runtime", "fifo", "ring")
SETTINGS_BASE = "zenoh-acl"  # the variant a setting applies to when none is named
TICK_BYTES = 420  # a tick's payload (udp and the raw zenoh variants)
ANSWER_BYTES = 110  # an answer's payload
WARMUP = 200  # rounds before timing
TICKS = 2000  # timed rounds per row
WORLD = "bench"  # the world in the keys (swarm/<world>/robot/<i>/...)
READY_TIMEOUT_S = 60.0  # s: every echo answers the first tick within this, or the row fails
ROUND_TIMEOUT_S = 5.0  # s: one timed round longer than this fails the row
START_TIMEOUT_S = 60.0  # s: a child prints its first line within this
OFFER_PERIOD_S = 0.05  # s: the first tick is offered again this often until every echo answered
_SEQ = 8  # bytes: a raw payload starts with its round's number, little-endian int64


class Variant(NamedTuple):
    """One row's path: a base variant and the settings applied on top of it."""

    base: str
    settings: tuple[str, ...] = ()

    @property
    def label(self) -> str:
        return "+".join((self.base, *self.settings))


DEFAULT_VARIANTS = tuple(Variant(v) for v in VARIANTS)


class RoundTrips(NamedTuple):
    """One row: the round-trip times of `rounds` timed rounds through `variant` with `robots`
    echoes (µs)."""

    variant: str
    robots: int
    rounds: int
    p50_us: float
    p99_us: float
    mean_us: float
    max_us: float

    @classmethod
    def of(cls, variant: str, robots: int, samples_us: np.ndarray) -> RoundTrips:
        """The statistics of `samples_us` (one round trip each, µs)."""
        s = np.asarray(samples_us, dtype=float)
        if not len(s):
            raise ValueError("no round trips to summarise")
        return cls(
            variant,
            robots,
            len(s),
            float(np.percentile(s, 50)),
            float(np.percentile(s, 99)),
            float(s.mean()),
            float(s.max()),
        )


# --- options -------------------------------------------------------------------------------------


def parse_variants(variants: str, settings: str | None = None) -> list[Variant]:
    """The rows to measure at each team size: `variants` (comma-separated names of `VARIANTS`),
    then one per item of `settings` (comma-separated `[VARIANT:]SETTING[+SETTING...]`). Raises
    UsageError naming what is wrong."""
    out: list[Variant] = []
    for name in _items(variants):
        if name not in VARIANTS:
            raise UsageError(f"--variants: unknown variant {name!r} (choose from {', '.join(VARIANTS)})")
        out.append(Variant(name))
    for item in _items(settings or ""):
        base, _, names = item.rpartition(":")
        base = base or SETTINGS_BASE
        if base not in ZENOH_VARIANTS:
            raise UsageError(
                f"--settings {item!r}: settings apply to a Zenoh variant ({', '.join(ZENOH_VARIANTS)})"
            )
        chosen = tuple(dict.fromkeys(names.split("+")))
        for s in chosen:
            if s not in SETTINGS:
                raise UsageError(f"--settings: unknown setting {s!r} (choose from {', '.join(SETTINGS)})")
        if "fifo" in chosen and "ring" in chosen:
            raise UsageError(f"--settings {item!r}: fifo and ring are two kinds of one channel")
        out.append(Variant(base, chosen))
    if not out:
        raise UsageError("--variants: name at least one variant")
    return list(dict.fromkeys(out))


def _items(text: str) -> list[str]:
    return [v.strip() for v in text.split(",") if v.strip()]


# --- the table -----------------------------------------------------------------------------------


def with_ratios(rows: Sequence[RoundTrips]) -> list[dict[str, Any]]:
    """Each row as a dict, with `ratio_to_udp`: its p50 over `udp`'s at the same N (None
    without a `udp` row there)."""
    udp = {r.robots: r.p50_us for r in rows if r.variant == "udp"}
    return [
        r._asdict() | {"ratio_to_udp": r.p50_us / udp[r.robots] if r.robots in udp else None} for r in rows
    ]


def figures(rows: Sequence[RoundTrips]) -> list[dict[str, Any]]:
    """Per team size, the p50 ratios `project`/`zenoh-acl` and `zenoh-acl`/`udp` (None where a
    variant is missing)."""
    p50 = {(r.variant, r.robots): r.p50_us for r in rows}
    out = []
    for n in dict.fromkeys(r.robots for r in rows):
        acl, udp, proj = p50.get(("zenoh-acl", n)), p50.get(("udp", n)), p50.get(("project", n))
        out.append(
            {
                "robots": n,
                "project_over_zenoh_acl": proj / acl if proj is not None and acl else None,
                "zenoh_acl_over_udp": acl / udp if acl is not None and udp else None,
            }
        )
    return out


def header(width: int) -> str:
    """The table's header, for variant labels up to `width` characters."""
    return f"{'variant':<{width}} {'N':>3} {'rounds':>6} {'p50':>8} {'p99':>8} {'mean':>8} {'/udp':>7}"


def line(r: RoundTrips, width: int, udp_p50: float | None) -> str:
    """One row of the table: its figures (µs) and its p50 over `udp_p50` (`-` without)."""
    ratio = f"{r.p50_us / udp_p50:>6.2f}x" if udp_p50 else f"{'-':>7}"
    return (
        f"{r.variant:<{width}} {r.robots:>3} {r.rounds:>6} {r.p50_us:>8.0f} {r.p99_us:>8.0f} "
        f"{r.mean_us:>8.0f} {ratio}"
    )


def figure_lines(rows: Sequence[RoundTrips]) -> list[str]:
    """One line per team size: project/zenoh-acl and zenoh-acl/udp, where both were measured."""
    out = []
    for f in figures(rows):
        parts = [
            f"{name} {f[key]:.2f}x"
            for name, key in (
                ("project/zenoh-acl", "project_over_zenoh_acl"),
                ("zenoh-acl/udp", "zenoh_acl_over_udp"),
            )
            if f[key] is not None
        ]
        if parts:
            out.append(f"N={f['robots']}: " + ", ".join(parts))
    return out


def table(rows: Sequence[RoundTrips]) -> list[str]:
    """The whole table: the header, one line per row, the figures per team size."""
    width = max([len("variant"), *(len(r.variant) for r in rows)])
    udp = {r.robots: r.p50_us for r in rows if r.variant == "udp"}
    return [header(width), *(line(r, width, udp.get(r.robots)) for r in rows), *figure_lines(rows)]


# --- the bench (the parent) ----------------------------------------------------------------------


def bench_transport(
    robots: Sequence[int] = (1, 4, 8, 16),
    variants: Sequence[Variant] = DEFAULT_VARIANTS,
    ticks: int = TICKS,
    warmup: int = WARMUP,
    json_path: Path | None = None,
    log: Callable[[str], None] = print,
) -> list[RoundTrips]:
    """Measure every variant at every team size (in that order: all variants back to back at
    one N, then the next N), print the table through `log` and write it to `json_path`."""
    runtime = os.environ.get("ZENOH_RUNTIME", "")
    log(
        f"transport floor: a hub sends a tick to N echo processes and waits for every answer; {ticks} "
        f"rounds per row after {warmup} warm-up, round trip in µs; ZENOH_RUNTIME={runtime or '(default)'}"
    )
    rows: list[RoundTrips] = []
    width = max([len("variant"), *(len(v.label) for v in variants)])
    log(header(width))
    with tempfile.TemporaryDirectory(prefix="bench-transport-") as tmp:
        for n in robots:
            udp = None  # udp's p50 at this N, once measured (first, by default)
            for v in variants:
                samples = measure(v, n, ticks, warmup, Path(tmp) / f"{v.label}-{n}")
                rows.append(RoundTrips.of(v.label, n, samples))
                udp = rows[-1].p50_us if v.base == "udp" else udp
                log(line(rows[-1], width, udp))
    for text in figure_lines(rows):
        log(text)
    if json_path is not None:
        json_path.write_text(
            json.dumps(
                {
                    "ticks": ticks,
                    "warmup": warmup,
                    "tick_bytes": TICK_BYTES,
                    "answer_bytes": ANSWER_BYTES,
                    "zenoh_runtime": runtime or None,
                    "rows": with_ratios(rows),
                    "figures": figures(rows),
                },
                indent=2,
            )
        )
    return rows


def measure(variant: Variant, n: int, ticks: int, warmup: int, folder: Path) -> np.ndarray:
    """One row: start the processes of `variant` with `n` echoes, let the hub run `warmup` and
    then `ticks` rounds, stop every process by PID (whatever happens) and return the hub's round
    trips (µs). A child that fails to start or dies raises LaunchError, one line."""
    from launch.run.processes import Child
    from swarm import acl, transport

    folder.mkdir(parents=True, exist_ok=True)
    port = transport.free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    env = dict(os.environ)
    if "default-runtime" in variant.settings:
        env.pop("ZENOH_RUNTIME", None)
    common = ["--variant", variant.base, "--endpoint", endpoint, "--settings", ",".join(variant.settings)]
    if variant.base in ("zenoh-acl", "project"):
        acl.write_configs(folder / "zenoh", WORLD, n, endpoint)
        common += ["--zenoh-dir", str(folder / "zenoh")]
    what = f"{variant.label} with {n} echo{'es' if n > 1 else ''}"
    children: list[Child] = []
    try:
        if variant.base == "zenoh-router":
            path = folder / "router.json5"
            path.write_text(json.dumps(_router_config(endpoint, variant.settings), indent=2))
            router = Child(
                "router",
                ["router", "--endpoint", endpoint, "--variant", variant.base, "--config", str(path)],
                folder / "router.log",
                env=transport.router_env(),
                module=__name__,
            )
            children.append(router)
            _started(router, "bench-router: up", what)
        out = folder / "samples.npy"
        hub_args = ["hub", *common, "--robots", str(n), "--ticks", str(ticks), "--warmup", str(warmup)]
        hub = Child("hub", [*hub_args, "--out", str(out)], folder / "hub.log", env=env, module=__name__)
        children.append(hub)
        _started(hub, "bench-hub: listening", what)
        echoes = [
            Child(
                f"echo{i}",
                ["echo", *common, "--id", str(i)],
                folder / f"echo{i}.log",
                env=env,
                module=__name__,
            )
            for i in range(n)
        ]
        children += echoes
        # generous: a round of 16 robots takes milliseconds; a stalled hub times itself out
        deadline = time.monotonic() + START_TIMEOUT_S + READY_TIMEOUT_S + (ticks + warmup) * 0.05
        while hub.alive():
            for c in children:
                if c is not hub and not c.alive():
                    raise LaunchError(f"bench transport: {what}: {c.name} exited ({c.last_lines(1)})", c.name)
            if time.monotonic() > deadline:
                raise LaunchError(f"bench transport: {what}: the hub did not finish in time", "hub")
            time.sleep(0.05)
        if hub.proc.wait() != 0 or not out.is_file():
            raise LaunchError(f"bench transport: {what}: the hub failed ({hub.last_lines(1)})", "hub")
        samples: np.ndarray = np.load(out)
        return samples
    finally:
        _stop(children)


def _started(child: Any, line: str, what: str) -> None:
    if not child.wait_line(line, START_TIMEOUT_S):
        raise LaunchError(
            f"bench transport: {what}: {child.name} did not start ({child.last_lines(1) or 'no output'})",
            child.name,
        )


def _stop(children: Sequence[Any]) -> None:
    """SIGTERM to every child at once (by PID), then `Child.stop` on each (SIGKILL after 5 s)."""
    for c in children:
        if c.alive():
            try:
                os.kill(c.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
    for c in children:
        c.stop()


def _router_config(endpoint: str, settings: Sequence[str]) -> dict[str, Any]:
    """A router of the `zenoh-router` variant: listens on `endpoint`, no scouting, no ACL."""
    conf: dict[str, Any] = {
        "mode": "router",
        "listen": {"endpoints": [endpoint]},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
    }
    if "lowlatency" in settings:
        conf["transport"] = {"unicast": {"lowlatency": True, "qos": {"enabled": False}}}
    return conf


# --- the children: hub and echo ------------------------------------------------------------------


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
        prog="python -m launch.bench.transport", description="a hub or an echo of swarm bench transport"
    )
    p.add_argument("role", choices=("hub", "echo", "router"))
    p.add_argument("--variant", choices=VARIANTS, required=True)
    p.add_argument("--endpoint", required=True, help="tcp/HOST:PORT (udp: the hub's port)")
    p.add_argument("--settings", type=lambda s: tuple(_items(s)), default=())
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
