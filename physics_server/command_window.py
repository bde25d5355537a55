"""Which command each step applies: one tick of latency, as on a robot (issue 26,
docs/latency.md).

A command answers the tick whose sensors it read (its `seq`). A sampled controller's torque,
computed from the state at tick k, acts during tick k+1, and the spine keeps that timing:

- **Lockstep, `latency_ticks` L = 1.** Step k applies every active robot's command answering
  k−1, so the server can publish tick k's sensors and step while the agents compute. A command
  answering k that arrives before step k is held for step k+1 (it is *early*, not refused). A
  robot's first step after it starts (tick 0, or the tick of an operator's reset) has no earlier
  answer: that step applies the answer to its own tick, and the next step applies it again.
- **Lockstep, L = 0.** Step k applies the command answering k: the strict chain.
- **Real time.** Step k applies, per robot, the newest command that has arrived answering a tick
  no later than k − L and no older than `max_age` ticks: a new one if one came, else the one
  applied last, again, while it is young enough. A command older than one already applied is
  never applied. A robot with none young enough holds its last torque (counted toward its
  watchdog).

Every applied command's age (k − seq) is counted per robot, and so is every held tick.
"""

from __future__ import annotations

from enum import Enum
from typing import Any

import numpy as np

from swarm.messages import Command


class Arrival(Enum):
    """What an arriving command is, for the tick now open."""

    DUE = "due"  # applicable at this step (it may replace an older one not yet applied)
    EARLY = "early"  # answers the tick just published: held for the next step
    DUPLICATE = "duplicate"  # the same answer again (a re-offered tick)
    # too old for this step (lockstep: the tick before the due one; real time: beyond max_age)
    LATE = "late"
    STALE = "stale"  # older still, or older than a command already applied
    FUTURE = "future"  # answers a tick not yet published


class CommandWindow:
    """Per robot: the tick its due command answers, the early command held, the ages applied."""

    def __init__(self, *, n: int, latency_ticks: int, max_age: int):
        """Args:
        n: the number of robots.
        latency_ticks: L, 0 or 1: the earliest step a command answering tick k may act in is
            k + L.
        max_age: in real time, the oldest command applied, in ticks (≥ L).
        """
        if latency_ticks not in (0, 1):
            raise ValueError(f"latency_ticks must be 0 or 1, got {latency_ticks}")
        if max_age < max(latency_ticks, 1):
            raise ValueError(f"max_age must be at least max(latency_ticks, 1), got {max_age}")
        self.n, self.latency, self.max_age = n, latency_ticks, max_age
        self.start = [0] * n  # each robot's first tick (0, or its reset's)
        self.restarting: set[int] = {*range(n)} if latency_ticks else set()  # at or before their first step
        # per robot, as lists: read and written one robot at a time, where numpy's scalar access
        # costs more than the work
        self.seq = [-1] * n  # the seq of the command held for this step (valid where received)
        self.applied = [-1] * n  # the newest seq applied
        self.early: list[tuple[Command, Any] | None] = [None] * n  # (message, source)
        self.skipped = 0  # lockstep: answers to a tick due that never came (`arrival`)
        self._early_any = False
        # columns: age 0 … max_age, then held (no command young enough)
        self.ages = [[0] * (max_age + 2) for _ in range(n)]

    def due_tick(self, i: int, tick: int) -> int:
        """The tick robot i's command applied at step `tick` answers (lockstep)."""
        return max(tick - self.latency, self.start[i])

    def arrival(self, i: int, seq: int, tick: int, received: bool, realtime: bool) -> Arrival:
        """Classify robot i's command answering `seq`, arriving while tick `tick` is open;
        `received`: a command is already held for this step."""
        if seq > tick:
            return Arrival.FUTURE
        if not realtime:
            due = self.due_tick(i, tick)
            if seq == due:
                return Arrival.DUPLICATE if received else Arrival.DUE
            if seq > due:  # L = 1: the tick just published
                held = self.early[i]
                if held is not None and held[0].seq == seq:
                    return Arrival.DUPLICATE
                if not received:
                    # an agent answers in order: an answer to this tick before the one due means
                    # the due tick's reading never reached it (replaced, or lost); its timing
                    # starts again here, as after a reset, and the answer is due now
                    self.restart(i, tick)
                    self.skipped += 1
                    return Arrival.DUE
                return Arrival.EARLY
            return Arrival.LATE if seq == due - 1 else Arrival.STALE
        if seq > tick - self.latency:
            held = self.early[i]
            return Arrival.DUPLICATE if held is not None and held[0].seq == seq else Arrival.EARLY
        newest = max(int(self.applied[i]), int(self.seq[i]) if received else -1)
        if seq == newest:
            return Arrival.DUPLICATE
        if seq < newest:
            return Arrival.STALE
        return Arrival.LATE if tick - seq > self.max_age else Arrival.DUE

    def hold_early(self, i: int, msg: Command, source: Any) -> None:
        """Keep robot i's early command for the next step."""
        self.early[i] = (msg, source)
        self._early_any = True

    def take_early(self) -> list[tuple[int, Command, Any]]:
        """The early commands, due from now on (after a step), in robot order; none kept."""
        if not self._early_any:
            return []
        out = [(i, e[0], e[1]) for i, e in enumerate(self.early) if e is not None]
        self.early = [None] * self.n
        self._early_any = False
        return out

    def count(self, tick: int, applied: np.ndarray, active: np.ndarray, realtime: bool) -> np.ndarray:
        """At step `tick`: the robots `applied` (a mask) act on their held commands; the other
        `active` ones keep their last torque. In real time that is their newest command applied
        again while it answers a tick no older than `max_age` (counted at its age now); beyond,
        or in lockstep, the tick holds (the `held` column). Returns the mask of robots that hold,
        for the watchdog."""
        held = np.zeros(self.n, bool)
        # per robot in Python: at a team's size (≤ 16) a few list operations cost less than the
        # numpy calls a vectorised count would make every tick
        seq, done, cap, ages = self.seq, self.applied, self.max_age, self.ages
        for i, (a, on) in enumerate(zip(applied.tolist(), active.tolist())):
            if a:
                ages[i][min(tick - seq[i], cap)] += 1
                done[i] = seq[i]
            elif on:
                age = tick - done[i]
                if realtime and done[i] >= 0 and age <= cap:
                    ages[i][age] += 1  # the newest command, still young enough, again
                else:
                    ages[i][-1] += 1
                    held[i] = True
        return held

    def keep_after_step(self, tick: int) -> list[int]:
        """Robots whose command stays due at the next step (their first step was `tick`)."""
        if not self.restarting:
            return []
        keep = [i for i in self.restarting if self.start[i] == tick]
        self.restarting = {i for i in self.restarting if self.start[i] > tick}
        return keep

    def restart(self, i: int, tick: int) -> None:
        """Robot i starts again at `tick` (an operator's reset): its first answer is to `tick`."""
        self.early[i] = None
        if self.latency:
            self.start[i] = tick
            self.restarting.add(i)

    def drop(self, i: int) -> None:
        """Robot i stopped: nothing of it is held."""
        self.early[i] = None

    def histogram(self) -> list[dict[str, int]]:
        """Per robot, how many applied commands had each age, and how many ticks held."""
        names = [str(a) for a in range(self.max_age + 1)] + ["held"]
        return [dict(zip(names, row)) for row in self.ages]
