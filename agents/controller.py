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
  followed as a slow drift; α = 1 assists the leader 1:1. The law follows the estimate at most at
  `slew_force` (1000 N/s) and `slew_torque` (50 N·m/s): a leader's push, which ramps over a tenth
  of a second or more, passes unchanged, but the spike of a bump (the load hitting something, a
  hundred newtons within milliseconds) becomes a ramp instead of a torque step beyond the Panda's
  1 N·m per tick (docs/control-law.md, "Bumps"). The context switch watches the estimate itself.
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

import numpy as np
import pinocchio as pin

from agents import law_kernel as lk
from agents.baselines import AmplifyController, FreeController, HoldController, SelfMotion
from agents.context_blend import ContextBlend
from agents.context_switch import ContextSwitch
from agents.damping_bound import LOAD_GYRATION_RADIUS, DampingScale, InertiaSnapshot, damping_scale
from agents.filters import SlewLimit
from agents.law_interface import ControlLaw, Observation
from agents.law_kernel import decoupled_law
from agents.model import RobotModel
from agents.nullspace import NullBasis
from agents.selection import follows_yaw, heading_R_base, horizontal_projector, selection
from swarm.config_agent import AgentConfig, DecoupledGains, SwitchConfig

_ZERO3 = np.zeros(3)


