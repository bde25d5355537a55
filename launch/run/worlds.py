"""The worlds running from this folder: what `swarm leader` and `swarm robot` connect to when they
are not told. A run folder (`swarm launch`, `swarm run`) holds `world.json` (its world name, the
endpoint its clients connect to, whether access control is on) and `pids.json`; a world is
running while its server's PID is alive and is a physics server."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import NamedTuple

from swarm.errors import UsageError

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


class Target(NamedTuple):
    """Where a client goes: an endpoint to connect to (no access control), or the client config
    of its role (access control), and the world's name."""

    connect: str | None
    zenoh_config: Path | None
    world: str


def find_target(connect: str | None, zenoh_config: Path | None, world: str, role: str) -> Target:
    """As told (`connect` or `zenoh_config`), or else the one world running from this folder
    (named `world` unless that is "default"), through its credential for `role` if it has access
    control; UsageError if several are running. Nothing found: as told (Zenoh's defaults)."""
    if connect is not None or zenoh_config is not None:
        return Target(connect, zenoh_config, world)
    worlds = running_worlds()
    if world != "default":
        worlds = [w for w in worlds if w.world == world]
    if len(worlds) > 1:
        folders = ", ".join(str(w.folder) for w in worlds)
        w = worlds[0]
        example = f"--zenoh-config {w.credential(role)}" if w.access_control else f"--connect {w.endpoint}"
        n = len(worlds)
        raise UsageError(f"{n} worlds are running from this folder ({folders}); say which, e.g. {example}")
    if worlds:
        w = worlds[0]
        if w.access_control:
            return Target(None, w.credential(role), w.world)
        return Target(w.endpoint, None, w.world)
    return Target(None, None, world)
