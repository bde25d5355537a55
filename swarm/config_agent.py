"""The agent's sections of the configuration (swarm/config.py): one frozen dataclass per component
of an agent, `AgentConfig` holding them all (the `[agent]` table), and the values they may take."""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from swarm.config_tables import ConfigError, check_length, non_negative, one_of, positive, require

log = logging.getLogger("swarm.config")  # the configuration's one logger

CONTROLLERS = ("decoupled", "free", "amplify", "hold")
PRESETS = ("default", "paper")
WRENCH_SOURCES = ("ft", "joint")
NULL_STIFFNESS = ("cartesian", "joint")
ESTIMATIONS = ("none", "excite", "share")
SHARES = ("auto", "known", "estimate")
ROBOT_MODELS = ("kinova", "panda", "ur5", "xarm7")  # the arms swarm/arms.py describes


def known_model(key: str, name: str) -> None:
    """A robot model that swarm/arms.py describes (ROBOT_MODELS: its names, which it checks)."""
    require(name in ROBOT_MODELS, f"{key}: unknown robot model {name!r} (known: {', '.join(ROBOT_MODELS)})")


_WARNED_GAMMAS: set[float] = set()


@dataclass(frozen=True)
class DecoupledGains:
    """Gains of the decoupled law (paper eqs. 2–6), in SI units (docs/gains.md)."""

    alpha: float = 1.0  # assist ratio on the guiding wrench (1 = 1:1)
    deadband_force: float = 0.3  # N: soft deadband on the guiding force
    deadband_torque: float = 0.03  # N·m: soft deadband on the guiding torque
    slew_force: float = 1000.0  # N/s: the fastest the law follows a change of the guiding force
    slew_torque: float = 50.0  # N·m/s: and of the guiding torque (a bump's spike becomes a ramp)
    dx_pos: float = 100.0  # N·s/m: task damping D_x, translation
    dx_rot: float = 5.0  # N·m·s/rad: task damping D_x, rotation
    ke_pos: float = 800.0  # N/m: model-error spring K_e, translation (eq. 9)
    ke_rot: float = 2.0  # N·m/rad: model-error spring K_e, rotation
    gamma: float = 2.5  # eq. 9's gain γ (stability needs γ > 2, eq. 13)
    ke_window_s: float = 0.2  # s: eq. 9's prediction window Δt
    m_max: float = 3.0  # kg: the largest load share the robot may carry (eq. 9)
    null_stiffness: str = "cartesian"  # "cartesian" (K_η on the TCP pose) or "joint" (K_v, eq. 3)
    kn_pos: float = 3000.0  # N/m: null stiffness K_η, translation
    kn_rot: float = 60.0  # N·m/rad: null stiffness K_η, rotation
    dn_pos: float = 100.0  # N·s/m: null damping D_η, translation
    dn_rot: float = 8.0  # N·m·s/rad: null damping D_η, rotation
    kv: tuple[float, ...] = (240.0, 120.0, 120.0, 120.0, 120.0, 120.0, 120.0)  # N·m/rad: K_v (7)
    bv: float = 0.2  # B_v of eq. 3 (joint null stiffness only)
    k_posture: float = 10.0  # N·m/rad: posture stiffness on the self-motion
    d_self: float = 4.0  # N·m·s/rad: self-motion damping D_ν
    # near a singularity Λ_x = (J_t M⁻¹ J_tᵀ)⁻¹ is damped: (Λ_x⁻¹ + λ²I)⁻¹, λ² rising from 0 as
    # Λ_x⁻¹'s smallest eigenvalue falls below singular_below, to singular_damping at 0
    # (in every run of every arm measured, the smallest was 0.039 1/kg: docs/arms.md)
    singular_below: float = 0.01  # Λ_x⁻¹'s smallest eigenvalue (1/kg) where damping starts (0: never)
    singular_damping: float = 0.01  # the largest λ² (1/kg): Λ_x stays under 100 kg

    def __post_init__(self) -> None:
        positive("agent", self, "dx_pos", "dx_rot", "ke_window_s", "slew_force", "slew_torque")
        one_of("agent.null_stiffness", self.null_stiffness, NULL_STIFFNESS)
        check_length("agent.kv", self.kv, 7)  # an arm of 6 joints takes the first 6
        non_negative("agent", self, "singular_below", "singular_damping")
        if self.gamma <= 2.0 and self.gamma not in _WARNED_GAMMAS:  # once per process and value
            _WARNED_GAMMAS.add(self.gamma)
            log.warning("gamma = %s <= 2 violates the paper's stability condition (eq. 13)", self.gamma)


