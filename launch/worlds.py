"""The worlds running from this folder: what `swarm leader` and `swarm robot` connect to when they
are not told. A run folder (`swarm launch`, `swarm run`) holds `world.json` (its world name, the
endpoint its clients connect to, whether access control is on) and `pids.json`; a world is
running while its server's PID is alive and is a physics server."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import NamedTuple

WORLD_FILE = "world.json"


class RunningWorld(NamedTuple):
    folder: Path
    world: str
    endpoint: str
    access_control: bool

    def credential(self, role: str) -> Path:
        """The client config of `role` (leader, operator, monitor) in an access-controlled run."""
        return self.folder / "zenoh" / f"{role}.json5"


def write_world(folder: Path, world: str, endpoint: str, access_control: bool) -> None:
    info = {"world": world, "endpoint": endpoint, "access_control": access_control}
    (folder / WORLD_FILE).write_text(json.dumps(info))


def _is_server(pid: int) -> bool:
    """A live process whose command line is a physics server (not a reused PID)."""
    try:
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        try:
            os.kill(pid, 0)
        except (ProcessLookupError, PermissionError):
            return False
        return True  # no /proc: alive is the best we know
    return b"physics_server" in cmdline


def running_worlds(root: Path = Path("runs")) -> list[RunningWorld]:
    """The worlds whose run folder is under `root` (one level, or two for a run's variants) and
    whose server is running."""
    found = []
    for info in sorted([*root.glob(f"*/{WORLD_FILE}"), *root.glob(f"*/*/{WORLD_FILE}")]):
        folder = info.parent
        try:
            w = json.loads(info.read_text())
            pid = int(json.loads((folder / "pids.json").read_text())["server"])
        except (OSError, ValueError, KeyError, TypeError):
            continue
        if _is_server(pid):
            found.append(RunningWorld(folder, str(w["world"]), str(w["endpoint"]), bool(w["access_control"])))
    return found
