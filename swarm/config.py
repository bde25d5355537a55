"""Typed, frozen configuration of every component, shared by the launcher, the server and agents.

Each component takes its own dataclass: `DecoupledGains`, `SwitchConfig`, `WrenchEstimatorConfig`,
`ShareEstimatorConfig`, `BaseDriveConfig`, `BaselineGains`, `LoadBelief` and `AgentConfig` on the
agent's side; `TeamConfig`, `RobotConfig`, `LoadConfig`, `WorldConfig`, `SensorNoise`,
`ServerConfig` and `LeaderLimits` on the server's; `SwarmConfig` holds one of each section. Every
default is defined once, as a field default here, with its unit in the field's comment, and
every value is validated in `__post_init__`, so an instance is always usable.

On disk (scenario TOML files, `--set KEY=VALUE`, the launcher's JSON files) a configuration is a
set of flat tables, one per section (`[agent]`, `[load]`, ...): `from_table` and `to_table` turn a
table into a dataclass and back, coercing each value to its field's type. Nested dataclasses of
`AgentConfig` are flattened into the one `[agent]` table, so every key keeps its short name
(`agent.dx_pos`). Problems raise `ConfigError`, one line naming the key.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, TypeVar

from swarm.keys import DEFAULT_WORLD
from swarm.robot_description import NEUTRAL_Q

log = logging.getLogger(__name__)

CONTROL_PERIOD_S = 0.001  # s: one tick, the physics step and every agent's control period (1 kHz)
MAX_ROBOTS = 16  # robots in one world (ids 0 … MAX_ROBOTS − 1)
DEFAULT_PORT = 7447  # the router's (or server's) TCP port on loopback
DEFAULT_ENDPOINT = f"tcp/127.0.0.1:{DEFAULT_PORT}"
DEFAULT_RAMP_S = 0.05  # s: a leader push's default ramp (a step would trip the rate limit)
DEFAULT_WOBBLE_PERIOD_S = 4.0

MODES = ("lockstep", "realtime")
STOP_MODES = ("brake", "release")
LAYOUTS = ("ring", "rows")
CONTROLLERS = ("decoupled", "free", "amplify", "hold")
PRESETS = ("default", "paper")
WRENCH_SOURCES = ("ft", "joint")
NULL_STIFFNESS = ("cartesian", "joint")
ESTIMATIONS = ("none", "excite", "share")
SHARES = ("auto", "known", "estimate")
ROBOT_MODELS = ("kinova", "panda", "ur5", "xarm7")  # the arms swarm/arms.py describes


class ConfigError(ValueError):
    """A bad scenario file, key or value (one line)."""


T = TypeVar("T")


def _require(ok: bool, message: str) -> None:
    if not ok:
        raise ConfigError(message)


def one_of(key: str, value: str, choices: tuple[str, ...]) -> None:
    _require(value in choices, f"{key} must be one of {', '.join(choices)}, got {value!r}")


def _positive(section: str, obj: object, *names: str) -> None:
    for name in names:
        v = getattr(obj, name)
        _require(v > 0, f"{section}.{name} must be positive, got {v}")


def _non_negative(section: str, obj: object, *names: str) -> None:
    for name in names:
        v = getattr(obj, name)
        _require(v >= 0, f"{section}.{name} must not be negative, got {v}")


def _length(key: str, values: tuple[float, ...], n: int) -> None:
    _require(len(values) == n, f"{key}: expected {n} numbers, got {len(values)}")


def _known_model(key: str, name: str) -> None:
    """A robot model that swarm/arms.py describes (ROBOT_MODELS: its names, which it checks)."""
    _require(name in ROBOT_MODELS, f"{key}: unknown robot model {name!r} (known: {', '.join(ROBOT_MODELS)})")


def _floats(*values: float) -> tuple[float, ...]:
    return tuple(float(v) for v in values)


_WARNED_GAMMAS: set[float] = set()


# --- the agent's side --------------------------------------------------------------------------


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
        _positive("agent", self, "dx_pos", "dx_rot", "ke_window_s", "slew_force", "slew_torque")
        one_of("agent.null_stiffness", self.null_stiffness, NULL_STIFFNESS)
        _length("agent.kv", self.kv, 7)  # an arm of 6 joints takes the first 6
        _non_negative("agent", self, "singular_below", "singular_damping")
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
        _require(len(self.contexts) > 0, "agent.contexts: give at least one context, e.g. 110001")
        for c in self.contexts:
            parse_context(c)
        _positive("agent", self, "t_th", "switch_blend_s")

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
        _positive("agent", self, "wrench_filter_hz")
        _require(self.tare_s >= 0, f"agent.tare_s must not be negative, got {self.tare_s}")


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
        _positive("share estimator", self, "gain", "rate_kg_s", "rate_kgm_s", "settle_s", "smooth_s")


@dataclass(frozen=True)
class BaseDriveConfig:
    """A mobile base driven from the arm's task motion (paper §5.2)."""

    base_gain: float = 1.5  # 1/s: base velocity per metre of TCP offset
    base_yaw_gain: float = 1.0  # 1/s: yaw rate per radian of TCP yaw offset
    base_accel: float = 1.0  # m/s²: setpoint acceleration limit
    base_yaw_accel: float = 1.0  # rad/s²

    def __post_init__(self) -> None:
        _positive("agent", self, "base_accel", "base_yaw_accel")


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
        _length("agent.share_com", self.share_com, 3)
        _require(self.relearn_s > 0, f"agent.relearn_s must be positive, got {self.relearn_s}")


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
        _positive("agent", self, "retreat_m", "reach_speed", "reach_turn", "standoff_m", "at_m", "at_rad")
        _positive("agent", self, "rejoin_tare_s", "close_timeout_s")