class DecoupledController:
    def __init__(
        self,
        gains: DecoupledGains,
        switch: SwitchConfig,
        share_mass: float,
        dt: float,
        joints: int = 7,
        latency_ticks: int = 0,
    ):
        """Args:
        gains: the law's gains (the preset already applied).
        switch: the contexts and the switch's thresholds.
        share_mass: the believed load share (kg), for eq. 9's bound.
        dt: the control period (s).
        joints: the arm's joint count n (6: no self-motion; the joint stiffness K_v takes the
            first n of `gains.kv`).
        latency_ticks: ticks between the reading a command answers and the tick it acts in
            (0 or 1), for the damping the arm admits (agents/damping_bound.py).
        """
        g = gains
        self.dt, self.alpha, self.gamma = float(dt), float(g.alpha), float(g.gamma)  # the kernel's types
        self.latency_ticks = latency_ticks  # of the robot's loop: what damping it admits
        # the kernel's constants: rows of gains6 and gains7, entries of scalars (law_kernel's names)
        self.gains6 = np.zeros((7, 6))
        self.gains7 = np.zeros((3, joints))
        self.scalars = np.zeros(8)
        self.Dx = self.gains6[lk.DX]
        self.Dx[:] = [g.dx_pos] * 3 + [g.dx_rot] * 3
        self.Ke = np.array([g.ke_pos] * 3 + [g.ke_rot] * 3)
        self.Kn, self.Dn = self.gains6[lk.KN], self.gains6[lk.DN]
        self.Kn[:] = [g.kn_pos] * 3 + [g.kn_rot] * 3
        self.Dn[:] = [g.dn_pos] * 3 + [g.dn_rot] * 3
        # the damping as configured; what the law applies may be less while the hand is empty
        # (`start`, `set_grasp`, agents/damping_bound.py)
        self._Dx, self._Dn = self.Dx.copy(), self.Dn.copy()
        self.bound = DampingScale(1.0, 1.0, 0.0, 0.0)  # what the arm admits (`_bound_damping`)
        self.hold_bound = DampingScale(1.0, 1.0, 0.0, 0.0)  # holding, under latency
        self.share_mass = float(share_mass)
        self._bound_at: tuple[InertiaSnapshot, list[np.ndarray]] | None = None  # the start's arm
        self._bound_mass = -1.0  # the share mass `hold_bound` is for
        self.holding = True
        self.joint_null = g.null_stiffness == "joint"
        self.Kv = self.gains7[lk.KV]
        self.Kv[:] = np.asarray(g.kv, dtype=float)[:joints]
        self.bv, self.d_self = float(g.bv), float(g.d_self)
        self.m_max = g.m_max
        self.dm_lin = self.gains6[lk.DM_LIN]
        self.dm_lin[:3] = max(0.0, g.m_max - share_mass)  # the worst extra load, m_max − m_est
        self.deadband = self.gains6[lk.DEADBAND]
        self.deadband[:] = [g.deadband_force] * 3 + [g.deadband_torque] * 3
        self.follow_gain = self.gains6[lk.FOLLOW]
        self.follow_gain[:] = (1 + self.alpha) / self.Dx  # steady speed per unit guiding wrench
        self.gamma_Ke = self.gains6[lk.GAMMA_KE]
        self.gamma_Ke[:] = self.gamma * self.Ke
        self.self_motion = SelfMotion(g.k_posture, g.d_self)
        sc = self.scalars
        sc[lk.ALPHA], sc[lk.DT], sc[lk.BV], sc[lk.D_SELF] = self.alpha, self.dt, self.bv, self.d_self
        sc[lk.K_POSTURE], sc[lk.D_POSTURE] = self.self_motion.k, self.self_motion.d
        sc[lk.DAMP_BELOW], sc[lk.DAMP_MAX] = g.singular_below, g.singular_damping
        self.q0 = self.gains7[lk.Q0]  # the null origin's configuration
        self._zero7 = np.zeros(joints)
        self.switch = ContextSwitch(switch, dt)
        self.switches = self.switch.log
        self.guide = SlewLimit(np.array([g.slew_force] * 3 + [g.slew_torque] * 3), dt)
        self.blend = ContextBlend(switch.switch_blend_s, dt)
        self.ke_every = 10  # the model-error term runs at 100 Hz
        self.window = np.zeros((max(1, round(g.ke_window_s / (dt * self.ke_every))), 6))
        self.heading = 0.0  # the base's yaw in the shared frame (compass)
        self._watch(0.0)

    def base_follows(self) -> tuple[np.ndarray, bool]:
        """What a mobile base follows: the horizontal task directions, and yaw if it is one."""
        return self._base_follows

    def set_share_mass(self, m: float) -> None:
        """A new belief about the load share (from the inertial estimate), for eq. 9's bound
        and, under latency, the holding damping's."""
        self.dm_lin[:3] = max(0.0, self.m_max - m)
        self.share_mass = float(m)
        if self._bound_at is not None and abs(m - self._bound_mass) > 0.1 * self._bound_mass:
            self._bound_holding()
            self._apply_damping()

    # --- context ------------------------------------------------------------------------------
    def start(self, model: RobotModel, obs: Observation) -> None:
        self.heading = obs.heading
        self._bound_damping(model)
        self._watch(self.heading)
        self.guide.reset()
        self.self_motion.start(model, obs.q)
        self.gains7[lk.POSTURE_Q0] = self.self_motion.q0
        self._set_context(model, obs.q)

    def set_grasp(self, closed: bool) -> None:
        """The hand holds the load (the configured damping: the load's own inertia, which the
        share's point mass does not carry, is part of the arm) or nothing (the damping the arm's
        own inertia admits, `_bound_damping`)."""
        if closed != self.holding:
            self.holding = closed
            self._apply_damping()

    def _bound_damping(self, model: RobotModel) -> None:
        """Find how far D_x and D_η must come down for what the arm's own inertia admits at the
        control period, over every context it may take (agents/damping_bound.py; nothing for a
        Panda), and apply it while the hand is empty."""
        sel = [selection(d, self.heading) for d in self.switch.contexts]
        self.bound = damping_scale(model, self._Dx, self._Dn, sel, self.dt, self.latency_ticks)
        if self.latency_ticks:
            self._bound_at = (InertiaSnapshot.of(model), sel)
            self._bound_holding()
        else:  # without latency the load's inertia admits all of it (agents/damping_bound.py)
            self.hold_bound = self.bound._replace(pos=1.0, rot=1.0)
        self._apply_damping()

    def _bound_holding(self) -> None:
        """Under latency, the damping the arm admits holding its share, taken as a body of
        radius of gyration `LOAD_GYRATION_RADIUS` (agents/damping_bound.py), at the start's
        configuration; again whenever the believed share changes by more than 10 %."""
        assert self._bound_at is not None
        arm, sel = self._bound_at
        inertia = self.share_mass * LOAD_GYRATION_RADIUS**2
        self.hold_bound = damping_scale(arm, self._Dx, self._Dn, sel, self.dt, 1, inertia)
        self._bound_mass = self.share_mass

    @property
    def damping(self) -> DampingScale:
        """The damping applied now: what the arm admits empty-handed, or holding its share
        (all of it without latency; agents/damping_bound.py)."""
        return self.hold_bound if self.holding else self.bound

    def _apply_damping(self) -> None:
        scale = self.damping
        factor = np.array([scale.pos] * 3 + [scale.rot] * 3)
        self.Dx[:] = self._Dx * factor
        self.Dn[:] = self._Dn * factor
        self.follow_gain[:] = (1 + self.alpha) / self.Dx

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
        self.q0[:] = q
        self.basis.update(Jt, model.M)
        self.Zpinv_prev = self.basis.Zpinv.copy()  # the kernel writes each tick's into basis.Zpinv
        self.window[:] = 0.0
        self.model_error = np.zeros((2, 6))  # eq. 9's window sum and γ K_e x̃
        self.k = 0

    # --- the law --------------------------------------------------------------------------------
    def torque(self, model: RobotModel, obs: Observation) -> np.ndarray:
        t, q, dq, w = obs.t, obs.q, obs.dq, obs.wrench
        self.heading = obs.heading
        if abs(self.heading - self._watched_heading) > 0.01:  # the base has turned
            self._watch(self.heading)
        blend = self.blend
        if blend.t0 is None:  # not switching: watch for a switch
            if self.switch.update(t, w, self.dt, self.heading_R) is not None:
                blend.begin(t)
        if blend.weight < 1.0 or blend.t0 is not None:  # in a transition
            if blend.advance(t):  # new null origin at the current pose; the new law fades in
                self._set_context(model, q)
        w = self.guide(w)  # what the law follows: the estimate, slew-limited (a bump is not followed)
        weight = blend.weight  # ~50 ms of compensation (and damping) only around a switch (§5.1)
        if weight == 1.0:
            return self._law(model, q, dq, w, obs.ddq, model.nle)
        tau: np.ndarray = model.nle.copy()
        if weight > 0.0:
            tau += weight * self._law(model, q, dq, w, obs.ddq, self._zero7)
        if weight < 1.0:
            tau -= (1.0 - weight) * (self.Dx * model.world_v_tcp).dot(model.base_J_tcp)
        return tau

    def _law(
        self,
        model: RobotModel,
        q: np.ndarray,
        dq: np.ndarray,
        w: np.ndarray,
        ddq: np.ndarray,
        nle: np.ndarray,
    ) -> np.ndarray:
        """J_tᵀF_x + Z#ᵀF_ν + τ_self (eqs. 2–6) plus `nle`, and at 100 Hz eq. 9's model-error
        term, in one call of the compiled kernel (agents/law_kernel.py::decoupled_law). The
        orientation error's SO(3) log is Pinocchio's."""
        k = self.k
        slot = (k // self.ke_every) % len(self.window) if k % self.ke_every == 0 else -1
        self.k = k + 1
        R = model.base_R_tcp
        rot_err = _ZERO3 if self.joint_null else pin.log3(self.R0.dot(R.T))
        b = self.basis
        Zpinv_prev, b.Zpinv = b.Zpinv, self.Zpinv_prev  # the kernel writes this tick's Z# there
        tau = np.empty(len(q))
        decoupled_law(
            model.base_J_tcp, model.M_c, model.base_dJ_tcp, nle, w, model.base_twist, q, dq, ddq,
            model.base_p_tcp, self.p0, rot_err, self.S, self.P_null, self.task_dt, b.perm,
            self.self_motion.perm, Zpinv_prev, self.gains6, self.gains7, self.scalars, self.joint_null,
            self.window, self.model_error, slot, tau, b.Z, b.Lambda, b.Zpinv,
        )  # fmt: skip
        self.Zpinv_prev = Zpinv_prev
        return tau

    @property
    def d(self) -> np.ndarray:
        return self.switch.d

    def follow(self, t: float, dimension: str) -> bool:
        """A leader's own switch to a context that follows `dimension` (it signalled the team
        to); the same transition as a switch the rule triggers. True if it switched."""
        if self.blend.t0 is not None or self.switch.follow(t, dimension) is None:
            return False
        self.blend.begin(t)
        return True


def make_law(cfg: AgentConfig, share_mass: float, dt: float, joints: int = 7) -> ControlLaw:
    """The agent's law, by `cfg.controller`; `share_mass` (kg) is its first belief; `joints`
    its arm's joint count."""
    gains = cfg.law_gains
    if cfg.controller == "decoupled":
        return DecoupledController(gains, cfg.switch, share_mass, dt, joints, cfg.latency_ticks)
    if cfg.controller == "hold":
        return HoldController(cfg.baselines, gains.k_posture)
    if cfg.controller == "free":
        return FreeController(cfg.baselines)
    if cfg.controller == "amplify":
        return AmplifyController(gains)
    raise ValueError(f"unknown controller {cfg.controller!r}")
