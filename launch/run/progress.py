"""One live line while `swarm run` runs: sim time of duration, real-time factor, ETA, robots
answering. Only on a terminal; in CI (stderr not a TTY) or with `--quiet` it prints nothing."""

from __future__ import annotations

import sys
import time
from typing import IO, Any

from launch.run.live import Status
from swarm import keys


class Progress:
    """Subscribes to the world state (the launcher's read-only monitor session) and redraws its
    line on stderr at most every `EVERY_S` seconds when `update()` is called."""

    EVERY_S = 0.5

    def __init__(self, session: Any, world: str, robots: int, duration: float, label: str):
        self.robots, self.duration, self.label = robots, duration, label
        self.stream = sys.stderr
        self.status = Status()  # the latest world state, as `swarm launch`'s line keeps it
        self._sub = session.declare_subscriber(keys.world_state(world), self.status)
        self._last_draw = 0.0
        self._first: tuple[float, float] | None = None  # (sim t, wall) of the first state seen
        self._drawn = False

    def line(self, now: float) -> str:
        s = self.status.state
        if s is None:
            return f"{self.label}: waiting for the world state"
        if self._first is None:
            self._first = (s.t, now)
        t0, w0 = self._first
        rtf = (s.t - t0) / (now - w0) if now > w0 + 0.2 else 0.0
        eta = f"ETA {(self.duration - s.t) / rtf:4.0f} s" if rtf > 0 else "ETA    ? s"
        return (
            f"{self.label}: t={s.t:7.2f} of {self.duration:g} s  rtf {rtf:4.2f}  {eta}  "
            f"robots {s.answering}/{self.robots}"
        )

    def update(self) -> None:
        now = time.monotonic()
        if now - self._last_draw < self.EVERY_S:
            return
        self._last_draw = now
        self.stream.write("\r" + self.line(now) + "\033[K")
        self.stream.flush()
        self._drawn = True

    def close(self) -> None:
        """End the line (so what follows starts on its own) and stop listening."""
        if self._drawn:
            self.stream.write("\n")
            self.stream.flush()
        try:
            self._sub.undeclare()
        except Exception:
            pass


def wanted(quiet: bool, stream: IO[str] | None = None) -> bool:
    """A live line only on a terminal, and not with --quiet."""
    s = sys.stderr if stream is None else stream
    return not quiet and s.isatty()