# The paper's Fig. 2/4 gains: the fields it gives, as it gives them (not workable in SI units as
# they stand, docs/gains.md). The preset replaces these fields and keeps the agent's others.
PAPER_GAINS = DecoupledGains(
    dx_pos=5.0,
    dx_rot=5.0,
    ke_pos=0.2,
    ke_rot=0.2,
    gamma=2.5,
    null_stiffness="joint",
    kv=(240.0, 120.0, 120.0, 120.0, 120.0, 120.0, 120.0),
    bv=0.2,
    d_self=4.0,
)
PAPER_FIELDS = ("dx_pos", "dx_rot", "ke_pos", "ke_rot", "gamma", "null_stiffness", "kv", "bv", "d_self")


def with_preset(gains: DecoupledGains, preset: str) -> DecoupledGains:
    """`gains` with a named preset's fields put in ("default" changes nothing)."""
    one_of("agent.preset", preset, PRESETS)
    if preset == "paper":
        return dataclasses.replace(gains, **{f: getattr(PAPER_GAINS, f) for f in PAPER_FIELDS})
    return gains


DIMENSIONS = ("x", "y", "z", "roll", "pitch", "yaw")  # a context's six digits, in order


def next_context(contexts: Sequence[Any], index: int, j: int) -> int | None:
    """The paper's switch target (§4.4): the next context after `index`, in order and wrapping,
    in which dimension j is a task dimension (each context six 0/1 values, `parse_context`'s or
    an array of them); None if no other context follows it."""
    n = len(contexts)
    for step in range(1, n):
        target = (index + step) % n
        if contexts[target][j] > 0:
            return target
    return None


def parse_context(text: str) -> tuple[float, ...]:
    """'110001' → (1, 1, 0, 0, 0, 1) over [x, y, z, roll, pitch, yaw]."""
    if not isinstance(text, str) or len(text) != 6 or set(text) - {"0", "1"}:
        raise ConfigError(f"agent.contexts: {text!r} is not six 0/1 digits (x y z roll pitch yaw)")
    return tuple(float(c) for c in text)


@dataclass(frozen=True)
class SwitchConfig:
    """Force-signalled context switching (paper §4.4, §5.1)."""

    contexts: tuple[str, ...] = ("110001",)  # d_0, d_1, …: six 0/1 digits (x y z roll pitch yaw)
    t_th: float = 1.5  # s: how long a wrench must be held to switch
    w_th_force: float = 5.0  # N: force threshold along a non-task dimension
    w_th_torque: float = 0.5  # N·m: torque threshold
    refractory_s: float = 1.5  # s: no new switch this soon after one
    switch_blend_s: float = 0.05  # s: the transition with compensation only (~50 ms, §5.1)
    switch_filter_hz: float = 1.5  # Hz: low-pass on the watched wrench (0: none)

    def __post_init__(self) -> None:
        require(len(self.contexts) > 0, "agent.contexts: give at least one context, e.g. 110001")
        for c in self.contexts:
            parse_context(c)
        positive("agent", self, "t_th", "switch_blend_s")

    @property
    def context_vectors(self) -> tuple[tuple[float, ...], ...]:
        return tuple(parse_context(c) for c in self.contexts)