@dataclass(frozen=True)
class AgentConfig:
    """One agent's whole configuration: the `[agent]` table."""

    controller: str = "decoupled"  # the law: decoupled, free, amplify or hold
    model: str = "panda"  # its own arm (swarm/arms.py), set by the launcher from robot.model or robots.models
    preset: str = "default"  # "paper": the paper's gains (docs/gains.md)
    mobile: bool = False  # on a mobile base (set by the launcher from robot.mobile)
    sensor_timeout_s: float = 2.0  # s: no sensor message this long after the first, and the agent exits
    start_timeout_s: float = 60.0  # s: the longest wait for the first sensor message
    gains: DecoupledGains = DecoupledGains()
    switch: SwitchConfig = SwitchConfig()
    wrench: WrenchEstimatorConfig = WrenchEstimatorConfig()
    base: BaseDriveConfig = BaseDriveConfig()
    baselines: BaselineGains = BaselineGains()
    load: LoadBelief = LoadBelief()
    membership: MembershipConfig = MembershipConfig()

    def __post_init__(self) -> None:
        one_of("agent.controller", self.controller, CONTROLLERS)
        _known_model("agent.model", self.model)
        one_of("agent.preset", self.preset, PRESETS)
        _positive("agent", self, "sensor_timeout_s", "start_timeout_s")

    @property
    def law_gains(self) -> DecoupledGains:
        """The gains in force: the preset applied."""
        return with_preset(self.gains, self.preset)


# --- the server's side -------------------------------------------------------------------------


@dataclass(frozen=True)
class RunInfo:
    """The `[scenario]` table."""

    name: str = ""  # default: the scenario file's name
    kind: str = "hold"  # which experiment judges the run (launch/experiments/)
    duration: float = 4.0  # s of sim time
    world: str = DEFAULT_WORLD  # names the run's keys, so worlds can share a network

    def __post_init__(self) -> None:
        _require(self.duration > 0, "scenario.duration must be positive")
        _require(
            bool(self.world) and "/" not in self.world and "*" not in self.world,
            f"scenario.world must be a plain name, got {self.world!r}",
        )


@dataclass(frozen=True)
class TeamConfig:
    """The `[robots]` table: how many robots and where they stand."""

    count: int = 4  # robots (1 … MAX_ROBOTS)
    layout: str = "ring"  # "ring" (around a square plate) or "rows" (along a beam)
    grasp_q: tuple[float, ...] = tuple(float(x) for x in NEUTRAL_Q)  # rad: the Panda's grasp configuration
    spacing: float = 0.7  # m between neighbouring bases
    # a list shorter than the team is repeated around it: panda,ur5 makes a team of four alternate
    models: tuple[str, ...] = ()  # each robot's arm, robot by robot (empty: every one is robot.model)

    def __post_init__(self) -> None:
        _require(
            1 <= self.count <= MAX_ROBOTS, f"robots: must be between 1 and {MAX_ROBOTS}, got {self.count}"
        )
        one_of("robots.layout", self.layout, LAYOUTS)
        _length("robots.grasp_q", self.grasp_q, 7)
        for name in self.models:
            _known_model("robots.models", name)
        _require(
            self.spacing >= 0.5, f"robots.spacing must be at least 0.5 m (bases collide), got {self.spacing}"
        )


