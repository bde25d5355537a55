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

import functools
import json
import os
import signal
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from launch.bench import transport_variants
from swarm.errors import LaunchError, UsageError

ZENOH_VARIANTS = transport_variants.VARIANTS[1:]
# unixsock: the Zenoh link is a Unix stream socket (`unixsock-stream/PATH`) instead of loopback TCP
SETTINGS = ("lowlatency", "no-express", "default-runtime", "fifo", "ring", "unixsock")
SETTINGS_BASE = "zenoh-acl"  # the variant a setting applies to when none is named
START_TIMEOUT_S = 60.0  # s: a child prints its first line within this


class Variant(NamedTuple):
    """One row's path: a base variant and the settings applied on top of it."""

    base: str
    settings: tuple[str, ...] = ()

    @property
    def label(self) -> str:
        return "+".join((self.base, *self.settings))


DEFAULT_VARIANTS = tuple(Variant(v) for v in transport_variants.VARIANTS)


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
    for name in transport_variants.split_items(variants):
        if name not in transport_variants.VARIANTS:
            known = ", ".join(transport_variants.VARIANTS)
            raise UsageError(f"--variants: unknown variant {name!r} (choose from {known})")
        out.append(Variant(name))
    for item in transport_variants.split_items(settings or ""):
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
    ticks: int = transport_variants.TICKS,
    warmup: int = transport_variants.WARMUP,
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
        summary = {
            "ticks": ticks,
            "warmup": warmup,
            "tick_bytes": transport_variants.TICK_BYTES,
            "answer_bytes": transport_variants.ANSWER_BYTES,
            "zenoh_runtime": runtime or None,
            "rows": with_ratios(rows),
            "figures": figures(rows),
        }
        json_path.write_text(json.dumps(summary, indent=2))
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
    if "unixsock" in variant.settings:  # a short path: a socket's name is at most 107 bytes
        endpoint = f"unixsock-stream/{tempfile.gettempdir()}/swarm-bench-{port}.sock"
    env = dict(os.environ)
    if "default-runtime" in variant.settings:
        env.pop("ZENOH_RUNTIME", None)
    common = ["--variant", variant.base, "--endpoint", endpoint, "--settings", ",".join(variant.settings)]
    if variant.base in ("zenoh-acl", "project"):
        acl.write_configs(folder / "zenoh", transport_variants.WORLD, n, endpoint)
        common += ["--zenoh-dir", str(folder / "zenoh")]
    what = f"{variant.label} with {n} echo{'es' if n > 1 else ''}"
    children: list[Child] = []
    spawn = functools.partial(Child, module=transport_variants.__name__)  # python -m that module
    try:
        if variant.base == "zenoh-router":
            path = folder / "router.json5"
            path.write_text(json.dumps(_router_config(endpoint, variant.settings), indent=2))
            args = ["router", "--endpoint", endpoint, "--variant", variant.base, "--config", str(path)]
            router = spawn("router", args, folder / "router.log", env=transport.router_env())
            children.append(router)
            _started(router, "bench-router: up", what)
        out = folder / "samples.npy"
        hub_args = ["hub", *common, "--robots", str(n), "--ticks", str(ticks), "--warmup", str(warmup)]
        hub = spawn("hub", [*hub_args, "--out", str(out)], folder / "hub.log", env=env)
        children.append(hub)
        _started(hub, "bench-hub: listening", what)
        echoes = [
            spawn(f"echo{i}", ["echo", *common, "--id", str(i)], folder / f"echo{i}.log", env=env)
            for i in range(n)
        ]
        children += echoes
        # generous: a round of 16 robots takes milliseconds; a stalled hub times itself out
        deadline = time.monotonic() + START_TIMEOUT_S + transport_variants.READY_TIMEOUT_S
        deadline += (ticks + warmup) * 0.05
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
