"""`swarm launch`: keep a server and N agents running, with a one-line live status."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from launch.run.launcher import Placement, Swarm
from launch.run.processes import Child
from launch.run.record import RecordError
from launch.run.text import counted
from launch.scenarios.scenario import Scenario
from swarm import keys, messages, protocol, wire
from swarm import record_format as fmt
from swarm.errors import LaunchError, write_failure

FOXGLOVE_PORT = 8765  # `swarm launch --foxglove`'s default: the Foxglove app's own default


def load_displacement(first: np.ndarray, now: np.ndarray) -> np.ndarray:
    """The load's motion since `first`, from two poses [position, quaternion wxyz] (world):
    [Δx, Δy, Δz] (m) and the roll, pitch and yaw (rad) of the rotation between them, world axes."""

    def rotation(pose: np.ndarray) -> np.ndarray:
        w, x, y, z = pose[3:7]
        out: np.ndarray = pin.Quaternion(w, x, y, z).normalized().matrix()
        return out

    rpy = pin.rpy.matrixToRpy(rotation(now).dot(rotation(first).T))
    return np.concatenate((now[:3] - first[:3], rpy))


class Status:
    """Latest world state, from the monitoring topic, and the load's pose when it was first seen."""

    def __init__(self):
        self.state: messages.WorldState | None = None
        self.first_pose: np.ndarray | None = None
        self.prev: tuple[float, float] | None = None

    def __call__(self, sample: Any) -> None:
        try:
            state = protocol.decode_world_state(sample.payload.to_bytes())
        except wire.ProtocolError:
            return
        if self.first_pose is None:
            self.first_pose = state.load_pose.copy()
        self.state = state

    def line(self, n: int) -> str:
        s = self.state
        if s is None:
            return "waiting for the world state..."
        now = time.monotonic()
        rtf = 0.0
        if self.prev is not None and now > self.prev[1]:
            rtf = (s.t - self.prev[0]) / (now - self.prev[1])
        self.prev = (s.t, now)
        f, tq = s.leader_wrench[:3], s.leader_wrench[3:]
        fmt = lambda v: "[" + " ".join(f"{x:+.1f}" for x in v) + "]"  # noqa: E731
        assert self.first_pose is not None
        d = load_displacement(self.first_pose, s.load_pose)
        line = (
            f"t={s.t:8.2f} s  rtf {rtf:4.2f}  robots {s.answering}/{n}  "
            f"leader F={fmt(f)} N  tau={fmt(tq)} N·m  "
            f"load moved {fmt(1000 * d[:3])} mm {fmt(np.degrees(d[3:]))}°"
        )
        if s.contexts:
            line += "  contexts " + " ".join("?" if c < 0 else str(c) for c in s.contexts)
        if s.stopped:
            line += "  STOPPED " + " ".join(str(i) for i in s.stopped)
        return line


def launch_live(
    scn: Scenario,
    out: Path,
    seed: int,
    port: int,
    acl: bool = True,
    where: Placement | None = None,
    foxglove: int | None = None,
    view: bool = False,
) -> int:
    """Keep the world of `scn` running (Zenoh on `port`) until Ctrl-C, with a live status line.
    With `foxglove` (a port), the server also serves the record's channels live to Foxglove;
    with `view`, a `swarm view` window opens on it (its own process, stopped first)."""
    swarm = Swarm(scn, out, seed=seed, duration=None, port=port, acl=acl, where=where, foxglove=foxglove)
    try:
        return _live(swarm, out, acl, view)
    except LaunchError:
        print(flush=True)  # off the status line
        if swarm.running:  # a child died mid-run: its record is made whole before the line
            _recover(out)
        raise


def _recover(out: Path) -> None:
    """The run's record rewritten whole if a killed server cut it short (one line says so)."""
    from launch.run.record_recover import is_complete, recover

    path = out / fmt.RECORD_FILE
    try:
        if path.is_file() and not is_complete(path):
            r = recover(out)
            if r is not None:
                print(r.line(), flush=True)
    except (OSError, RecordError) as exc:
        why = write_failure(exc, path) if isinstance(exc, OSError) else str(exc)
        print(f"swarm: the cut-short record could not be recovered: {why}", flush=True)


def _live(swarm: Swarm, out: Path, acl: bool, view: bool) -> int:
    """`launch_live`'s loop, the world started by `with swarm`."""
    with swarm:
        status = Status()
        sub = swarm.session.declare_subscriber(keys.world_state(swarm.world), status)
        how = f"--zenoh-config {out / 'zenoh' / 'leader.json5'}" if acl else f"--connect {swarm.endpoint}"
        print(
            f"swarm: {counted(swarm.n, 'robot')} running on {swarm.endpoint} (world {swarm.world!r}, "
            f"{'access control on' if acl else 'no access control'}); push with "
            f"`swarm leader push --force 10 0 0 --duration 1 {how}`; Ctrl-C stops",
            flush=True,
        )
        if swarm.foxglove_url is not None:
            print(
                f"swarm: live in Foxglove: open {swarm.foxglove_url} (Open connection → Foxglove WebSocket)",
                flush=True,
            )
        viewer = _open_viewer(swarm, out, acl) if view else None
        try:
            while True:
                swarm.check()
                if viewer is not None and not viewer.alive():
                    code = viewer.stop()
                    why = "" if code == 0 else f" (exit {code}: {viewer.last_lines(1)})"
                    print(f"\nswarm: the viewer closed{why}; the world goes on, Ctrl-C stops it", flush=True)
                    viewer = None
                sys.stdout.write("\r" + status.line(swarm.n) + "\033[K")
                sys.stdout.flush()
                time.sleep(0.5)
        except KeyboardInterrupt:
            print("\nswarm: stopping", flush=True)
        finally:
            if viewer is not None:
                viewer.stop()
            sub.undeclare()
    return 0


def _open_viewer(swarm: Swarm, out: Path, acl: bool) -> Child:
    """`swarm view` on the running world, with the monitor's and the leader's credentials."""
    link = ["--connect", swarm.endpoint]
    if acl:
        monitor, leader = (str(out / "zenoh" / f"{who}.json5") for who in ("monitor", "leader"))
        link = ["--zenoh-config", monitor, "--leader-config", leader]
    viewer = Child("viewer", ["view", "--world", swarm.world, *link], out / "logs" / "viewer.log")
    print(
        f"swarm: a viewer opens (log {out / 'logs' / 'viewer.log'}); close its window to stop watching",
        flush=True,
    )
    return viewer