@dataclass(frozen=True)
class RobotConfig:
    """The `[robot]` table: each robot's base."""

    model: str = "panda"  # every robot's arm (swarm/arms.py: panda, xarm7, ur5, kinova), unless robots.models
    mobile: bool = False  # each arm on an omnidirectional base (planar x, y, yaw)
    # off, as a torque interface that compensates it below the command presents the arm (docs/arms.md)
    dry_friction: bool = False  # simulate each URDF's dry joint friction (the xArm7's 1 N·m per joint)
    base_mass: float = 40.0  # kg: the base alone
    base_max_speed: float = 0.5  # m/s: the base driver's speed limit
    base_max_yaw_rate: float = 0.8  # rad/s

    def __post_init__(self) -> None:
        _known_model("robot.model", self.model)
        if not (self.base_mass > 0 and self.base_max_speed > 0 and self.base_max_yaw_rate > 0):
            raise ConfigError("robot.base_mass, base_max_speed and base_max_yaw_rate must be positive")


@dataclass(frozen=True)
class LoadConfig:
    """The `[load]` table."""

    mass: float = 0.0  # kg: 0 means share_per_robot × count
    share_per_robot: float = 2.0  # kg
    com: tuple[float, ...] = (0.0, 0.0, 0.0)  # m: centre of mass in the load frame

    def __post_init__(self) -> None:
        _length("load.com", self.com, 3)
        _require(self.mass >= 0, "load.mass must be positive (or 0 for share_per_robot × robots)")

    def total(self, count: int) -> float:
        """The load's mass (kg) for a team of `count`."""
        return self.mass if self.mass > 0 else self.share_per_robot * count


@dataclass(frozen=True)
class WorldConfig:
    """The `[world]` table: grasps, the support under the load and a post in its way."""

    weld_solref: tuple[float, ...] = (0.004, 1.0)  # MuJoCo solref of each grasp weld
    weld_solimp: tuple[float, ...] = (0.99, 0.999, 0.001, 0.5, 2.0)  # its solimp
    grasp_close_s: float = -1.0  # s: < 0, the hands hold the load from the start; else close then
    support: bool = False  # a table under the load
    support_lower_s: float = 1.0  # s: when it starts going down
    support_speed: float = 0.05  # m/s
    support_drop_m: float = 0.15  # m: how far
    leave_robot: int = -1  # the robot whose grasp opens at leave_s (< 0: none)
    leave_s: float = -1.0  # s: when leave_robot lets go (< 0: never)
    join_s: float = -1.0  # s: when it is asked back (< 0: never): it returns to its handle and takes hold
    grasp_reach_m: float = 0.02  # m: how far from its grasp point a hand may be to take hold
    grasp_reach_rad: float = 0.1  # rad: and how far turned from its grasp orientation
    post_gap_m: float = -1.0  # m: a fixed post this far ahead (+X) of the load's front face (< 0: none)
    post_y_m: float = 0.0  # m: the post's offset across (Y) from the load's centre line
    post_half_m: float = 0.03  # m: half the post's width (a square column from the floor up)

    def __post_init__(self) -> None:
        _length("world.weld_solref", self.weld_solref, 2)
        _length("world.weld_solimp", self.weld_solimp, 5)
        _require(self.post_half_m > 0, f"world.post_half_m must be positive, got {self.post_half_m}")
        for name in ("grasp_reach_m", "grasp_reach_rad"):
            v = getattr(self, name)
            _require(v > 0, f"world.{name} must be positive, got {v}")
        if self.join_s >= 0:
            _require(
                0 <= self.leave_s < self.join_s,
                f"world.join_s ({self.join_s}) must come after world.leave_s ({self.leave_s})",
            )


