"""One robot's agent: its own model, its own control law, its own sensors. Nothing else."""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from agents.base_drive import BaseDrive
from agents.controller import DecoupledController, make_law
from agents.course_leader import CourseLeader
from agents.guiding_wrench import make_estimator
from agents.kernel_cache import warm
from agents.law_interface import Observation
from agents.load_belief import BeliefSample, initial_belief, make_belief
from agents.membership import HOLDING, Membership
from agents.model import RobotModel
from swarm import arms
from swarm.config import CONTROL_PERIOD_S
from swarm.config_agent import AgentConfig
from swarm.config_course import CourseConfig
from swarm.messages import SensorReading
from swarm.safety import TorqueLimiter

DT = CONTROL_PERIOD_S  # the control period (s)


_EVERY_WAY = np.eye(2)  # a joining base follows the hand in every horizontal direction
_STAND_STILL = np.zeros(3)  # an away base's velocity setpoint (never written to)


class Action(NamedTuple):
    """What the agent answers one sensor reading with."""

    tau: np.ndarray  # (n,) N·m, limited (its arm's n joints)
    status: str  # "ok" or "fault"
    base: np.ndarray | None  # (3,) base velocity setpoint [vx, vy, ω], own frame; None if fixed
    belief: BeliefSample | None  # the load belief, when it was revised this tick (for logs)
    grip: str | None = None  # its own gripper: "close" while it takes hold again, else None


