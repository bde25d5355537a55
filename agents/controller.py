"""The decoupled force-following / null-space controller (paper eqs. 2–6, docs/control-law.md).

Task dimensions (selected by d, rows of S) follow the guiding wrench; the others are held at the
null origin by an impedance in the null space of J_t = S J. d is given in the shared heading frame
and S has its axes in the base frame (agents/selection.py), so with a heading that is not a
quarter turn S has rotated rows and P_t = SᵀS, P_n = I − SᵀS are the task and null projectors.
With J the TCP Jacobian in the base frame, Z a smooth basis of null(J_t) and Z# = (ZᵀMZ)⁻¹ZᵀM
its dynamically consistent inverse,

    τ = J_tᵀ F_x + Z#ᵀ F_ν + τ_self + C q̇ + g                                   (eqs. 5, 6)
    F_x = S (α ŵ − D_x ẋ + γ K_e x̃) − Λ_x S J̇ q̇ − f_leak                          (eq. 2)
    F_ν = Zᵀ Jᵀ P_n (K_η η̃ − D_η v) − Λ_ν Ż# q̇                                  (eqs. 3, 4)

- ẋ in the task law is the TCP's velocity relative to the world (the arm's own motion plus its
  base's, from odometry): on a mobile base the damping that sets the speed for a given force
  must not vanish as the base catches up. The null law holds the pose relative to the base.

- ŵ is the estimated external wrench at the TCP (base frame), less a small deadband (0.3 N,
  0.03 N·m; a soft threshold, continuous) so that residuals of the sensor and load model are not
  followed as a slow drift; α = 1 assists the leader 1:1.
- f_leak = Λ_x J_t M⁻¹ Jᵀ P_n ŵ cancels what a wrench in the null dimensions would do to
  the task coordinates through the inertial coupling (docs/leak.md): with it, a pure
  null-dimension wrench gives no task acceleration.
- x̃ (eq. 9): over a sliding window Δt, the task motion predicted from the lower-bound guiding
  wrench W_min (the sensed wrench less what a load of m_max could explain, |Δm a|) minus the
  motion that happened. γK_e x̃ is a small spring toward that predicted pose: it corrects motion
  that no sensed guiding wrench explains (model error, residual leak). A choice, since the
  paper's signs are inconsistent (docs/control-law.md, eq. 9).
- η̃ is the pose error of the TCP from the null origin, projected onto the non-task dimensions;
  orientation errors come from the SO(3) logarithm. Only the self-motion is damped (D_ν) and
  held toward the start posture (τ_self), never the whole ν (docs/gains.md, self-motion).
- `null_stiffness = "joint"` (the paper preset) uses eq. 3 with a joint stiffness K_v instead.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np
import pinocchio as pin

from agents.baselines import AmplifyController, FreeController, HoldController, SelfMotion
from agents.context_blend import ContextBlend
from agents.context_switch import ContextSwitch, Switch
from agents.law_kernel import decoupled_law
from agents.model import RobotModel
from agents.nullspace import NullBasis
from agents.selection import follows_yaw, heading_R_base, horizontal_projector, selection
from swarm.config import AgentConfig, DecoupledGains, SwitchConfig

_ZERO6 = np.zeros(6)


class Observation(NamedTuple):
    """What a law reads each tick, besides the model."""

    t: float  # s
    q: np.ndarray  # (7,) rad
    dq: np.ndarray  # (7,) rad/s
    ddq: np.ndarray  # (7,) rad/s², from the wrench estimator's filtered q̇
    wrench: np.ndarray  # (6,) estimated external wrench at the TCP, base frame [N, N·m]
    heading: float  # rad: the base's yaw in the shared frame


class ControlLaw(Protocol):
    switches: list[Switch]

    def start(self, model: RobotModel, obs: Observation) -> None:
        """Called once, with the model updated at the first reading."""

    def torque(self, model: RobotModel, obs: Observation) -> np.ndarray:
        """Joint torque for this tick, compensation included."""

    def base_follows(self) -> tuple[np.ndarray, bool]:
        """The horizontal directions (2×2 projector, base frame) and whether yaw a mobile base
        follows."""

    def set_share_mass(self, m: float) -> None:
        """A new belief about the load share (kg)."""


class DecoupledController:
    def __init__(self, gains: DecoupledGains, switch: SwitchConfig, share_mass: float, dt: float):
        """Args:
        gains: the law's gains (the preset already applied).
        switch: the contexts and the switch's thresholds.
        share_mass: the believed load share (kg), for eq. 9's bound.
        dt: the control period (s).
        """
        g = gains
        self.dt, self.alpha, self.gamma = (
            float(dt),
            float(g.alpha),
            float(g.gamma),
        )  # floats: the kernel's types
        self.Dx = np.array([g.dx_pos] * 3 + [g.dx_rot] * 3)
        self.Ke = np.array([g.ke_pos] * 3 + [g.ke_rot] * 3)
        self.Kn = np.array([g.kn_pos] * 3 + [g.kn_rot] * 3)
        self.Dn = np.array([g.dn_pos] * 3 + [g.dn_rot] * 3)
        self.joint_null = g.null_stiffness == "joint"
        self.Kv = np.broadcast_to(np.asarray(g.kv, dtype=float), (7,)).copy()
        self.bv, self.d_self = float(g.bv), float(g.d_self)
        self.m_max = g.m_max
        dm = max(0.0, g.m_max - share_mass)  # the worst extra load, m_max − m_est
        self.dm_lin = np.array([dm] * 3 + [0.0] * 3)
        self.deadband = np.array([g.deadband_force] * 3 + [g.deadband_torque] * 3)
        self.neg_deadband = -self.deadband
        self.follow_gain = (1 + self.alpha) / self.Dx  # steady speed per unit guiding wrench
        self.gamma_Ke = self.gamma * self.Ke
        self.self_motion = SelfMotion(g.k_posture, g.d_self)
        self.switch = ContextSwitch(switch, dt)
        self.switches = self.switch.log
        self.blend = ContextBlend(switch.switch_blend_s, dt)
        self.ke_every = 10  # the model-error term runs at 100 Hz
        self.window = np.zeros((max(1, round(g.ke_window_s / (dt * self.ke_every))), 6))
        self.heading = 0.0  # the base's yaw in the shared frame (compass)
        self._watch(0.0)

    def base_follows(self) -> tuple[np.ndarray, bool]:
        """What a mobile base follows: the horizontal task directions, and yaw if it is one."""
        return self._base_follows

    def set_share_mass(self, m: float) -> None:
        """A new belief about the load share (from the inertial estimate), for eq. 9's bound."""
        self.dm_lin[:3] = max(0.0, self.m_max - m)

    # --- context ------------------------------------------------------------------------------
    def start(self, model: RobotModel, obs: Observation) -> None:
        self.heading = obs.heading
        self._watch(self.heading)
        self.self_motion.start(model, obs.q)
        self._set_context(model, obs.q)

    def _watch(self, heading: float) -> None:
        """The rotation into heading axes in which the switch watches the wrench."""
        self.heading_R, self._watched_heading = heading_R_base(heading), heading

    def _set_context(self, model: RobotModel, q: np.ndarray) -> None:
        """Turn d into S at the current heading, re-choose a well-conditioned Z, and put the null
        origin here."""
        self.S = selection(self.switch.d, self.heading)
        self.P_task = self.S.T.dot(self.S)
        self.P_null = np.eye(6) - self.P_task
        self.task_dt = self.P_task * (self.dt * self.ke_every)
        self._base_follows = (horizontal_projector(self.S), follows_yaw(self.S))
        Jt = self.S.dot(model.base_J_tcp)
        self.basis = NullBasis.for_task(Jt)
        self.p0, self.R0 = model.base_p_tcp.copy(), model.base_R_tcp.copy()
        self.q0 = np.array(q, dtype=float)
        self.basis.update(Jt, model.M)
        self.Zpinv_prev = self.basis.Zpinv
        self.window[:] = 0.0
        self.window_sum = np.zeros(6)
        self.gamma_Ke_x = np.zeros(6)
        self.k = 0

    # --- the law --------------------------------------------------------------------------------
    def torque(self, model: RobotModel, obs: Observation) -> np.ndarray:
        t, q, dq, w = obs.t, obs.q, obs.dq, obs.wrench
        J, v = model.base_J_tcp, model.world_v_tcp
        self.heading = obs.heading
        if abs(self.heading - self._watched_heading) > 0.01:  # the base has turned
            self._watch(self.heading)
        blend = self.blend
        if blend.t0 is None:  # not switching: watch for a switch
            if self.switch.update(t, self.heading_R.dot(w), self.dt) is not None:
                blend.begin(t)
        if blend.weight < 1.0 or blend.t0 is not None:  # in a transition
            if blend.advance(t):  # new null origin at the current pose; the new law fades in
                self._set_context(model, q)
        weight = blend.weight  # ~50 ms of compensation (and damping) only around a switch (§5.1)
        if weight == 1.0:
            full: np.ndarray = model.nle + self._law(model, q, dq, v, w, obs.ddq)
            return full
        tau: np.ndarray = model.nle.copy()
        if weight > 0.0:
            tau += weight * self._law(model, q, dq, v, w, obs.ddq)
        if weight < 1.0:
            tau -= (1.0 - weight) * (self.Dx * v).dot(J)
        return tau

    def _law(
        self, model: RobotModel, q: np.ndarray, dq: np.ndarray, v: np.ndarray, w: np.ndarray, ddq: np.ndarray
    ) -> np.ndarray:
        """J_tᵀF_x + Z#ᵀF_ν + τ_self (eqs. 2–6), in the compiled kernel
        (agents/law_kernel.py::decoupled_law); the model-error term runs here at 100 Hz."""
        if self.k % self.ke_every == 0:
            self._model_error(model, dq, v, w, ddq)
        self.k += 1
        if self.joint_null:
            null_err = _ZERO6
        else:
            null_err = np.concatenate((self.p0 - model.base_p_tcp, pin.log3(self.R0.dot(model.base_R_tcp.T))))
        b = self.basis
        out, Z, Lam, Zpinv = decoupled_law(
            model.base_J_tcp, self.S, model.M_c, model.Minv, model.base_dJdq_tcp,
            w, v, q, dq, self.deadband, self.alpha, self.Dx, self.gamma_Ke_x, self.P_null, b.perm,
            self.Zpinv_prev, self.dt, self.joint_null, self.Kv, self.q0, self.bv, self.d_self, null_err,
            self.Kn, self.Dn, model.base_v_tcp, self.self_motion.torque(model, q, dq),
        )  # fmt: skip
        b.set(Z, Lam, Zpinv)
        self.Zpinv_prev = Zpinv
        result: np.ndarray = out
        return result

    def _model_error(
        self, model: RobotModel, dq: np.ndarray, v: np.ndarray, w: np.ndarray, ddq: np.ndarray
    ) -> None:
        """γ K_e x̃ of eq. 9, at 100 Hz: over the window, the task motion predicted from the lower
        bound W_min of the guiding wrench minus the motion that happened (see module doc)."""
        bound = self.deadband + self.dm_lin * np.abs(model.base_J_tcp.dot(ddq) + model.base_dJdq_tcp)
        w_min = w - np.minimum(np.maximum(w, -bound), bound)
        mismatch = self.task_dt.dot(self.follow_gain * w_min - v)
        slot = (self.k // self.ke_every) % len(self.window)
        self.window_sum += mismatch - self.window[slot]
        self.window[slot] = mismatch
        self.gamma_Ke_x = self.gamma_Ke * self.window_sum

    @property
    def d(self) -> np.ndarray:
        return self.switch.d


def make_law(cfg: AgentConfig, share_mass: float, dt: float) -> ControlLaw:
    """The agent's law, by `cfg.controller`; `share_mass` (kg) is its first belief."""
    gains = cfg.law_gains
    if cfg.controller == "decoupled":
        return DecoupledController(gains, cfg.switch, share_mass, dt)
    if cfg.controller == "hold":
        return HoldController(cfg.baselines, gains.k_posture)
    if cfg.controller == "free":
        return FreeController(cfg.baselines)
    if cfg.controller == "amplify":
        return AmplifyController(gains)
    raise ValueError(f"unknown controller {cfg.controller!r}")
