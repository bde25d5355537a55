"""The exception hierarchy, and how every process entry point reports an error: one line."""

from __future__ import annotations

import logging
import os
import shutil
import sys
from collections.abc import Callable
from pathlib import Path

from swarm.config_tables import ConfigError
from swarm.robot_description import DescriptionNotFound


class SwarmError(Exception):
    """Base of the project's own errors."""


class UsageError(SwarmError):
    """Bad input from the command line (exit 2)."""


class LaunchError(SwarmError, RuntimeError):
    """A child failed to start or died; the message says which and why, in one line. `who`
    names the process at fault (e.g. "agent2", "server"), "launcher" if none."""

    def __init__(self, message: str, who: str = "launcher"):
        super().__init__(message)
        self.who = who


class MalformedMessage(SwarmError, ValueError):
    """A record's message, or a channel's schema, that does not decode (cut short, of another
    shape, from an incompatible version): the record's reader counts such messages and skips
    them (launch/run/record.py)."""


USAGE_ERRORS: tuple[type[Exception], ...] = (UsageError, ConfigError, DescriptionNotFound)


def one_line_errors(
    prog: str, call: Callable[[], int], usage: tuple[type[Exception], ...] = USAGE_ERRORS
) -> int:
    """`call()`'s exit code, with every error as one line on stderr: `usage` errors exit 2,
    Ctrl-C 130, anything else (a launch failure, a crash) 1; SWARM_DEBUG=1 re-raises those. The
    line begins with `prog`, or with the error's own `prog` where it names the piece."""
    try:
        return call()
    except usage as exc:
        print(f"{getattr(exc, 'prog', prog)}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if os.environ.get("SWARM_DEBUG"):
            raise
        print(f"{getattr(exc, 'prog', prog)}: error: {exc}", file=sys.stderr)
        return 1


def setup_logging(level: int = logging.INFO) -> None:
    """Log lines as plain messages on stderr, as a terminal user reads them."""
    logging.basicConfig(level=level, format="%(message)s", stream=sys.stderr, force=True)


def write_failure(exc: BaseException, path: Path | str) -> str:
    """One line for a file that could not be written: which file, and why in words (issue 27).
    An OSError says why itself ("no space left on device"); a library's wrapped I/O error (the
    record's MCAP writer) does not, so a full disk is told from the free space left."""
    if isinstance(exc, OSError) and exc.strerror:
        reason = exc.strerror[0].lower() + exc.strerror[1:]
    else:
        try:
            free = shutil.disk_usage(Path(path).parent).free
        except OSError:
            free = None
        reason = "no space left on device" if free is not None and free < FULL_BELOW else "the write failed"
    return f"cannot write {path}: {reason}"


FULL_BELOW = 1 << 20  # bytes: a filesystem with less free is taken as full (`write_failure`)
