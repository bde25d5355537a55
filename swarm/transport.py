"""Zenoh session configuration. The default is an embedded peer setup on loopback: multicast and
gossip scouting off, explicit endpoints, so it works with no network and no router
(docs/processes-and-protocol.md)."""

from __future__ import annotations

import json
import logging
import os
import re
import signal
import socket
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import zenoh

from swarm.config import DEFAULT_ENDPOINT as DEFAULT_ENDPOINT  # re-exported
from swarm.config import DEFAULT_PORT as DEFAULT_PORT
from swarm.errors import UsageError

log = logging.getLogger("swarm.router")

# The most consistent latency on a 2-core machine for a process at either end of a tick: one
# application thread, every other pool handed over to it (docs/processes-and-protocol.md).
ENDPOINT_RUNTIME = (
    "(app:(worker_threads:1),acc:(handover:app),tx:(handover:app),rx:(handover:app),net:(handover:app))"
)
# The router forwards every tick's traffic: zenoh's own threaded runtime suits it better.
ROUTER_RUNTIME = "(app:(worker_threads:2))"
Endpoints = list[str] | tuple[str, ...]  # Zenoh endpoints, e.g. ["tcp/127.0.0.1:7447"]


def use_endpoint_runtime() -> None:
    """Select the endpoint runtime for this process (unless ZENOH_RUNTIME is set already). A
    process entry point calls this before it opens its first session, when zenoh starts its
    runtime; importing a module never does."""
    os.environ.setdefault("ZENOH_RUNTIME", ENDPOINT_RUNTIME)


def use_router_runtime() -> None:
    """Select the router's runtime for this process (unless ZENOH_RUNTIME is set already)."""
    os.environ.setdefault("ZENOH_RUNTIME", ROUTER_RUNTIME)


def router_env(base: dict[str, str] | None = None) -> dict[str, str]:
    """The environment of a router process (SWARM_ROUTER_RUNTIME overrides its runtime)."""
    env = dict(os.environ if base is None else base)
    env["ZENOH_RUNTIME"] = env.get("SWARM_ROUTER_RUNTIME", ROUTER_RUNTIME)
    return env


def config(
    listen: Endpoints = (), connect: Endpoints = (), mode: str = "peer", connect_timeout_s: float = 20.0
) -> zenoh.Config:
    """A peer (or client) configuration that only uses the given endpoints. A session that
    connects keeps retrying for `connect_timeout_s`, then fails to open."""
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    if mode == "peer":
        conf.insert_json5("scouting/gossip/enabled", "false")
    conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if connect:  # keep retrying while the server starts, then give up with an error
        conf.insert_json5("connect/timeout_ms", str(int(connect_timeout_s * 1000)))
        conf.insert_json5("connect/exit_on_failure", "true")
    return conf


class PortInUse(UsageError):
    """A session could not listen: its port is taken (exit 2, one line)."""


RUST_PLACE = re.compile(r"\s+at /\S+?\.rs:\d+\.?")  # " at /root/.cargo/…/unicast.rs:338."


def plain(exc: BaseException) -> str:
    """A Zenoh error's text without its Rust source locations, on one line."""
    return " ".join(RUST_PLACE.sub("", str(exc)).split()).rstrip(".")


def open_session(
    listen: Endpoints = (), connect: Endpoints = (), connect_timeout_s: float = 20.0
) -> zenoh.Session:
    return open_config(config(listen, connect, connect_timeout_s=connect_timeout_s))


def open_config(conf: zenoh.Config, where: str = "") -> zenoh.Session:
    """`zenoh.open(conf)`, a port already taken told in one line of ours (PortInUse)."""
    try:
        return zenoh.open(conf)
    except zenoh.ZError as exc:
        text = plain(exc)
        if "Address already in use" not in text:
            raise
        endpoints = json.loads(conf.get_json("listen/endpoints")) or ["its endpoint"]
        listen = ", ".join(str(e) for e in endpoints)
        raise PortInUse(
            f"cannot listen on {listen}{where}: the port is in use (another world or program holds it); "
            "choose another port"
        ) from None


