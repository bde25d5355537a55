"""A session that waits for its server, visibly and for a bounded time (issue 27).

Across hosts the agents are often started before their server, so a piece that cannot reach
its endpoint should wait. Zenoh's own `open` in client mode either gives up after its connect
timeout with a Rust error (`Unable to connect to any of [Single(tcp/…)]. Timeout! at …/
orchestrator.rs:388`) or, with no timeout, waits silently. Here each attempt is short (the first
0.2 s, then 0.5 s); after the first fails the piece says, in one line, where it is waiting, and
again every `note_every_s`; at `timeout_s` it ends with one line naming the endpoint and what to
check. Between attempts it looks at `stop` (a signal handler's flag), so Ctrl-C ends the wait
within an attempt.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable
from pathlib import Path

import zenoh

from swarm.errors import LaunchError

log = logging.getLogger("swarm")

FIRST_ATTEMPT_S = 0.2  # s: the first try, before the piece says it is waiting
ATTEMPT_S = 0.5  # s: each later try (so a stop request is seen this often)
NOTE_EVERY_S = 10.0  # s between reminders


class ServerUnreachable(LaunchError):
    """Nobody answered at the endpoint within the wait (exit 1, one line)."""


def endpoints_of(conf: zenoh.Config) -> list[str]:
    """The endpoints a configuration connects to."""
    try:
        return [str(e) for e in json.loads(conf.get_json("connect/endpoints"))]
    except (ValueError, TypeError):
        return []


def open_waiting(
    make_config: Callable[[], zenoh.Config],
    *,
    who: str,
    timeout_s: float,
    stop: Callable[[], bool] = lambda: False,
    credentials: Path | None = None,
    note_every_s: float = NOTE_EVERY_S,
) -> zenoh.Session:
    """Open a client session, retrying until `timeout_s` while nobody answers.

    Args:
        make_config: a fresh configuration per attempt (its connect timeout is set here).
        who: the piece, for its lines ("swarm-agent 0").
        timeout_s: the longest wait (s).
        stop: True once the wait should end (Ctrl-C): raises KeyboardInterrupt.
        credentials: the config file holding the piece's credentials, named in the last line.
        note_every_s: s between the reminders.

    Raises:
        ServerUnreachable: nobody answered within `timeout_s` (one line, what to check).
        KeyboardInterrupt: `stop()` became true while waiting.
    """
    t0 = time.monotonic()
    first_note: float | None = None
    last_note = 0.0
    where = "?"
    while True:
        conf = make_config()
        where = ", ".join(endpoints_of(conf)) or "its endpoint"
        attempt = FIRST_ATTEMPT_S if first_note is None else ATTEMPT_S
        conf.insert_json5("connect/timeout_ms", str(int(attempt * 1000)))
        conf.insert_json5("connect/exit_on_failure", "true")
        try:
            return zenoh.open(conf)
        except zenoh.ZError as exc:
            if "Unable to connect" not in str(exc):
                raise ServerUnreachable(
                    f"{who}: could not open a session to {where}: {str(exc).split(' at /', 1)[0]}", who
                ) from None
        now = time.monotonic()
        if stop():
            raise KeyboardInterrupt
        if first_note is None:
            first_note = last_note = now
            log.info(f"{who}: waiting for the server at {where} … (up to {timeout_s:g} s; Ctrl-C to stop)")
        elif now - last_note >= note_every_s:
            last_note = now
            log.info(f"{who}: still waiting for the server at {where} ({now - t0:.0f} s of {timeout_s:g} s)")
        if now - t0 >= timeout_s:
            check = f", and the credentials in {credentials}" if credentials is not None else ""
            raise ServerUnreachable(
                f"{who}: no server answered at {where} within {timeout_s:g} s; check that the server "
                f"is running, its address and port{check}",
                who,
            )