@dataclass(frozen=True)
class SensorNoise:
    """The `[sensors]` table: Panda-like noise and bias (docs/sensor-model.md)."""

    enabled: bool = field(default=True, metadata={"key": "noise"})  # noise and bias on or off
    q: float = 1e-5  # rad: joint position noise
    dq: float = 1e-3  # rad/s: joint velocity noise
    tau: float = 0.05  # N·m: joint torque noise
    tau_bias: float = 0.1  # N·m: joint torque bias (std of the per-robot draw)
    force: float = 0.1  # N: wrist force noise
    force_bias: float = 0.5  # N: wrist force bias
    torque: float = 0.005  # N·m: wrist torque noise
    torque_bias: float = 0.02  # N·m: wrist torque bias
    base_vel: float = 1e-3  # m/s, rad/s: odometry velocity noise
    heading: float = 1e-3  # rad: compass noise

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            _require(isinstance(v, bool) or v >= 0, f"sensors.{f.name} must not be negative, got {v}")


@dataclass(frozen=True)
class ServerConfig:
    """The `[server]` table: the physics server's loop."""

    mode: str = "lockstep"  # "lockstep" (time waits for every agent) or "realtime"
    command_timeout_s: float = 0.5  # s: lockstep wait for a tick's commands
    state_rate_hz: float = 100.0  # Hz: world state and recording rate
    ready_timeout_s: float = 60.0  # s: wait for every agent to answer at the start
    # the watchdog (docs/safety.md): a robot whose commands stop is latched into a safe stop
    watchdog_s: float = 2.0  # s of wall time without an accepted answer (lockstep)
    missed_ticks_limit: int = 20  # consecutive ticks without an accepted command (realtime), as FCI
    stop_mode: str = "brake"  # "brake": joints held by the brakes; "release": also open the grasp
    # realtime: the run ends, in one line, when more than this fraction of the ticks of the last
    # second overran their deadline
    overrun_limit: float = 0.2
    realtime_warmup_s: float = 0.1  # s of sim time run in lockstep before real time starts
    # a scheduled fault, to measure what a team does when one of its robots stops: robot
    # `inject_stop_robot` (−1: none) is latched into a safe stop at `inject_stop_at_s` of sim time
    inject_stop_robot: int = -1
    inject_stop_at_s: float = 0.0

    def __post_init__(self) -> None:
        one_of("server.mode", self.mode, MODES)
        one_of("server.stop_mode", self.stop_mode, STOP_MODES)
        _require(self.command_timeout_s > 0, "server.command_timeout_s must be positive")
        _positive("server", self, "state_rate_hz", "ready_timeout_s", "watchdog_s", "missed_ticks_limit")
        _require(
            0 < self.overrun_limit <= 1, f"server.overrun_limit must be in (0, 1], got {self.overrun_limit}"
        )
        _require(
            self.realtime_warmup_s >= 0,
            f"server.realtime_warmup_s must not be negative, got {self.realtime_warmup_s}",
        )
        _require(
            -1 <= self.inject_stop_robot < MAX_ROBOTS,
            f"server.inject_stop_robot must be -1 (none) or a robot id, got {self.inject_stop_robot}",
        )


@dataclass(frozen=True)
class LeaderLimits:
    """The `[leader]` limits the server enforces on every push, and the CLI's defaults.

    `max_force` and `max_torque` bound the wrench the load feels at every tick: the force plus
    the wobble, and the moment about the load's CoM including the lever of the push's point
    (checked on the worst case when a push arrives, and enforced again when it is applied)."""

    max_force: float = 200.0  # N: |force| + |wobble|
    max_torque: float = 50.0  # N·m: |torque| + |point − CoM| × (|force| + |wobble|)
    max_duration: float = 600.0  # s
    min_ramp: float = 0.0  # s
    point_margin_m: float = 0.05  # m: how far outside the load's box a push's point may lie
    max_pending: int = 16  # messages scheduled and not yet begun (a release taking effect now is exempt)
    max_lead_s: float = 60.0  # s: the latest `start` ahead of the current sim time
    max_rate_hz: float = 100.0  # messages per second of sim time, sustained (a token bucket)
    rate_burst: int = 20  # messages: the bucket's depth (a scenario's script arrives at once)

    def __post_init__(self) -> None:
        _positive("leader", self, "max_force", "max_torque", "max_duration", "max_lead_s", "max_rate_hz")
        _positive("leader", self, "max_pending", "rate_burst")
        _require(self.min_ramp >= 0, f"leader.min_ramp must not be negative, got {self.min_ramp}")
        _require(
            self.point_margin_m >= 0, f"leader.point_margin_m must not be negative, got {self.point_margin_m}"
        )