@dataclass(frozen=True)
class WrenchEstimatorConfig:
    """The guiding-wrench estimate (agents/guiding_wrench.py)."""

    wrench_source: str = "ft"  # "ft" (wrist sensor) or "joint" (momentum observer)
    wrench_filter_hz: float = 16.0  # Hz: low-pass cutoff on the readings
    observer_gain: float = 50.0  # 1/s: the momentum observer's gain K_o
    tare_s: float = 0.2  # s: taring at the start (0: none)

    def __post_init__(self) -> None:
        one_of("agent.wrench_source", self.wrench_source, WRENCH_SOURCES)
        positive("agent", self, "wrench_filter_hz")
        require(self.tare_s >= 0, f"agent.tare_s must not be negative, got {self.tare_s}")


@dataclass(frozen=True)
class ShareEstimatorConfig:
    """A team member's estimate of its own share (agents/share_estimator.py). Not in the
    `[agent]` table: these are the estimator's design constants."""

    gain: float = 3.0  # 1/s: take-over integrator gain
    rate_kg_s: float = 2.0  # kg/s: rate limit on the mass estimate
    rate_kgm_s: float = 0.5  # kg·m/s: rate limit on the moment estimate
    refine_gain: float = 0.05  # 1/s: integrator gain once settled
    settled_kg: float = 0.05  # kg: residual below which the take-over counts as settled
    settle_s: float = 0.5  # s: how long it must stay there
    refine_band_kg: float = 0.15  # kg: a larger force residual is a leader's signal
    refine_band_kgm: float = 0.02  # kg·m: a larger moment residual is a leader's signal
    smooth_s: float = 0.1  # s: low-pass time constant of the residual
    min_take_kg: float = 0.2  # kg: taken over before settling may count
    relearn_s: float = 1.5  # s: a force residual beyond the band this long, the load still, is load
    still_mps: float = 0.01  # m/s: the hand's speed along gravity under which the load is still
    relearned_kg: float = 0.02  # kg: a lost helper's weight is taken over down to this residual

    def __post_init__(self) -> None:
        positive("share estimator", self, "gain", "rate_kg_s", "rate_kgm_s", "settle_s", "smooth_s")


@dataclass(frozen=True)
class BaseDriveConfig:
    """A mobile base driven from the arm's task motion (paper §5.2)."""

    base_gain: float = 1.5  # 1/s: base velocity per metre of TCP offset
    base_yaw_gain: float = 1.0  # 1/s: yaw rate per radian of TCP yaw offset
    base_accel: float = 1.0  # m/s²: setpoint acceleration limit
    base_yaw_accel: float = 1.0  # rad/s²

    def __post_init__(self) -> None:
        positive("agent", self, "base_accel", "base_yaw_accel")


@dataclass(frozen=True)
class BaselineGains:
    """The laws the decoupled controller is compared with (agents/baselines.py)."""

    free_damping: float = 0.5  # N·m·s/rad: joint damping of the free-floating arm
    k_pos: float = 2000.0  # N/m: hold law stiffness, translation
    k_rot: float = 100.0  # N·m/rad: hold law stiffness, rotation
    d_pos: float = 150.0  # N·s/m: hold law damping
    d_rot: float = 6.0  # N·m·s/rad
    d_posture: float = 1.0  # N·m·s/rad: hold law self-motion damping


@dataclass(frozen=True)
class LoadBelief:
    """What the agent believes of its load share, and how it learns it."""

    share_mass: float = -1.0  # kg: the configured share (< 0: the launcher's mass/N)
    share_com: tuple[float, ...] = (0.0, 0.0, 0.0)  # m: the share's CoM, TCP frame
    mass_bias: float = 0.0  # relative error put on the believed mass (e.g. −0.2)
    # "none" (the configured share), "excite" (§5.1, one robot) or "share" (a team member
    # takes over its own share after its grasp closes)
    estimation: str = "none"
    excite_s: float = 5.0  # s: length of the excitation trajectory
    excite_after_s: float = 0.3  # s: hold still this long before it
    # "auto": as `estimation` says; "known": the true share, taken when the grasp closes;
    # "estimate": the agent's own estimate (estimation = "share")
    share: str = "auto"
    # very long (1e9): shares stay frozen after the take-over, the estimator's old rule
    relearn_s: float = ShareEstimatorConfig.relearn_s  # s: a residual this long, the load still, is load

    def __post_init__(self) -> None:
        one_of("agent.estimation", self.estimation, ESTIMATIONS)
        one_of("agent.share", self.share, SHARES)
        check_length("agent.share_com", self.share_com, 3)
        require(self.relearn_s > 0, f"agent.relearn_s must be positive, got {self.relearn_s}")


