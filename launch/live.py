"""`swarm launch`: keep a server and N agents running, with a one-line live status."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

from launch.launcher import Placement, Swarm
from launch.scenario import Scenario
from launch.text import counted
from swarm import keys, protocol


class Status:
    """Latest world state, from the monitoring topic."""

    def __init__(self):
        self.state: protocol.WorldState | None = None
        self.prev: tuple[float, float] | None = None

    def __call__(self, sample: Any) -> None:
        try:
            self.state = protocol.decode_world_state(sample.payload.to_bytes())
        except protocol.ProtocolError:
            pass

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
        return (
            f"t={s.t:8.2f} s  rtf {rtf:4.2f}  robots {s.answering}/{n}  "
            f"leader F={fmt(f)} N  tau={fmt(tq)} N·m  load z={s.load_pose[2]:.3f} m"
        )


def launch_live(
    scn: Scenario, out: Path, seed: int, port: int, acl: bool = True, where: Placement | None = None
) -> int:
    with Swarm(scn, out, seed=seed, duration=None, port=port, acl=acl, where=where) as swarm:
        status = Status()
        sub = swarm.session.declare_subscriber(keys.world_state(swarm.world), status)
        how = f"--zenoh-config {out / 'zenoh' / 'leader.json5'}" if acl else f"--connect {swarm.endpoint}"
        print(
            f"swarm: {counted(swarm.n, 'robot')} running on {swarm.endpoint} (world {swarm.world!r}, "
            f"{'access control on' if acl else 'no access control'}); push with "
            f"`swarm leader push --force 10 0 0 --duration 1 {how}`; Ctrl-C stops",
            flush=True,
        )
        try:
            while True:
                swarm.check()
                sys.stdout.write("\r" + status.line(swarm.n) + "\033[K")
                sys.stdout.flush()
                time.sleep(0.5)
        except KeyboardInterrupt:
            print("\nswarm: stopping", flush=True)
        finally:
            sub.undeclare()
    return 0
