"""Zenoh session configuration. The default is an embedded peer setup on loopback: multicast and
gossip scouting off, explicit endpoints, so it works with no network and no router (NOTES §7)."""

from __future__ import annotations

import json
import os
import socket

# The most consistent latency on a 2-core machine (NOTES §7); set before zenoh starts its runtime.
os.environ.setdefault(
    "ZENOH_RUNTIME",
    "(app:(worker_threads:1),acc:(handover:app),tx:(handover:app),rx:(handover:app),net:(handover:app))")

import zenoh  # noqa: E402

DEFAULT_PORT = 7447
DEFAULT_ENDPOINT = f"tcp/127.0.0.1:{DEFAULT_PORT}"


def config(listen: list[str] = (), connect: list[str] = (), mode: str = "peer",
           connect_timeout_s: float = 20.0) -> zenoh.Config:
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


def open_session(listen: list[str] = (), connect: list[str] = (), mode: str = "peer",
                 connect_timeout_s: float = 20.0) -> zenoh.Session:
    return zenoh.open(config(listen, connect, mode, connect_timeout_s))


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free a moment ago (bind to 0, read it, release it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def fast_publisher(session: zenoh.Session, key: str) -> zenoh.Publisher:
    """Lockstep traffic: sent at once (no batching), never dropped."""
    return session.declare_publisher(key, express=True,
                                     congestion_control=zenoh.CongestionControl.BLOCK)


def open_from_file(path) -> zenoh.Session:
    """A session from a complete config file (e.g. a robot's client config with credentials)."""
    return zenoh.open(zenoh.Config.from_file(str(path)))


def run_router(config_path, log=print) -> int:
    """A Zenoh router in this process (a Python session in router mode) until SIGINT/SIGTERM."""
    import signal
    import threading
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    with open_from_file(config_path):
        log("swarm-router: up", flush=True)
        while not stop.wait(0.5):
            pass
    return 0
