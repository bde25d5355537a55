"""A JSON file a user gave or a run wrote, read with its faults told in one line (issue 27):
missing, unreadable, or not JSON (with where it stops, the sign of a file cut short)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from swarm.errors import UsageError


class BadJsonFile(UsageError):
    """A JSON file that is missing, unreadable or not JSON (exit 2, one line)."""


def read_json(path: Path, what: str) -> Any:
    """The parsed contents of `path`.

    Args:
        path: the file.
        what: what it is, for the line ("config", "agent config").

    Raises:
        BadJsonFile: "config DIR/config.json is not valid JSON at line 2, column 1 (cut short?)".
    """
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise BadJsonFile(f"{what} {path} not found") from None
    except IsADirectoryError:
        raise BadJsonFile(f"{what} {path} is a folder, not a file") from None
    except (OSError, UnicodeDecodeError) as exc:
        why = exc.strerror.lower() if isinstance(exc, OSError) and exc.strerror else "not text"
        raise BadJsonFile(f"cannot read {what} {path}: {why}") from None
    if not text.strip():
        raise BadJsonFile(f"{what} {path} is empty")
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        # the reader stopped at the end, or in a string that runs to the end: the file is cut short
        at_end = exc.pos >= len(text.rstrip()) or exc.msg.startswith("Unterminated string")
        cut = " (cut short?)" if at_end else ""
        raise BadJsonFile(
            f"{what} {path} is not valid JSON at line {exc.lineno}, column {exc.colno}{cut}"
        ) from None