class Agent:
    """Transport-free core: a reading in, an action out, once per tick.

    The configured share of the load is `agent.share_mass` (kg) at `agent.share_com` (TCP frame);
    how the agent believes and learns it is a strategy per estimation mode (agents/load_belief.py).
    A fault (an exception or a non-finite torque) holds the last torque, as the robot would on
    a lost command, and answers with status "fault".
    """

    def __init__(self, robot_id: int, cfg: AgentConfig, course: CourseConfig | None = None):
        """Args:
        robot_id: this robot's index.
        cfg: the agent's own configuration.
        course: the course this robot leads the team along (only a leader's config holds one).
        """
        self.id, self.cfg = robot_id, cfg
        warm()  # the compiled law: loaded from its cache, or compiled once under a lock
        mass, com = initial_belief(cfg.load)
        self.model = RobotModel(mass, com, arm=cfg.model)  # its own arm, from its own config
        self.arm = arms.arm(cfg.model)
        self.joints = self.arm.n
        wrench_cfg = cfg.wrench
        if cfg.load.estimation == "excite":  # the excitation finds the sensor bias itself
            wrench_cfg = dataclasses.replace(wrench_cfg, tare_s=0.0)
        self.estimator = make_estimator(self.model, wrench_cfg, DT)
        self.law = make_law(cfg, mass, DT, self.joints)
        self.belief = make_belief(cfg.load, self.model, self._believe, self.estimator, DT)
        self.limiter = TorqueLimiter(self.arm.torque_limits, self.arm.spec.rate_nm_per_tick)
        self.base = BaseDrive(cfg.base, DT) if cfg.mobile else None
        self.base_cmd = np.zeros(3) if self.base is not None else None
        self.started = False
        self.faults = 0
        self.last_fault = ""
        self.ticks = 0
        self.wrench: np.ndarray | None = None  # the latest guiding-wrench estimate
        self.tau = np.zeros(self.joints)
        self.grasped: bool | None = None  # its own grasp, as it last read it
        self.membership = Membership(
            cfg=cfg.membership, gains=cfg.baselines, k_posture=cfg.law_gains.k_posture, dt=DT
        )
        self.grip: str | None = None
        self.grasp_changes: list[tuple[float, bool]] = []  # (t, closed) at each change it saw
        self.leader = CourseLeader(course, DT) if course is not None else None
        if self.leader is not None and isinstance(self.law, DecoupledController):
            self.law.switch.by_rule = False  # it knows when it signals: it switches then, itself

    def step(self, s: SensorReading) -> Action:
        """The action answering one (decoded) sensor reading."""
        sample = None
        try:
            tau, sample = self._control(s)
            if not math.isfinite(tau.dot(tau)):  # NaN or inf anywhere
                raise FloatingPointError("non-finite torque")
            status = "ok"
        except Exception as exc:  # a fault holds the last torque
            self.faults += 1
            self.last_fault = f"fault at t={s.t:.3f}: {type(exc).__name__}: {exc}"
            tau, status = self.limiter.last.copy(), "fault"
        self.tau = self.limiter(tau)
        self.ticks += 1
        return Action(self.tau, status, self.base_cmd, sample, self.grip)

    def _control(self, s: SensorReading) -> tuple[np.ndarray, BeliefSample | None]:
        model, tick, base = self.model, self.ticks, self.base
        gravity = s.gravity  # the apparent gravity direction (unit, base frame)
        if base is not None:  # the base's known acceleration folded into gravity
            gravity = base.apparent_gravity(gravity)
            model.set_gravity(gravity)
        model.update(s.q, s.dq)
        if base is not None:
            model.add_base_motion(s.base[3:6])
        belief, estimator = self.belief, self.estimator
        sample = belief.before_wrench(tick, s)
        self.wrench = wrench = estimator.update(s, gravity)
        sample = belief.after_wrench(tick, s, wrench, gravity, estimator.tare.done) or sample
        lead = self._lead(s)
        felt = wrench if lead is None else wrench + lead  # its own push's reaction taken out
        obs = Observation(s.t, s.q, s.dq, estimator.ddq, felt, s.heading)
        # a helper leaving (its grasp opens) or joining again (it closes after it had opened);
        # the first close of a grasp that starts open is the scenario's start, not a join
        if self.started and self.grasped is not None and s.grasp != self.grasped:
            if not s.grasp or self.grasp_changes:
                self._grasp_changed(s.grasp, obs)
                m = model.share_mass  # what it believes now, for its log
                sample = BeliefSample(s.t, m, model.share_com.copy() if m > 0 else np.zeros(3))
        if s.grasp != self.grasped:
            self.law.set_grasp(s.grasp)  # an empty hand is damped only as much as its own inertia admits
        self.grasped = s.grasp
        self.grip = None
        if self.membership.phase != HOLDING:  # away from the load (its grasp opened): its own hand's law
            free = self.membership.step(model, s.q, s.dq, s.t, s.handle)
            self.grip = free.grip
            if free.tare:
                estimator.tare.restart()
            if base is not None:  # it drives in following the hand, everywhere, or stands still
                self.base_cmd = base.update(model, _EVERY_WAY, True) if free.base_follows else _STAND_STILL
            return free.tau, sample
        tau = None
        if belief.drives_arm:
            tau, excited = belief.torque(tick, s, gravity)
            sample = excited or sample
        if tau is None:
            if not self.started:
                self.law.start(model, obs)
                if base is not None:
                    base.start(model)
                self.started = True
            tau = self.law.torque(model, obs)
            if lead is not None:
                tau = tau + model.base_J_tcp.T @ lead  # the push along the course, through its hand
                self._follow_own_signal(s.t)
        if base is not None:
            self.base_cmd = base.update(model, *self.law.base_follows())
        return tau, sample

    def _lead(self, s: SensorReading) -> np.ndarray | None:
        """The course's wrench at the TCP (base axes), for a leader holding the load once its
        course has begun; None for a helper (agents/course_leader.py)."""
        leader, law = self.leader, self.law
        if leader is None or not self.started or s.t < leader.start_s or self.membership.phase != HOLDING:
            return None
        if not isinstance(law, DecoupledController):
            return None
        return leader.update(self.model, s, holds_yaw=bool(law.d[5] == 0), holds_z=bool(law.d[2] == 0))

    def _follow_own_signal(self, t: float) -> None:
        """A leader whose signal has lasted long enough switches its own law (its helpers do by
        their rule; its own rule may see less of its push than they do). Only called once
        `_lead` gave a wrench: a leader with a decoupled law."""
        assert self.leader is not None and isinstance(self.law, DecoupledController)
        dim = self.leader.wants_switch(t)
        if dim is not None:
            self.law.follow(t, dim)

    def _grasp_changed(self, closed: bool, obs: Observation) -> None:
        """Its own grasp opened (it left the team) or closed (it joined): its share goes, or is
        taken up again, and the law starts afresh where the hand is now, so that it holds there
        (a new null origin, a new posture, the base's own start)."""
        self.grasp_changes.append((obs.t, closed))
        if closed:
            self.belief.take_hold(obs.t, self._believe)
            self.membership.took_hold(obs.t)
            self.law.start(self.model, obs)
        else:
            self._believe(0.0, np.zeros(3))
            self.belief.let_go(obs.t)
            self.membership.let_go(self.model, obs.q, obs.t)
            if self.base is not None:  # where the hand sat on the base: the join drives back to it
                self.base.start(self.model)

    def _believe(self, mass: float, tcp_com: np.ndarray) -> None:
        """A new belief about this robot's share, for the model (eq. 1), the wrench estimate
        and the law's eq. 9 bound."""
        self.model.set_share(mass, tcp_com)
        self.estimator.set_share()
        self.law.set_share_mass(mass)
