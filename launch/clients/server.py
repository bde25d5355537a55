"""One message to a running world's server, from a short-lived client (the leader's, the
operator's): open a session, wait until the server's subscription is known, put, close.

A server not up yet is waited for, visibly and for at most `wait_s` (swarm/session_wait.py):
the client says where it waits at once, and ends with one line naming what to check."""

from __future__ import annotations

import time
from pathlib import Path

from swarm import session_wait, transport
from swarm.config import CLIENT_WAIT_S as DEFAULT_WAIT_S
from swarm.errors import LaunchError

MATCH_S = 3.0  # s: once connected, how long to wait for the server's subscription


class NoListener(LaunchError):
    """Connected, but no server of that world subscribes to the key (exit 1, one line, begun
    with the client's name)."""

    def __init__(self, message: str, who: str):
        super().__init__(message, who)
        self.prog = who


def send(
    key: str,
    msg: bytes,
    world: str,
    connect: str | None = None,
    zenoh_config: Path | None = None,
    wait_s: float = DEFAULT_WAIT_S,
    *,
    who: str = "swarm",
    role: str = "",
) -> str:
    """Put `msg` on `key` once a server subscribes to it; returns where it went.

    Args:
        key: the Zenoh key (the world's leader or operator topic).
        msg: the encoded message.
        world: the world's name, for the lines.
        connect: the server's endpoint (default tcp/127.0.0.1:7447), when no `zenoh_config`.
        zenoh_config: the client's credential (DIR/zenoh/ROLE.json5) of an access-controlled run.
        wait_s: the longest wait for the server (s).
        who: the piece, for its lines ("swarm leader").
        role: the credential this client would give ("leader", "operator").

    Raises:
        ServerUnreachable: nobody answered within `wait_s`, or the session was refused.
        NoListener: connected, but no server of world `world` listens there.
    """
    endpoint = connect or transport.DEFAULT_ENDPOINT
    session = session_wait.open_waiting(
        [endpoint], who=who, timeout_s=wait_s, credentials=zenoh_config, role=role
    )
    where = str(zenoh_config) if zenoh_config is not None else endpoint
    with session:
        pub = session.declare_publisher(key)
        deadline = time.monotonic() + MATCH_S
        while not transport.matched(pub) and time.monotonic() < deadline:
            time.sleep(0.02)
        if not transport.matched(pub):
            may = f"; is {zenoh_config} the {role}'s credential of that run?" if zenoh_config and role else ""
            raise NoListener(f"no physics server of world {world!r} listens at {where}{may}", who)
        pub.put(msg)
        time.sleep(0.05)  # let the put leave before the session closes
        pub.undeclare()
    return where