@dataclass(frozen=True)
class SwarmConfig:
    """Everything the processes of one run share: one dataclass per section."""

    scenario: RunInfo = RunInfo()
    robots: TeamConfig = TeamConfig()
    robot: RobotConfig = RobotConfig()
    load: LoadConfig = LoadConfig()
    world: WorldConfig = WorldConfig()
    sensors: SensorNoise = SensorNoise()
    server: ServerConfig = ServerConfig()
    leader: LeaderLimits = LeaderLimits()
    agent: AgentConfig = AgentConfig()

    def __post_init__(self) -> None:
        _require(self.load_mass > 0, "load.mass must be positive (or 0 for share_per_robot × robots)")

    @property
    def load_mass(self) -> float:
        """The load's mass (kg)."""
        return self.load.total(self.robots.count)

    @property
    def models(self) -> tuple[str, ...]:
        """Each robot's arm, robot by robot: `robots.models` repeated around the team, or
        `robot.model` for every one."""
        names, n = self.robots.models, self.robots.count
        return tuple(names[i % len(names)] for i in range(n)) if names else (self.robot.model,) * n

    def to_tables(self) -> dict[str, dict[str, Any]]:
        return {s: to_table(getattr(self, s)) for s in SECTIONS}

    @classmethod
    def from_tables(cls, tables: Mapping[str, Any], source: str = "config") -> SwarmConfig:
        """From a table per section; missing sections and keys take their defaults."""
        if not isinstance(tables, Mapping):
            raise ConfigError(f"{source}: expected a table of sections")
        unknown = set(tables) - set(SECTIONS)
        _require(not unknown, f"{source}: unknown section [{sorted(unknown)[0] if unknown else ''}]")
        return cls(**{s: from_table(SECTIONS[s], tables.get(s, {}), s, source) for s in SECTIONS})


SECTIONS: dict[str, type] = {
    "scenario": RunInfo,
    "robots": TeamConfig,
    "robot": RobotConfig,
    "load": LoadConfig,
    "world": WorldConfig,
    "sensors": SensorNoise,
    "server": ServerConfig,
    "leader": LeaderLimits,
    "agent": AgentConfig,
}


# --- tables ↔ dataclasses ----------------------------------------------------------------------


FieldSpec = tuple[Any, Any, tuple[str, ...]]  # (type, default, attribute path)
_FIELD_CACHE: dict[type, dict[str, FieldSpec]] = {}


def table_fields(cls: type) -> dict[str, FieldSpec]:
    """Flat key → (type, default, attribute path) of a dataclass, nested ones flattened."""
    if cls in _FIELD_CACHE:
        return _FIELD_CACHE[cls]
    hints = typing.get_type_hints(cls)
    out: dict[str, FieldSpec] = {}
    for f in dataclasses.fields(cls):
        typ = hints[f.name]
        if dataclasses.is_dataclass(typ):
            for key, (t, d, path) in table_fields(typing.cast(type, typ)).items():
                assert key not in out, f"{cls.__name__}: key {key} twice"
                out[key] = (t, d, (f.name, *path))
        else:
            key = f.metadata.get("key", f.name)
            assert key not in out, f"{cls.__name__}: key {key} twice"
            out[key] = (typ, f.default, (f.name,))
    _FIELD_CACHE[cls] = out
    return out


def defaults_table(cls: type) -> dict[str, Any]:
    """The flat table of `cls`'s defaults (lists for tuples, as in TOML and JSON)."""
    return {k: _plain(d) for k, (_, d, _) in table_fields(cls).items()}


def keys_of(cls: type) -> tuple[str, ...]:
    return tuple(table_fields(cls))


def _plain(v: Any) -> Any:
    return list(v) if isinstance(v, tuple) else v


def to_table(obj: Any) -> dict[str, Any]:
    """A dataclass as its flat table (JSON- and TOML-ready)."""
    out = {}
    for key, (_, _, path) in table_fields(type(obj)).items():
        v = obj
        for name in path:
            v = getattr(v, name)
        out[key] = _plain(v)
    return out


