"""The `[team]` and `[course]` tables (issue 28): which robot leads, and the course only it knows.

A course is a path of the load's reference point (the load frame's origin), given relative to
where it starts, in the shared heading frame: waypoints (x, y, yaw, z), a cruise speed and a
goal tolerance. The leader robot's own config file holds it; the helpers' hold nothing of it
(launch/run/plan.py). `team.leader = "external"` puts the same follower in the server instead,
pushing at the leader robot's grasp, to compare with a robot that leads through its own arm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from swarm.config_tables import non_negative, one_of, positive, require

LEADERS = ("robot", "external")  # who pushes along the course: the robot's own arm, or the server
WAYPOINT = 4  # numbers per waypoint: x, y (m), yaw (deg), z (m), relative to the load's start


@dataclass(frozen=True)
class TeamLead:
    """The `[team]` table: the team's own leader, if any."""

    leader_robot: int = -1  # the robot that knows the course and leads it (−1: none)
    leader: str = "robot"  # "robot": through its own arm; "external": the server pushes at its grasp

    def __post_init__(self) -> None:
        one_of("team.leader", self.leader, LEADERS)
        require(
            self.leader_robot >= -1, f"team.leader_robot must be a robot id or -1, got {self.leader_robot}"
        )


@dataclass(frozen=True)
class CourseConfig:
    """The `[course]` table: the leader's private plan and its path follower's gains.

    Waypoints are flat quadruples (or a list of [x, y, yaw_deg, z] lists in TOML): x, y and z in
    m, yaw in degrees, each relative to the load's start, in the shared heading frame. A
    waypoint whose x and y equal the previous one's is a turn on the spot.
    """

    waypoints: tuple[float, ...] = ()
    start_s: float = 1.0  # s of sim time: the leader sets off (after its wrist is tared)
    cruise_speed: float = 0.08  # m/s along straight segments
    turn_rate_deg_s: float = 8.0  # deg/s on a turn
    accel: float = 0.08  # m/s²: the speed profile's ramps (and deg/s² × 100 for turns)
    lookahead_m: float = 0.08  # m: the carrot's lead along the path
    goal_tol_m: float = 0.05  # m: the goal is reached within this
    goal_tol_deg: float = 5.0  # deg: and this
    k_speed: float = 60.0  # N per m/s of speed error
    ki_speed: float = 60.0  # N per m of accumulated speed error (the team's unknown damping)
    k_cross: float = 100.0  # N per m of cross-track error
    k_spot: float = 400.0  # N per m off the spot while it signals or turns there
    k_yaw_rate: float = 20.0  # N·m per rad/s of yaw-rate error
    ki_yaw_rate: float = 20.0  # N·m per rad of accumulated yaw-rate error
    # where the team holds yaw, the leader keeps the heading itself (a PI): a moment its push
    # leaves on the load would otherwise turn it against the helpers' hold until they switch
    k_yaw: float = 100.0  # N·m per rad of heading error, on straight segments
    ki_yaw: float = 600.0  # N·m per rad·s of accumulated heading error
    kd_yaw: float = 20.0  # N·m per rad/s of yaw rate
    max_force: float = 60.0  # N: the follower's bound (the server's leader.max_force still applies)
    max_torque: float = 8.0  # N·m
    signal_torque: float = 3.0  # N·m: the sustained yaw torque that asks the team to turn
    signal_force: float = 20.0  # N: the sustained vertical force that asks it to lift
    signal_s: float = 2.2  # s: how long a signal is held at least (above t_th: 1.5 s)
    heading_torque_max: float = 6.0  # N·m: the heading hold's bound while yaw is held
    ref_in_tcp: tuple[float, ...] = (0.0, 0.0, 0.0)  # m: the load's reference point, leader's TCP frame

    def __post_init__(self) -> None:
        w = self.waypoints
        require(
            len(w) % WAYPOINT == 0, f"course.waypoints: {WAYPOINT} numbers each (x, y, yaw, z), got {len(w)}"
        )
        require(len(self.ref_in_tcp) == 3, "course.ref_in_tcp: expected 3 numbers")
        positive(
            "course", self, "cruise_speed", "turn_rate_deg_s", "accel", "lookahead_m", "goal_tol_m",
            "goal_tol_deg", "max_force", "max_torque", "signal_s", "start_s",
        )  # fmt: skip
        non_negative(
            "course", self, "k_speed", "ki_speed", "k_cross", "k_spot", "k_yaw_rate", "ki_yaw_rate", "k_yaw",
            "ki_yaw", "kd_yaw", "signal_torque", "signal_force", "heading_torque_max",
        )  # fmt: skip
        require(all(math.isfinite(v) for v in w), "course.waypoints must be finite")

    @property
    def points(self) -> list[tuple[float, float, float, float]]:
        """The waypoints as (x m, y m, yaw rad, z m), the start (0, 0, 0, 0) first."""
        w = self.waypoints
        pts = [(w[k], w[k + 1], math.radians(w[k + 2]), w[k + 3]) for k in range(0, len(w), WAYPOINT)]
        return pts if pts and pts[0] == (0.0, 0.0, 0.0, 0.0) else [(0.0, 0.0, 0.0, 0.0), *pts]

    @property
    def length_m(self) -> float:
        """The straight segments' length (m): what the cruise speed covers."""
        p = self.points
        return sum(math.dist(a[:2] + (a[3],), b[:2] + (b[3],)) for a, b in zip(p, p[1:]))
