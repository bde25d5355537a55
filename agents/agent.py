"""One robot's agent: its own model, its own control law, its own sensors. Nothing else."""

from __future__ import annotations

import math
import sys
import time

import numpy as np

from agents.base_drive import BaseDrive
from agents.controller import make_law
from agents.excitation import Excitation
from agents.guiding_wrench import make_estimator
from agents.inertial_estimator import InertialEstimator
from agents.model import GRAVITY, RobotModel
from agents.share_estimator import ShareEstimator
from swarm.safety import TorqueLimiter

DT = 0.001  # the control period (s)


class Ring:
    """The last `size` rows of a log (fixed memory), oldest first on read."""

    def __init__(self, size: int, width: int):
        self.rows = np.zeros((size, width))
        self.n = 0

    def add(self, *values) -> None:
        self.rows[self.n % len(self.rows)] = values
        self.n += 1

    def read(self) -> np.ndarray:
        if self.n <= len(self.rows):
            return self.rows[:self.n].copy()
        return np.roll(self.rows, -(self.n % len(self.rows)), axis=0)


class Agent:
    """Transport-free core: readings in, torque out, once per tick.

    The configured share of the load is `agent.share_mass` (kg) at `agent.share_com` (TCP frame);
    `mass_bias` scales the believed mass (e.g. -0.2 for 20 % light) for robustness studies.
    With `agent.estimation = "excite"` the agent knows nothing of its load at first: it runs the
    excitation trajectory, estimates mass and CoM with the two-stage RLS, and hands the estimate
    (and the sensor bias it found) to the model, the wrench estimate and the law before starting
    the law at the pose where the excitation ended.
    """

    def __init__(self, robot_id: int, agent_cfg: dict):
        self.id, self.cfg = robot_id, agent_cfg
        estimating = agent_cfg["estimation"] == "excite"
        sharing = agent_cfg["estimation"] == "share"
        share = 0.0 if estimating or sharing else (
            max(0.0, agent_cfg["share_mass"]) * (1.0 + agent_cfg["mass_bias"]))
        # a known share is taken when the grasp closes (at once if it is closed from the start)
        self.known_share = share if agent_cfg["share"] == "known" else None
        self.known_t0: float | None = None
        if self.known_share is not None:
            share = 0.0
        self.model = RobotModel(share, [0.0, 0.0, 0.0] if estimating or sharing else agent_cfg["share_com"])
        self.estimator = make_estimator(self.model, agent_cfg | ({"tare_s": 0.0} if estimating else {}), DT)
        self.law = make_law(agent_cfg | {"share_mass": share}, DT)
        self.excitation = Excitation(agent_cfg["excite_s"]) if estimating else None
        self.inertial = InertialEstimator(self.model, DT) if estimating else None
        self.share = ShareEstimator(DT) if sharing else None
        self.obs = {"t": 0.0, "q": None, "dq": None, "ddq": None, "wrench": None}
        self.limiter = TorqueLimiter()
        self.started = False
        self.faults = 0
        self.logged_switches = 0
        self.ticks = 0
        self._compute_us = np.zeros(1 << 16)  # ring buffer of recent step times
        self.wrench_log = Ring(1 << 16, 7)     # [t, ŵ] at 100 Hz, the last ~11 min
        self.inertial_log = Ring(1 << 16, 5)   # [t, m, c (TCP frame)] at 100 Hz while estimating
        self.tau = np.zeros(7)
        self.base = BaseDrive(agent_cfg, DT) if agent_cfg["mobile"] else None
        self.base_cmd = np.zeros(3) if self.base is not None else None

    def step(self, s: dict) -> tuple[np.ndarray, str]:
        """Torque and status answering one sensor message (already decoded)."""
        t0 = time.perf_counter()
        q, dq = s["q"], s["dq"]
        try:
            if self.base is not None:  # the base's known acceleration folded into gravity
                s["gravity"] = s["gravity"] - self.base.linear_acceleration() / GRAVITY
                self.model.set_gravity(GRAVITY * s["gravity"])
            self.model.update(q, dq)
            if self.base is not None:
                self.model.add_base_motion(s["base"][3:6])
            obs = self.obs
            obs["t"], obs["q"], obs["dq"], obs["heading"] = s["t"], q, dq, s["heading"]
            if self.known_share is not None and s["grasp"]:
                self._take_known_share(s["t"])
            obs["wrench"] = self.estimator.update(s)
            obs["ddq"] = self.estimator.ddq
            if self.share is not None and s["grasp"] and self.estimator.tare.done:
                self._take_share(s)
            if self.excitation is not None:
                tau = self._excite(s)
            else:
                if not self.started:
                    self.law.start(self.model, obs)
                    if self.base is not None:
                        self.base.start(self.model)
                    self.started = True
                tau = self.law.torque(self.model, obs)
            if self.base is not None:
                self.base_cmd = self.base.update(self.model, *self.law.base_follows())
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
            self.wrench_log.add(s["t"], *self.obs["wrench"])
        self._compute_us[self.ticks & 0xFFFF] = (time.perf_counter() - t0) * 1e6
        self.ticks += 1
        return self.tau, status

    def _excite(self, s: dict) -> np.ndarray:
        """The excitation phase: hold still for `excite_after_s`, then excite and estimate."""
        ex, est, t = self.excitation, self.inertial, s["t"]
        if ex.t0 is None:
            ex.start(t + self.cfg["excite_after_s"], s["q"])
        if t >= ex.t0:
            est.update(s)
            if self.ticks % 10 == 0:
                self.inertial_log.add(t, est.mass, *est.com_tcp())
            if self.ticks % 100 == 0 and est.mass > 0:  # feed the running estimate forward
                self.model.set_share(est.mass, est.com_tcp())
        if ex.done(t):
            self._adopt_estimate()
            self.law.start(self.model, self.obs)
            self.started = True
            return self.law.torque(self.model, self.obs)
        return ex.torque(self.model, s["q"], s["dq"], max(t, ex.t0))

    def _take_known_share(self, t: float, ramp: float = 0.3) -> None:
        """Ramp the model's share to the known value over `ramp` s from the grasp closing."""
        if self.known_t0 is None:
            self.known_t0 = t if self.ticks else -math.inf
        if self.ticks % 10 == 0 and self.model.share_mass < self.known_share:
            self._believe_share(self.known_share * min(1.0, (t - self.known_t0) / ramp),
                                self.cfg["share_com"])

    def _take_share(self, s: dict) -> None:
        """Integrate this agent's share (force and moment it supplies) and feed it forward."""
        est = self.share
        est.update(self.obs["wrench"], s["gravity"])
        if self.ticks % 10 == 0:
            com = est.com_tcp(self.model.base_R_tcp)
            self._believe_share(est.mass, com)
            self.inertial_log.add(s["t"], est.mass, *com)

    def _believe_share(self, mass: float, tcp_com) -> None:
        """A new belief about this robot's share, for the model (eq. 1), the wrench estimate
        and the law's eq. 9 bound."""
        self.model.set_share(mass, tcp_com)
        self.estimator.set_share()
        self.law.set_share_mass(mass)

    def _adopt_estimate(self) -> None:
        est = self.inertial
        self._believe_share(max(0.0, est.mass) * (1.0 + self.cfg["mass_bias"]), est.com_tcp())
        self.estimator.set_bias(est.sensor_bias)
        print(f"agent {self.id}: estimated load {est.mass:.3f} kg at {np.round(est.com_tcp(), 4)} m "
              f"(TCP frame)", file=sys.stderr, flush=True)
        self.excitation = None

    def logs(self) -> dict[str, np.ndarray]:
        return {"wrench": self.wrench_log.read(), "inertial": self.inertial_log.read()}

    def stats(self) -> dict:
        c = self._compute_us[1:min(self.ticks, 1 << 16)] if self.ticks > 1 else np.zeros(1)
        out = {"id": self.id, "ticks": self.ticks, "faults": self.faults,
               "rate_clamps": self.limiter.rate_clamps, "limit_clamps": self.limiter.limit_clamps,
               "compute_p50_us": float(np.percentile(c, 50)),
               "compute_p99_us": float(np.percentile(c, 99)),
               "switches": [s.as_dict() for s in self.law.switches]}
        if self.inertial is not None:
            out["estimate"] = {"mass": self.inertial.mass, "com_tcp": self.inertial.com_tcp().tolist()}
        if self.share is not None:
            out["estimate"] = {"mass": self.share.mass,
                               "com_tcp": self.share.com_tcp(self.model.base_R_tcp).tolist()}
        return out
