"""What an agent believes about its share of the load, one strategy per estimation mode.

Every strategy starts the agent's model with a belief (`initial_mass`, `initial_com`) and may
revise it during the run through `believe(mass, com)`, which the agent routes to its model
(eq. 1), its wrench estimate and its law's eq. 9 bound:

- `ConfiguredShare` (`agent.estimation = "none"`): the configured share, never revised.
- `KnownShare` (`agent.share = "known"`): the true share, ramped in when the grasp closes.
- `ExcitedEstimate` (`agent.estimation = "excite"`, §5.1): the agent knows nothing at first; it
  drives the excitation trajectory, estimates mass and CoM with the two-stage RLS, then adopts
  the estimate and the sensor bias it found, and the law takes over.
- `TeamShareEstimate` (`agent.estimation = "share"`): a team member takes over its own share
  from its own wrist after its grasp closes (agents/share_estimator.py).

A strategy's `before_wrench` runs before the tick's wrench estimate and `after_wrench` after it;
both return a `BeliefSample` (for the agent's logs) when they revised the belief this tick.

A helper may leave and join (issue 15): when the agent's own grasp opens, it holds nothing, so
its model carries no share (`let_go`, the agent believes 0 kg); when the grasp closes again, each
strategy takes its share up again as it did the first time (`take_hold`). Nobody tells the agent
why; its grasp is its own reading.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from agents.excitation import Excitation
from agents.guiding_wrench import WrenchEstimator
from agents.inertial_estimator import InertialEstimator
from agents.model import RobotModel
from agents.share_estimator import ShareEstimator
from swarm import arms
from swarm.config_agent import LoadBelief, ShareEstimatorConfig
from swarm.messages import SensorReading

Believe = Callable[[float, np.ndarray], None]


class BeliefSample(NamedTuple):
    """A revised belief: time (s), mass (kg) and CoM relative to the TCP (m, TCP frame)."""

    t: float
    mass: float
    com: np.ndarray


class ConfiguredShare:
    """The share the agent was configured with (mass scaled by `mass_bias`), fixed."""

    drives_arm = False  # True while the strategy's `torque` drives the arm (the excitation)
    adopted: BeliefSample | None = None  # an estimate adopted once, for the agent's log

    def __init__(self, cfg: LoadBelief):
        self.initial_mass = max(0.0, cfg.share_mass) * (1.0 + cfg.mass_bias)
        self.initial_com = np.array(cfg.share_com, dtype=float)
        self.configured = (self.initial_mass, self.initial_com.copy())  # taken up again on a regrasp

    def let_go(self, t: float) -> None:
        """The grasp opened at `t` (s): the agent holds nothing now (it believes 0 kg itself)."""

    def take_hold(self, t: float, believe: Believe) -> None:
        """The grasp closed again at `t` (s): take the share up again (the configured one)."""
        believe(*self.configured)

    def torque(
        self, tick: int, s: SensorReading, gravity: np.ndarray
    ) -> tuple[np.ndarray | None, BeliefSample | None]:
        """The torque while `drives_arm` (None: the law's), and a belief sample."""
        return None, None

    def before_wrench(self, tick: int, s: SensorReading) -> BeliefSample | None:
        return None

    def after_wrench(
        self, tick: int, s: SensorReading, wrench: np.ndarray, gravity: np.ndarray, tared: bool
    ) -> BeliefSample | None:
        return None

    def estimate(self) -> dict[str, Any] | None:
        return None


class KnownShare(ConfiguredShare):
    """The configured (true) share, taken over `ramp_s` from the moment the grasp closes (at
    once if it is closed from the start)."""

    def __init__(self, cfg: LoadBelief, model: RobotModel, believe: Believe, ramp_s: float = 0.3):
        super().__init__(cfg)
        self.known = self.initial_mass
        self.initial_mass = 0.0
        self.model, self.believe, self.ramp_s = model, believe, ramp_s
        self.t0: float | None = None

    def let_go(self, t: float) -> None:
        self.t0 = None  # ramped in again from the next close

    def take_hold(self, t: float, believe: Believe) -> None:
        self.t0 = t

    def before_wrench(self, tick: int, s: SensorReading) -> BeliefSample | None:
        if not s.grasp:
            return None
        if self.t0 is None:
            self.t0 = s.t if tick else -math.inf
        if tick % 10 == 0 and self.model.share_mass < self.known:
            self.believe(self.known * min(1.0, (s.t - self.t0) / self.ramp_s), self.initial_com)
        return None


class ExcitedEstimate(ConfiguredShare):
    """§5.1: hold still for `excite_after_s`, excite for `excite_s` while estimating, adopt."""

    def __init__(
        self, cfg: LoadBelief, model: RobotModel, believe: Believe, estimator: WrenchEstimator, dt: float
    ):
        super().__init__(cfg)
        self.initial_mass, self.initial_com = 0.0, np.zeros(3)
        self.cfg, self.model, self.believe, self.estimator = cfg, model, believe, estimator
        arm = arms.arm(model.arm)
        self.excitation = Excitation(cfg.excite_s, lower=arm.lower, upper=arm.upper)
        self.inertial = InertialEstimator(model, dt)
        self.drives_arm = True
        self.believed: tuple[float, np.ndarray] | None = None  # (kg, TCP-frame CoM) once adopted

    def take_hold(self, t: float, believe: Believe) -> None:
        """Back on the load: the share it estimated the first time (none if it never finished)."""
        if self.believed is not None:
            believe(*self.believed)

    def torque(
        self, tick: int, s: SensorReading, gravity: np.ndarray
    ) -> tuple[np.ndarray | None, BeliefSample | None]:
        """The excitation's torque, and a sample of the running estimate; torque None once the
        excitation is over and the estimate adopted (the law takes over this tick)."""
        ex, est, t = self.excitation, self.inertial, s.t
        if ex.t0 is None:
            ex.start(t + self.cfg.excite_after_s, s.q)
        sample = None
        assert ex.t0 is not None
        if t >= ex.t0:
            est.update(s, gravity)
            if tick % 10 == 0:
                sample = BeliefSample(t, est.mass, est.com_tcp())
            if tick % 100 == 0 and est.mass > 0:  # feed the running estimate forward
                self.model.set_share(est.mass, est.com_tcp())
        if ex.done(t):
            self._adopt(t)
            return None, sample
        return ex.torque(self.model, s.q, s.dq, max(t, ex.t0)), sample

    def _adopt(self, t: float) -> None:
        est = self.inertial
        self.believed = (max(0.0, est.mass) * (1.0 + self.cfg.mass_bias), est.com_tcp())
        self.believe(*self.believed)
        self.estimator.set_bias(est.sensor_bias)
        self.adopted = BeliefSample(t, est.mass, est.com_tcp())
        self.drives_arm = False

    def estimate(self) -> dict[str, Any] | None:
        return {"mass": self.inertial.mass, "com_tcp": self.inertial.com_tcp().tolist()}


class TeamShareEstimate(ConfiguredShare):
    """Integrates the share this agent supplies, once its grasp is closed and its wrist tared."""

    def __init__(self, cfg: LoadBelief, model: RobotModel, believe: Believe, dt: float):
        super().__init__(cfg)
        self.initial_mass, self.initial_com = 0.0, np.zeros(3)
        self.model, self.believe = model, believe
        self.dt = dt
        self.estimator_cfg = ShareEstimatorConfig(relearn_s=cfg.relearn_s)
        self.share = ShareEstimator(dt, self.estimator_cfg)
        self.carried: tuple[float, np.ndarray] = (0.0, np.zeros(3))  # at the last let-go (kg, m TCP)

    def let_go(self, t: float) -> None:
        """Remember the share it supplied (its mass and its CoM in the TCP frame), and start a
        new estimate from nothing."""
        est = self.share
        self.carried = (est.mass, est.com_tcp(self.model.base_R_tcp))
        self.share = ShareEstimator(self.dt, self.estimator_cfg)

    def take_hold(self, t: float, believe: Believe) -> None:
        """Back on the load: take up the share it carried when it let go, at the estimator's rate
        limit, and learn from the wrist from there (`after_wrench`). Without that memory a helper
        that joins a team already holding the load would take up nothing: with every grasp where
        its hand is, nobody's wrist sees a residual, and which robot carries what is not
        determined by the load (docs/share-adaptation.md, "When one joins")."""
        mass, com = self.carried
        if mass > 0:
            self.share.resume(mass, mass * self.model.base_R_tcp.dot(com))

    def after_wrench(
        self, tick: int, s: SensorReading, wrench: np.ndarray, gravity: np.ndarray, tared: bool
    ) -> BeliefSample | None:
        if not (s.grasp and tared):
            return None
        est = self.share
        est.update(wrench, gravity, float(self.model.world_v_tcp[:3].dot(gravity)))
        if tick % 10 == 0:
            com = est.com_tcp(self.model.base_R_tcp)
            self.believe(est.mass, com)
            return BeliefSample(s.t, est.mass, com)
        return None

    def estimate(self) -> dict[str, Any] | None:
        return {"mass": self.share.mass, "com_tcp": self.share.com_tcp(self.model.base_R_tcp).tolist()}


def initial_belief(cfg: LoadBelief) -> tuple[float, np.ndarray]:
    """The share (kg) and CoM (m, TCP frame) the agent's model starts with."""
    if cfg.estimation in ("excite", "share"):
        return 0.0, np.zeros(3)
    mass = max(0.0, cfg.share_mass) * (1.0 + cfg.mass_bias)
    return (0.0 if cfg.share == "known" else mass), np.array(cfg.share_com, dtype=float)


def make_belief(
    cfg: LoadBelief, model: RobotModel, believe: Believe, estimator: WrenchEstimator, dt: float
) -> ConfiguredShare:
    """The strategy for `cfg.estimation` and `cfg.share`."""
    if cfg.estimation == "excite":
        return ExcitedEstimate(cfg, model, believe, estimator, dt)
    if cfg.estimation == "share":
        return TeamShareEstimate(cfg, model, believe, dt)
    if cfg.share == "known":
        return KnownShare(cfg, model, believe)
    return ConfiguredShare(cfg)