def from_table(cls: type[T], table: Any, section: str, source: str = "config") -> T:
    """`cls` from its flat table: unknown keys refused, values coerced to the field types,
    missing keys at their defaults, then validated."""
    if not isinstance(table, Mapping):
        raise ConfigError(f"{source}: [{section}] must be a table")
    spec = table_fields(cls)
    values: dict[tuple[str, ...], Any] = {}
    for key, value in table.items():
        if key not in spec:
            raise ConfigError(f"{source}: unknown key {section}.{key}")
        typ, _, path = spec[key]
        values[path] = coerce(f"{section}.{key}", typ, value)
    try:
        return _build(cls, values, ())
    except (TypeError, ValueError) as exc:  # a validation in __post_init__
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"{source}: [{section}]: {exc}") from None


def _build(cls: type[T], values: dict[tuple[str, ...], Any], prefix: tuple[str, ...]) -> T:
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for f in dataclasses.fields(typing.cast(Any, cls)):
        path = (*prefix, f.name)
        if dataclasses.is_dataclass(hints[f.name]):
            kwargs[f.name] = _build(hints[f.name], values, path)
        elif path in values:
            kwargs[f.name] = values[path]
    return cls(**kwargs)


_TRUE, _FALSE = ("true", "1", "yes", "on"), ("false", "0", "no", "off")


def coerce(key: str, typ: Any, value: Any) -> Any:
    """`value` (from TOML, JSON or a --set string) converted to the field type `typ`."""
    sequence = typing.get_origin(typ) is tuple
    if isinstance(value, str) and typ is not str:
        text = value.strip()
        if typ is bool:
            if text.lower() not in _TRUE + _FALSE:
                raise ConfigError(f"{key}: expected true or false, got {value!r}")
            return text.lower() in _TRUE
        value = [v for v in text.split(",") if v.strip()] if sequence else text
    try:
        if typ is bool:
            if not isinstance(value, bool):
                raise TypeError
            return value
        if typ is int:
            if isinstance(value, bool) or isinstance(value, float) and not value.is_integer():
                raise TypeError
            return int(value)
        if typ is float:
            if isinstance(value, bool):
                raise TypeError
            v = float(value)
            _require(math.isfinite(v), f"{key}: must be finite, got {value!r}")
            return v
        if typ is str:
            if not isinstance(value, str):
                raise TypeError
            return value
        if sequence:
            if not isinstance(value, (list, tuple)):
                raise TypeError
            item = typing.get_args(typ)[0]
            if item is float:
                out = tuple(float(v) for v in value)
                _require(all(math.isfinite(v) for v in out), f"{key}: must be finite, got {value!r}")
                return out
            return tuple(v.strip() if isinstance(v, str) else v for v in value)
    except ConfigError:
        raise
    except (TypeError, ValueError):
        name = "list" if sequence else getattr(typ, "__name__", str(typ))
        raise ConfigError(f"{key}: cannot use {value!r} as {name}") from None
    raise ConfigError(f"{key}: unsupported type")


def set_key(
    tables: dict[str, dict[str, Any]], assignment: str, sections: Mapping[str, type] = SECTIONS
) -> None:
    """Apply one `section.key=value` override to flat tables (checked and coerced)."""
    if "=" not in assignment:
        raise ConfigError(f"--set expects KEY=VALUE, got {assignment!r}")
    dotted, value = assignment.split("=", 1)
    parts = dotted.strip().split(".")
    if len(parts) != 2 or parts[0] not in sections or parts[1] not in table_fields(sections[parts[0]]):
        raise ConfigError(f"unknown key {dotted.strip()!r}")
    section, key = parts
    typ = table_fields(sections[section])[key][0]
    tables.setdefault(section, {})[key] = _plain(coerce(dotted.strip(), typ, value))


def agent_config(table: Any, sets: tuple[str, ...] | list[str] = ()) -> AgentConfig:
    """An agent's own table (from the launcher's file) with `agent.KEY=VALUE` overrides."""
    if not isinstance(table, Mapping):
        raise ConfigError("agent config must be a table")
    tables = {"agent": dict(table)}
    for s in sets:
        if not s.split("=", 1)[0].strip().startswith("agent."):
            raise ConfigError(f"an agent only takes agent.* keys, got {s.split('=')[0]!r}")
        set_key(tables, s)
    return from_table(AgentConfig, tables["agent"], "agent", "agent config")
