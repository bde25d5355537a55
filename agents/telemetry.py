"""What an agent reports about itself, kept out of its control step: step times, a 100 Hz log of
its wrench estimate and load belief, and log lines for faults, switches and adopted estimates."""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from agents.agent import Action, Agent
from agents.controller import DecoupledController
from swarm import messages, telemetry_codec

log = logging.getLogger("swarm.agent")
SWITCH_LINE = "agent %d: context %d -> %d at t=%.3f s (%s %+.2f held past t_th)"  # a switch's log line


class Ring:
    """The last `size` rows of a log (fixed memory), oldest first on read."""

    def __init__(self, size: int, width: int):
        self.rows = np.full((size, width), 0.0)  # written now: resident from the start, flat after
        self.n = 0

    def add(self, *values: float) -> None:
        self.rows[self.n % len(self.rows)] = values
        self.n += 1

    def since(self, k: int, most: int) -> tuple[np.ndarray, int]:
        """Up to `most` rows added after the first `k`, oldest first (rows already overwritten
        are gone), and the count to pass next time."""
        start = max(k, self.n - len(self.rows))
        idx = np.arange(start, min(self.n, start + most))
        return self.rows[idx % len(self.rows)], start + len(idx)

    def read(self) -> np.ndarray:
        if self.n <= len(self.rows):
            return self.rows[: self.n].copy()
        return np.roll(self.rows, -(self.n % len(self.rows)), axis=0)


class Telemetry:
    """Records one agent's steps; `record` is called after every `Agent.step`."""

    def __init__(self, agent: Agent, size: int = 1 << 16):
        self.agent = agent
        if size & (size - 1):
            raise ValueError(f"size must be a power of two, got {size}")
        self.step_us = np.full(size, 0.0)  # ring buffer of recent step times (µs), resident now
        self._mask = size - 1
        self.wrench_log = Ring(size, 7)  # [t, ŵ] at 100 Hz, the last ~11 min
        self.belief_log = Ring(size, 5)  # [t, m, c (TCP frame)] when the belief is revised
        self.n = 0
        self._switches = 0
        self._faults = 0
        self._adopted = False
        self._reported_beliefs = 0  # belief_log rows already in a report
        self._reported_switches = 0

    def record(self, t: float, action: Action, step_us: float) -> None:
        """After a step at sim time `t` (s) that took `step_us` (µs)."""
        a, n = self.agent, self.n
        if n % 10 == 0 and a.wrench is not None:
            self.wrench_log.add(t, *a.wrench)
        belief = action.belief
        if belief is not None:
            self.belief_log.add(belief.t, belief.mass, *belief.com)
        self.step_us[n & self._mask] = step_us
        self.n = n + 1
        if a.faults != self._faults:
            if not self._faults:
                log.warning("agent %d: %s", a.id, a.last_fault)
            self._faults = a.faults
        if len(a.law.switches) > self._switches:
            self._log_switches()
        if not self._adopted and a.belief.adopted is not None:
            s = a.belief.adopted
            log.info("agent %d: estimated load %.3f kg at %s m (TCP frame)", a.id, s.mass, np.round(s.com, 4))
            self._adopted = True

    def report_due(self) -> bool:
        """A report goes out every 10th step (100 Hz), with the wrench log's sample."""
        return (self.n - 1) % 10 == 0

    def report(self, seq: int, t: float) -> bytes:
        """The telemetry message (swarm/telemetry_codec.py) since the last one: the wrench estimate now,
        the belief revisions and the context switches since (at most
        `messages.TELEMETRY_MAX_ROWS` of each; the rest wait for the next report)."""
        a = self.agent
        limit = messages.TELEMETRY_MAX_ROWS
        new = a.law.switches[self._reported_switches : self._reported_switches + limit]
        self._reported_switches += len(new)
        switches = [messages.Switch(e.t, e.source, e.target, e.dimension, e.wrench) for e in new]
        beliefs, self._reported_beliefs = self.belief_log.since(self._reported_beliefs, limit)
        return telemetry_codec.encode_telemetry(seq, t, a.wrench, beliefs, switches)

    def _log_switches(self) -> None:
        a = self.agent
        for e in a.law.switches[self._switches :]:
            log.info(SWITCH_LINE, a.id, e.source, e.target, e.t, e.dimension, e.wrench)
        self._switches = len(a.law.switches)

    def logs(self) -> dict[str, np.ndarray]:
        return {"wrench": self.wrench_log.read(), "inertial": self.belief_log.read()}

    def stats(self) -> dict[str, Any]:
        a = self.agent
        n = min(self.n, len(self.step_us))
        c = self.step_us[1:n] if self.n > 1 else np.zeros(1)
        out = {
            "id": a.id,
            "ticks": a.ticks,
            "faults": a.faults,
            "rate_clamps": a.limiter.rate_clamps,
            "limit_clamps": a.limiter.limit_clamps,
            "slew_clamps": a.law.guide.clamps if isinstance(a.law, DecoupledController) else 0,
            "compute_p50_us": float(np.percentile(c, 50)),
            "compute_p99_us": float(np.percentile(c, 99)),
            "switches": [s.as_dict() for s in a.law.switches],
        }
        estimate = a.belief.estimate()
        if estimate is not None:
            out["estimate"] = estimate
        if a.leader is not None:  # what it did as the team's leader (issue 28)
            out["course"] = a.leader.report()
        return out
