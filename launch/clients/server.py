"""One message to a running world's server, from a short-lived client (the leader's, the
operator's): open a session, wait until the server's subscription is known, put, close."""

from __future__ import annotations

import time
from pathlib import Path

from swarm import transport
from swarm.errors import UsageError


def send(
    key: str, msg: bytes, world: str, connect: str | None = None, zenoh_config: Path | None = None,
    wait_s: float = 3.0,
) -> str:  # fmt: skip
    """Put `msg` on `key` once a server subscribes to it; returns where it went. Raises
    UsageError (one line) if no server is reachable or none listens for world `world`."""
    endpoint = connect or transport.DEFAULT_ENDPOINT
    try:
        if zenoh_config is not None:
            endpoint = str(zenoh_config)
            session = transport.open_from_file(zenoh_config)
        else:
            session = transport.open_session(connect=[endpoint], connect_timeout_s=2.0)
    except Exception:
        raise UsageError(f"no physics server reachable at {endpoint}") from None
    with session:
        pub = session.declare_publisher(key)
        deadline = time.monotonic() + wait_s
        while not transport.matched(pub) and time.monotonic() < deadline:
            time.sleep(0.02)
        if not transport.matched(pub):
            raise UsageError(f"no physics server for world {world!r} at {endpoint}")
        pub.put(msg)
        time.sleep(0.05)  # let the put leave before the session closes
        pub.undeclare()
    return endpoint
