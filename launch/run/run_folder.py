"""A run folder, held by one `swarm run` or `swarm launch` at a time.

The holder takes an exclusive `flock` on `DIR/.lock` and writes its PID there. The kernel lets
go of the lock when the holder exits, however it exits (kill -9 included), so a stale lock never
blocks a later run. A second run into a folder in use fails at once, naming the holder's PID.
A run that takes a folder first clears what an earlier run left there (only the files runs write).
"""

from __future__ import annotations

import fcntl
import os
import shutil
from pathlib import Path
from typing import IO

from swarm.errors import UsageError

LOCK_FILE = ".lock"
# what a run writes into its folder (a variant's subfolder holds the same): cleared at the start
OUTPUT_FILES = (
    "record.mcap",
    "record.cut.mcap",
    "server.json",
    "router.json",
    "summary.json",
    "pids.json",
    "config.json",
    "trajectory.npz",
    "relay.json",
)
OUTPUT_DIRS = ("agents", "logs", "zenoh")


class FolderInUse(UsageError):
    """Another live process holds the run folder."""


class RunFolder:
    """Hold `path` for this process: `with RunFolder(path): ...` (or `acquire`/`release`)."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self._file: IO[str] | None = None

    def acquire(self) -> RunFolder:
        blocker = next((p for p in (self.path, *self.path.parents) if p.exists()), None)
        if blocker is not None and not blocker.is_dir():
            what = "is a file" if blocker == self.path else f"is inside {blocker}, a file"
            raise UsageError(f"--out {self.path} {what}, not a folder: name a folder (it is made if missing)")
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            f = open(self.path / LOCK_FILE, "a+")
        except OSError as exc:
            why = exc.strerror.lower() if exc.strerror else "it cannot be written"
            raise UsageError(
                f"cannot write the run folder {self.path}: {why}; name another with --out"
            ) from None
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.seek(0)
            holder = f.read().strip() or "unknown"
            f.close()
            raise FolderInUse(
                f"run folder {self.path} is in use by pid {holder}; wait for it, or choose another --out"
            ) from None
        f.seek(0)
        f.truncate()
        f.write(f"{os.getpid()}\n")
        f.flush()
        self._file = f
        return self

    def release(self) -> None:
        if self._file is not None:
            self._file.close()  # closing the descriptor drops the flock
            self._file = None

    def __enter__(self) -> RunFolder:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


def clear_outputs(folder: Path, scenario: str, variants: tuple[str, ...] = ()) -> None:
    """Remove what an earlier run of `scenario` wrote into `folder` and its variants' subfolders:
    only the files and folders runs write (and `<scenario>.png`, `<scenario>.mp4`); anything else
    is left alone."""
    folder = Path(folder)
    for d in [folder, *(folder / v for v in variants)]:
        if not d.is_dir():
            continue
        for name in (*OUTPUT_FILES, f"{scenario}.png", f"{scenario}.mp4"):
            (d / name).unlink(missing_ok=True)
        for name in OUTPUT_DIRS:
            if (d / name).is_dir():
                shutil.rmtree(d / name, ignore_errors=True)
