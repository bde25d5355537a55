"""The operator's client: one command (reset a stopped robot), validated, sent to a running
world's server on the operator topic. Under access control only the operator credential
(DIR/zenoh/operator.json5) may put there (docs/access-control.md)."""

from __future__ import annotations

import time
from pathlib import Path

from swarm import keys, protocol, transport
from swarm.config import MAX_ROBOTS
from swarm.errors import UsageError


def reset_message(robot: int) -> bytes:
    """A reset of robot `robot`'s safe stop; the id must be 0 … MAX_ROBOTS − 1."""
    if not 0 <= robot < MAX_ROBOTS:
        raise UsageError(f"robot must be between 0 and {MAX_ROBOTS - 1}, got {robot}")
    return protocol.encode_operator("reset", robot)


def send(
    msg: bytes, world: str, connect: str | None = None, zenoh_config: Path | None = None, wait_s: float = 3.0
) -> str:
    """Put `msg` on the world's operator topic once a server listens; returns where it went."""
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
        pub = session.declare_publisher(keys.operator(world))
        deadline = time.monotonic() + wait_s
        while not transport.matched(pub) and time.monotonic() < deadline:
            time.sleep(0.02)
        if not transport.matched(pub):
            raise UsageError(f"no physics server for world {world!r} at {endpoint}")
        pub.put(msg)
        time.sleep(0.05)  # let the put leave before the session closes
        pub.undeclare()
    return endpoint