@dataclass(frozen=True)
class MembershipConfig:
    """How a helper leaves and joins (agents/membership.py): in the `[agent]` table."""

    retreat_m: float = 0.05  # m: how far a released hand backs off, along its approach axis
    reach_speed: float = 0.1  # m/s: the free hand's setpoint speed, backing off or approaching
    reach_turn: float = 0.5  # rad/s: and its turn rate
    standoff_m: float = 0.02  # m: where it stops short of its handle to tare its wrist
    at_m: float = 0.003  # m: close enough to a setpoint to go on
    at_rad: float = 0.03  # rad: and turned close enough
    rejoin_tare_s: float = 0.3  # s: the wrist's tare before the gripper closes again
    close_timeout_s: float = 2.0  # s: a close that does not take hold is given up, and retried

    def __post_init__(self) -> None:
        positive("agent", self, "retreat_m", "reach_speed", "reach_turn", "standoff_m", "at_m", "at_rad")
        positive("agent", self, "rejoin_tare_s", "close_timeout_s")


@dataclass(frozen=True)
class AgentConfig:
    """One agent's whole configuration: the `[agent]` table."""

    controller: str = "decoupled"  # the law: decoupled, free, amplify or hold
    model: str = "panda"  # its own arm (swarm/arms.py), set by the launcher from robot.model or robots.models
    preset: str = "default"  # "paper": the paper's gains (docs/gains.md)
    mobile: bool = False  # on a mobile base (set by the launcher from robot.mobile)
    sensor_timeout_s: float = 2.0  # s: no sensor message this long after the first, and the agent exits
    start_timeout_s: float = 60.0  # s: the longest wait for the first sensor message
    # sensor messages the agent keeps unread, oldest first: 2 lets a lockstep server one tick
    # ahead (server.latency_ticks = 1) never replace a tick not yet answered; 1 (the launcher's
    # choice in real time) always answers the newest
    sensor_queue: int = 2
    # ticks between the reading a command answers and the tick it acts in: the launcher copies
    # server.latency_ticks here (1 by default); the law's damping bound depends on it
    # (agents/damping_bound.py). 0 here, so a config written before it existed means what it did
    latency_ticks: int = 0
    # 1–99: the agent process asks for SCHED_FIFO at this priority (swarm/scheduling.py), below
    # the server's `server.rt_priority`; 0: the normal scheduler (the default)
    rt_priority: int = 0
    gains: DecoupledGains = DecoupledGains()
    switch: SwitchConfig = SwitchConfig()
    wrench: WrenchEstimatorConfig = WrenchEstimatorConfig()
    base: BaseDriveConfig = BaseDriveConfig()
    baselines: BaselineGains = BaselineGains()
    load: LoadBelief = LoadBelief()
    membership: MembershipConfig = MembershipConfig()

    def __post_init__(self) -> None:
        one_of("agent.controller", self.controller, CONTROLLERS)
        known_model("agent.model", self.model)
        one_of("agent.preset", self.preset, PRESETS)
        positive("agent", self, "sensor_timeout_s", "start_timeout_s")
        require(self.latency_ticks in (0, 1), f"agent.latency_ticks must be 0 or 1, got {self.latency_ticks}")
        require(1 <= self.sensor_queue <= 8, f"agent.sensor_queue must be 1 to 8, got {self.sensor_queue}")
        require(0 <= self.rt_priority <= 99, f"agent.rt_priority must be 0 to 99, got {self.rt_priority}")

    @property
    def law_gains(self) -> DecoupledGains:
        """The gains in force: the preset applied."""
        return with_preset(self.gains, self.preset)
