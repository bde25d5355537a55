"""Typed, frozen configuration of every component, shared by the launcher, the server and agents.

Each component takes its own dataclass: `DecoupledGains`, `SwitchConfig`, `WrenchEstimatorConfig`,
`ShareEstimatorConfig`, `BaseDriveConfig`, `BaselineGains`, `LoadBelief` and `AgentConfig` on the
agent's side; `TeamConfig`, `RobotConfig`, `LoadConfig`, `WorldConfig`, `SensorNoise`,
`ServerConfig` and `LeaderLimits` on the server's (the agent's are in swarm/config_agent.py);
`SwarmConfig` holds one of each section. Every default is defined once, as a field default, with
its unit in the field's comment, and every value is validated in `__post_init__`, so an instance
is always usable.

On disk (scenario TOML files, `--set KEY=VALUE`, the launcher's JSON files) a configuration is a
set of flat tables, one per section (`[agent]`, `[load]`, ...): `from_table` and `to_table`
(swarm/config_tables.py) turn a table into a dataclass and back, coercing each value to its
field's type; `set_key` and `agent_config` here apply overrides. Nested dataclasses of
`AgentConfig` are flattened into the one `[agent]` table, so every key keeps its short name
(`agent.dx_pos`). Problems raise `ConfigError`, one line naming the key.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from swarm.config_agent import AgentConfig, known_model
from swarm.config_course import CourseConfig, TeamLead
from swarm.config_tables import (
    ConfigError,
    check_length,
    coerce,
    from_table,
    non_negative,
    one_of,
    plain,
    positive,
    require,
    table_fields,
    to_table,
)
from swarm.keys import DEFAULT_WORLD
from swarm.robot_description import NEUTRAL_Q

CONTROL_PERIOD_S = 0.001  # s: one tick, the physics step and every agent's control period (1 kHz)
MAX_ROBOTS = 16  # robots in one world (ids 0 … MAX_ROBOTS − 1)
DEFAULT_PORT = 7447  # the router's (or server's) TCP port on loopback
DEFAULT_ENDPOINT = f"tcp/127.0.0.1:{DEFAULT_PORT}"
CLIENT_WAIT_S = 10.0  # s: how long a client (leader, operator, view) waits for its server (--wait)
DEFAULT_RAMP_S = 0.05  # s: a leader push's default ramp (a step would trip the rate limit)
DEFAULT_WOBBLE_PERIOD_S = 4.0

MODES = ("lockstep", "realtime")
STOP_MODES = ("brake", "release")
LAYOUTS = ("ring", "rows")


# --- the server's side -------------------------------------------------------------------------


@dataclass(frozen=True)
class RunInfo:
    """The `[scenario]` table."""

    name: str = ""  # default: the scenario file's name
    kind: str = "hold"  # which experiment judges the run (launch/experiments/)
    duration: float = 4.0  # s of sim time
    world: str = DEFAULT_WORLD  # names the run's keys, so worlds can share a network

    def __post_init__(self) -> None:
        require(self.duration > 0, "scenario.duration must be positive")
        require(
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
        require(
            1 <= self.count <= MAX_ROBOTS, f"robots: must be between 1 and {MAX_ROBOTS}, got {self.count}"
        )
        one_of("robots.layout", self.layout, LAYOUTS)
        check_length("robots.grasp_q", self.grasp_q, 7)
        for name in self.models:
            known_model("robots.models", name)
        require(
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
        known_model("robot.model", self.model)
        if not (self.base_mass > 0 and self.base_max_speed > 0 and self.base_max_yaw_rate > 0):
            raise ConfigError("robot.base_mass, base_max_speed and base_max_yaw_rate must be positive")


@dataclass(frozen=True)
class LoadConfig:
    """The `[load]` table."""

    mass: float = 0.0  # kg: 0 means share_per_robot × count
    share_per_robot: float = 2.0  # kg
    com: tuple[float, ...] = (0.0, 0.0, 0.0)  # m: centre of mass in the load frame

    def __post_init__(self) -> None:
        check_length("load.com", self.com, 3)
        require(self.mass >= 0, "load.mass must be positive (or 0 for share_per_robot × robots)")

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
    # more posts (issue 28's gate and corridor): (x, y) pairs, m, relative to the load's start
    # centre, each a square column of half-width post_half_m
    posts: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        check_length("world.weld_solref", self.weld_solref, 2)
        check_length("world.weld_solimp", self.weld_solimp, 5)
        positive("world", self, "post_half_m", "grasp_reach_m", "grasp_reach_rad")
        require(len(self.posts) % 2 == 0, f"world.posts: (x, y) pairs, got {len(self.posts)} numbers")
        if self.join_s >= 0:
            require(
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
            require(isinstance(v, bool) or v >= 0, f"sensors.{f.name} must not be negative, got {v}")


@dataclass(frozen=True)
class ServerConfig:
    """The `[server]` table: the physics server's loop."""

    mode: str = "lockstep"  # "lockstep" (time waits for every agent) or "realtime"
    # a command answering tick k acts at step k + latency_ticks at the earliest: 1 is a robot's
    # own timing (the server steps while the agents compute), 0 the strict chain (docs/latency.md)
    latency_ticks: int = 1
    max_command_age: int = 3  # ticks: real time applies no command older than this (a 1–3 ms link)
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
    # 1–99: the loop thread asks for SCHED_FIFO at this priority (physics_server/scheduling.py);
    # 0: the normal scheduler (the default)
    rt_priority: int = 0
    # a scheduled fault, to measure what a team does when one of its robots stops: robot
    # `inject_stop_robot` (−1: none) is latched into a safe stop at `inject_stop_at_s` of sim time
    inject_stop_robot: int = -1
    inject_stop_at_s: float = 0.0

    def __post_init__(self) -> None:
        one_of("server.mode", self.mode, MODES)
        one_of("server.stop_mode", self.stop_mode, STOP_MODES)
        require(self.command_timeout_s > 0, "server.command_timeout_s must be positive")
        positive("server", self, "state_rate_hz", "ready_timeout_s", "watchdog_s", "missed_ticks_limit")
        require(
            0 < self.overrun_limit <= 1, f"server.overrun_limit must be in (0, 1], got {self.overrun_limit}"
        )
        non_negative("server", self, "realtime_warmup_s")
        require(0 <= self.rt_priority <= 99, f"server.rt_priority must be 0 to 99, got {self.rt_priority}")
        require(
            self.latency_ticks in (0, 1), f"server.latency_ticks must be 0 or 1, got {self.latency_ticks}"
        )
        require(
            max(self.latency_ticks, 1) <= self.max_command_age < self.missed_ticks_limit,
            "server.max_command_age must be at least max(latency_ticks, 1) ticks and below "
            f"missed_ticks_limit ({self.missed_ticks_limit}), got {self.max_command_age}",
        )
        require(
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
        positive("leader", self, "max_force", "max_torque", "max_duration", "max_lead_s", "max_rate_hz")
        positive("leader", self, "max_pending", "rate_burst")
        non_negative("leader", self, "min_ramp", "point_margin_m")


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
    team: TeamLead = TeamLead()
    course: CourseConfig = CourseConfig()

    def __post_init__(self) -> None:
        require(self.load_mass > 0, "load.mass must be positive (or 0 for share_per_robot × robots)")
        lead = self.team.leader_robot
        require(
            lead < self.robots.count,
            f"team.leader_robot: robot {lead} is not in a team of {self.robots.count}",
        )
        require(lead < 0 or bool(self.course.waypoints), "team.leader_robot: the leader needs a [course]")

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
        require(not unknown, f"{source}: unknown section [{sorted(unknown)[0] if unknown else ''}]")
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
    "team": TeamLead,
    "course": CourseConfig,
}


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
    tables.setdefault(section, {})[key] = plain(coerce(dotted.strip(), typ, value))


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
