"""A session that waits for its server, visibly and for a bounded time (issue 27).

Across hosts the agents are often started before their server, so a piece that cannot reach
its endpoint should wait. Zenoh's own `open` in client mode either gives up after its connect
timeout with a Rust error (`Unable to connect to any of [Single(tcp/…)]. Timeout! at …/
orchestrator.rs:388`) or, with no timeout, waits silently. Here each attempt is short (the first
0.2 s, then 0.5 s); after the first fails the piece says, in one line, where it is waiting, and
again every `note_every_s`; at `timeout_s` it ends with one line naming the endpoint and what to
check. Between attempts it looks at `stop` (a signal handler's flag), so Ctrl-C ends the wait
within an attempt.

A wrong credential fails the same way in Zenoh (the router drops the handshake), but waiting
cannot mend it. So after a failed attempt the piece tries a plain TCP connect to each endpoint:
when something accepts there for `REFUSED_ATTEMPTS` attempts in a row, the session was refused,
not unanswered, and the piece ends at once with a line naming the credentials to check.
"""

from __future__ import annotations

import json
import logging
import socket
import time
from collections.abc import Callable
from pathlib import Path

import zenoh

from swarm import transport
from swarm.errors import LaunchError
from swarm.transport import plain

log = logging.getLogger("swarm")

FIRST_ATTEMPT_S = 0.2  # s: the first try, before the piece says it is waiting
ATTEMPT_S = 0.5  # s: each later try (so a stop request is seen this often)
NOTE_EVERY_S = 10.0  # s between reminders
REFUSED_ATTEMPTS = 2  # failed attempts, with a listener there, before the session counts as refused
PROBE_S = 0.2  # s: the TCP connect that tells a listener from nobody


class ServerUnreachable(LaunchError):
    """Nobody answered at the endpoint within the wait (exit 1, one line). Its line begins with
    the piece's name (`prog`), not the command's: "swarm-agent 0: error: nobody answered at …"."""

    def __init__(self, message: str, who: str):
        super().__init__(message, who)
        self.prog = who


class SessionRefused(ServerUnreachable):
    """Something listens at the endpoint but refused the session: a wrong or missing
    credential, or not a Zenoh server (exit 1, one line)."""


def listening(endpoints: list[str]) -> bool:
    """Whether a plain TCP connect succeeds at any `tcp/HOST:PORT` endpoint."""
    for e in endpoints:
        proto, _, addr = e.partition("/")
        host, _, port = addr.split("#", 1)[0].rpartition(":")
        if proto != "tcp" or not port.isdigit():
            continue
        try:
            with socket.create_connection((host.strip("[]"), int(port)), timeout=PROBE_S):
                return True
        except OSError:
            continue
    return False


def endpoints_of(conf: zenoh.Config) -> list[str]:
    """The endpoints a configuration connects to."""
    try:
        return [str(e) for e in json.loads(conf.get_json("connect/endpoints"))]
    except (ValueError, TypeError):
        return []


def open_waiting(
    connect: list[str] | tuple[str, ...] = (),
    *,
    who: str,
    timeout_s: float,
    stop: Callable[[], bool] = lambda: False,
    credentials: Path | None = None,
    note_every_s: float = NOTE_EVERY_S,
    role: str = "",
    peer: str = "the server",
) -> zenoh.Session:
    """Open a client session, retrying until `timeout_s` while nobody answers.

    Args:
        connect: the endpoints to reach, when no `credentials` (a peer configuration).
        who: the piece, for its lines ("swarm-agent 0").
        timeout_s: the longest wait (s).
        stop: True once the wait should end (Ctrl-C): raises KeyboardInterrupt.
        credentials: the piece's complete config file (its credentials and its endpoints),
            read fresh for each attempt; its faults are one line (UsageError) before the first.
        note_every_s: s between the reminders.
        role: the credential a piece without one should give ("leader": DIR/zenoh/leader.json5).
        peer: what the piece waits for, in its lines ("the server", "the router").

    Raises:
        ServerUnreachable: nobody answered within `timeout_s` (one line, what to check).
        SessionRefused: a listener at the endpoint refused the session (one line, at once).
        KeyboardInterrupt: `stop()` became true while waiting.
    """
    if credentials is not None:
        path = credentials
        transport.read_config_file(path)  # missing or unreadable: one line, before any attempt
        make_config: Callable[[], zenoh.Config] = lambda: transport.read_config_file(path)  # noqa: E731
    else:
        make_config = lambda: transport.config(connect=list(connect))  # noqa: E731
    t0 = time.monotonic()
    first_note: float | None = None
    last_note = 0.0
    refused = 0
    while True:
        conf = make_config()
        endpoints = endpoints_of(conf)
        where = ", ".join(endpoints) or "its endpoint"
        attempt = FIRST_ATTEMPT_S if first_note is None else ATTEMPT_S
        conf.insert_json5("connect/timeout_ms", str(int(attempt * 1000)))
        conf.insert_json5("connect/exit_on_failure", "true")
        try:
            return zenoh.open(conf)
        except zenoh.ZError as exc:
            log.debug("%s: %s", who, plain(exc))
            if "Unable to connect" not in str(exc):
                raise ServerUnreachable(
                    f"{who}: could not open a session to {where}: {plain(exc)}", who
                ) from None
        if stop():
            raise KeyboardInterrupt
        refused = refused + 1 if listening(endpoints) else 0
        if refused >= REFUSED_ATTEMPTS:
            if credentials is not None:
                check = f"check the credentials in {credentials} (the right run's, the right role's)"
            else:
                check = "if its access control is on (the default), give --zenoh-config " + (
                    f"DIR/zenoh/{role}.json5" if role else "with the run's credential for this piece"
                )
            raise SessionRefused(f"{peer} at {where} refused the session: {check}", who)
        now = time.monotonic()
        if first_note is None:
            first_note = last_note = now
            log.info(f"{who}: waiting for {peer} at {where} … (up to {timeout_s:g} s; Ctrl-C to stop)")
        elif now - last_note >= note_every_s:
            last_note = now
            log.info(f"{who}: still waiting for {peer} at {where} ({now - t0:.0f} s of {timeout_s:g} s)")
        if now - t0 >= timeout_s:
            check = f", and the credentials in {credentials}" if credentials is not None else ""
            raise ServerUnreachable(
                f"nobody answered at {where} within {timeout_s:g} s; check that {peer} "
                f"is running, its address and port{check}",
                who,
            )