def read_config_file(path: Path | str) -> zenoh.Config:
    """A complete Zenoh config file (a credential, a router's), its faults told in one line:
    missing, empty, or not JSON5 Zenoh reads (with the line and column it names)."""
    path = Path(path)
    if not path.is_file():
        raise UsageError(f"the Zenoh config {path} not found")
    try:
        return zenoh.Config.from_file(str(path))
    except zenoh.ZError as exc:
        text = plain(exc)
        log.debug("%s: %s", path, text)
        at = re.search(r"-->\s*(\d+):(\d+)|line: (\d+), column: (\d+)", text)
        where = ""
        if at:
            line, col = (at.group(1), at.group(2)) if at.group(1) else (at.group(3), at.group(4))
            where = f" at line {line}, column {col}"
        what = "it is empty" if "Empty config" in text else f"it is not a Zenoh config{where}"
        raise UsageError(f"cannot read the Zenoh config {path}: {what}") from None


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free a moment ago (bind to 0, read it, release it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        out: int = s.getsockname()[1]
        return out


def port_is_free(port: int, host: str = "127.0.0.1") -> bool:
    """Whether nothing listens on `port` now (a bind succeeds)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((host, port))
        except OSError:
            return False
        return True


def on_network_thread(callback: Callable[[Any], None]) -> Any:
    """A subscriber handler that runs `callback` on Zenoh's own network thread. By default
    zenoh-python hands every sample to a Python thread of its own per subscriber, one thread
    hand-over per message; a callback that only checks and stores (never blocks for long) can
    run where the sample arrives. In the server this measured RTF 1.12–1.15 against 1.08–1.11 at
    one robot and 0.59–0.64 against 0.54–0.57 at four (docs/performance.md)."""
    return zenoh.handlers.Callback(callback, indirect=False)


def fast_publisher(session: zenoh.Session, key: str) -> zenoh.Publisher:
    """Lockstep traffic: sent at once (no batching), never dropped."""
    return session.declare_publisher(key, express=True, congestion_control=zenoh.CongestionControl.BLOCK)


def report_publisher(session: zenoh.Session, key: str) -> zenoh.Publisher:
    """Reports (telemetry): dropped rather than ever holding up the sender."""
    return session.declare_publisher(key, congestion_control=zenoh.CongestionControl.DROP)


def matched(publisher: zenoh.Publisher) -> bool:
    """Whether a publisher knows of a matching subscriber (zenoh's `matching_status` is an
    object, always truthy; its `matching` says)."""
    status: Any = publisher.matching_status
    return bool(status.matching)


def source_info(publisher: zenoh.Publisher) -> zenoh.SourceInfo:
    """What a publisher attaches to its samples so that receivers can tell its source from
    another's (its entity id; the sequence number is not used)."""
    return zenoh.SourceInfo(publisher.id, 0)


def open_from_file(path: Path | str) -> zenoh.Session:
    """A session from a complete config file (e.g. a robot's client config with credentials)."""
    return open_config(read_config_file(path), f" (from {path})")


def config_mode(path: Path | str) -> str:
    """The session mode ("peer", "client" or "router") a complete config file asks for."""
    mode = json.loads(read_config_file(path).get_json("mode"))
    return str(mode)


def run_router(config_path: Path | str, idle_exit_s: float = 1.0, note_s: float = 30.0) -> int:
    """A Zenoh router in this process (a Python session in router mode) until SIGINT/SIGTERM, or
    until every client has left: once it has had clients, `idle_exit_s` with none ends it (the
    run is over: the server and the agents are gone). Until the first client it says every
    `note_s` that it is waiting."""
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    with open_from_file(config_path) as session:
        log.info("swarm-router: up")
        t0 = last_note = time.monotonic()
        had_clients, idle_since = False, None
        while not stop.wait(0.25):
            now = time.monotonic()
            if session.info.transports():
                had_clients, idle_since = True, None
            elif had_clients:
                idle_since = now if idle_since is None else idle_since
                if now - idle_since >= idle_exit_s:
                    log.info("swarm-router: every client has left; exiting")
                    return 0
            elif now - last_note >= note_s:
                log.info(f"swarm-router: waiting for clients ({now - t0:.0f} s)")
                last_note = now
    return 0
