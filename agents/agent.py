"""One robot's agent: its own model, its own control law, its own sensors. Nothing else."""

from __future__ import annotations

import math
import sys
import time

import numpy as np

from agents.controller import make_law
from agents.guiding_wrench import make_estimator
from agents.model import RobotModel
from swarm.safety import TorqueLimiter

DT = 0.001  # the control period (s)


class Agent:
    """Transport-free core: readings in, torque out, once per tick.

    The configured share of the load is `agent.share_mass` (kg) at `agent.share_com` (TCP frame);
    `mass_bias` scales the believed mass (e.g. -0.2 for 20 % light) for robustness studies.
    """

    def __init__(self, robot_id: int, agent_cfg: dict):
        self.id = robot_id
        share = max(0.0, agent_cfg["share_mass"]) * (1.0 + agent_cfg["mass_bias"])
        self.model = RobotModel(share, agent_cfg["share_com"])
        self.estimator = make_estimator(self.model, agent_cfg, DT)
        self.law = make_law(agent_cfg | {"share_mass": share}, DT)
        self.obs = {"t": 0.0, "q": None, "dq": None, "ddq": None, "wrench": None}
        self.limiter = TorqueLimiter()
        self.started = False
        self.faults = 0
        self.logged_switches = 0
        self.ticks = 0
        self._compute_us = np.zeros(1 << 16)  # ring buffer of recent step times
        self.estimates = np.zeros((1 << 16, 7))  # [t, ŵ] at 100 Hz, the last ~11 min
        self.tau = np.zeros(7)

    def step(self, s: dict) -> tuple[np.ndarray, str]:
        """Torque and status answering one sensor message (already decoded)."""
        t0 = time.perf_counter()
        q, dq = s["q"], s["dq"]
        try:
            self.model.update(q, dq)
            obs = self.obs
            obs["t"], obs["q"], obs["dq"] = s["t"], q, dq
            obs["wrench"] = self.estimator.update(s)
            obs["ddq"] = self.estimator.ddq
            if not self.started:
                self.law.start(self.model, obs)
                self.started = True
            tau = self.law.torque(self.model, obs)
            if not math.isfinite(tau.dot(tau)):  # NaN or inf anywhere
                raise FloatingPointError("non-finite torque")
            status = "ok"
        except Exception as exc:  # a fault holds the last torque, as the robot would on a lost command
            if not self.faults:
                print(f"agent {self.id}: fault at t={s['t']:.3f}: {type(exc).__name__}: {exc}",
                      file=sys.stderr, flush=True)
            self.faults += 1
            tau, status = self.limiter.last.copy(), "fault"
        if len(self.law.switches) > self.logged_switches:
            for e in self.law.switches[self.logged_switches:]:
                print(f"agent {self.id}: context {e.source} -> {e.target} at t={e.t:.3f} s "
                      f"({e.dimension} {e.wrench:+.2f} held past t_th)", file=sys.stderr, flush=True)
            self.logged_switches = len(self.law.switches)
        self.tau = self.limiter(tau)
        if self.ticks % 10 == 0 and self.obs["wrench"] is not None:
            row = self.estimates[(self.ticks // 10) & 0xFFFF]
            row[0] = s["t"]
            row[1:] = self.obs["wrench"]
        self._compute_us[self.ticks & 0xFFFF] = (time.perf_counter() - t0) * 1e6
        self.ticks += 1
        return self.tau, status

    def estimate_log(self) -> np.ndarray:
        """The recorded [t, estimated wrench at the TCP, base frame] rows, oldest first."""
        n = min((self.ticks + 9) // 10, len(self.estimates))
        start = ((self.ticks + 9) // 10) & 0xFFFF if n == len(self.estimates) else 0
        return np.roll(self.estimates, -start, axis=0)[:n]

    def stats(self) -> dict:
        c = self._compute_us[1:min(self.ticks, 1 << 16)] if self.ticks > 1 else np.zeros(1)
        return {"id": self.id, "ticks": self.ticks, "faults": self.faults,
                "rate_clamps": self.limiter.rate_clamps, "limit_clamps": self.limiter.limit_clamps,
                "compute_p50_us": float(np.percentile(c, 50)),
                "compute_p99_us": float(np.percentile(c, 99)),
                "switches": [s.as_dict() for s in self.law.switches]}
