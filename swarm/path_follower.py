"""A leader's path follower (issue 28): the wrench that carries the load along a course.

The course is a polyline of the load's reference point with a heading per waypoint
(swarm/config_course.py). The follower reads the reference point's pose and velocity and
returns a bounded wrench at that point, in the shared heading axes. It knows nothing of the team:

- **Moves** (a straight segment): a carrot on the path `lookahead_m` ahead sets the direction;
  the speed profile ramps at `accel` up to `cruise_speed` and down to the speed the next
  segment allows (0 before a turn or the goal). Along the track the push is b̂ v_d + k (v_d − v),
  where b̂, the team's damping (N per m/s, unknown and growing with its size), is learnt from the
  speed error; across it, a spring on the cross-track error and damping.
- **Turns** on the spot: where the team's context holds yaw, the follower first *signals* (paper
  §4.4): a sustained yaw torque `signal_torque` for at least `signal_s` (above t_th), until the
  team lets the load turn; then a yaw-rate profile like the moves', with its own learnt b̂.
  Where yaw is followed already, it turns at once.
- **Holding**: while yaw is held, the leader keeps the heading itself (a PI on the heading,
  bounded by `heading_torque_max`): what the helpers feel is then what is left of the moment its
  push leaves on the load, kept below their threshold, so that they never switch by accident.

Shared by a leader agent (agents/course_leader.py, from its own sensors) and the server's
external course leader (physics_server, from the ground truth), so the two compare like for like.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from swarm.config_course import CourseConfig

MOVE, TURN = "move", "turn"
SIGNAL_RAMP_S = 0.3  # s: the signal's ramp up
STOP_SPEED = 0.01  # m/s: a stop at a waypoint is made once slower than this
STOP_RATE = math.radians(1.0)  # rad/s: a turn is done once slower than this
HEADING_GAIN = 2.0  # 1/s: the yaw rate asked per rad of heading error on a move where yaw is followed


class Lead(NamedTuple):
    """One tick of the follower.

    Attributes:
        wrench: (6,) [force N, torque N·m] at the load's reference point, shared heading axes.
        segment: the segment being followed (0 first; len(segments) once at the goal).
        phase: "move", "signal", "turn" or "goal".
        signal: the dimension signalled ("yaw", "z") while signalling, else None.
        done: at the goal, within its tolerances.
    """

    wrench: np.ndarray
    segment: int
    phase: str
    signal: str | None
    done: bool


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def yaw_change(R: np.ndarray, R0: np.ndarray) -> float:
    """The turn about the vertical (rad) from orientation R0 to R (3×3, shared axes)."""
    R_rel = R @ R0.T
    return math.atan2(R_rel[1, 0], R_rel[0, 0])


def _clip_norm(v: np.ndarray, limit: float) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v if n <= limit else v * (limit / n)


class PathFollower:
    """The course's wrench, tick by tick: `step(...)` once per control period."""

    def __init__(self, course: CourseConfig, dt: float):
        """Args:
        course: the course and the follower's gains.
        dt: the control period (s).
        """
        self.c, self.dt = course, dt
        pts = course.points
        self.points = [np.array([p[0], p[1], p[3]]) for p in pts]  # (x, y, z) m
        self.yaws = [p[2] for p in pts]
        self.kinds = [
            TURN
            if math.dist(pts[k][:2], pts[k + 1][:2]) < 1e-6 and abs(pts[k][3] - pts[k + 1][3]) < 1e-6
            else MOVE
            for k in range(len(pts) - 1)
        ]
        self.k = 0  # the segment
        self.t0: float | None = None  # when it began
        self.b_move = 0.0  # N per m/s: the team's learnt damping along the track
        self.b_turn = 0.0  # N·m per rad/s: and in yaw
        self.signal_t0: float | None = None
        self.i_heading = 0.0  # N·m: the heading hold's integral
        self.signals: list[tuple[float, str]] = []  # (t, dimension) at each signal's start

    def account(self, peak: np.ndarray) -> dict[str, object]:
        """What the leader reports of its course: its signals, and its push's peaks (`peak`:
        |force| N, |torque| N·m at the reference point)."""
        return {
            "signals": [{"t": t, "dimension": d} for t, d in self.signals],
            "peak_force_n": float(peak[0]),
            "peak_torque_nm": float(peak[1]),
        }

    # --- the profile ------------------------------------------------------------------------
    def _end_speed(self, k: int) -> float:
        """The speed segment k may end at: 0 before a turn or the goal, else what the bend allows."""
        if k + 1 >= len(self.kinds) or self.kinds[k + 1] == TURN:
            return 0.0
        a, b, c = self.points[k], self.points[k + 1], self.points[k + 2]
        u, w = b - a, c - b
        cos = float(u @ w / (np.linalg.norm(u) * np.linalg.norm(w)))
        return self.c.cruise_speed * max(cos, 0.0)

    def _profile(self, t: float, remaining: float, v_end: float, v_max: float, accel: float) -> float:
        assert self.t0 is not None
        up = accel * (t - self.t0) + 0.2 * v_max  # from a fifth of the speed: a stop is short
        down = math.sqrt(v_end * v_end + 2.0 * accel * max(remaining, 0.0))
        return min(v_max, up, down)

    def _next(self, t: float) -> None:
        self.k += 1
        self.t0, self.signal_t0 = t, None

    # --- one tick ---------------------------------------------------------------------------
    def step(
        self,
        t: float,
        p: np.ndarray,
        yaw: float,
        v: np.ndarray,
        wz: float,
        holds_yaw: bool,
        holds_z: bool = True,
    ) -> Lead:
        """The wrench for this tick.

        Args:
            t: time (s).
            p: (3,) the reference point's position (m), relative to its start, shared axes.
            yaw: its heading change from the start (rad).
            v: (3,) its velocity (m/s), shared axes.
            wz: its yaw rate (rad/s).
            holds_yaw: the team's context (as the leader's own law has it) holds yaw.
            holds_z: and holds z (a lift or a lowering is signalled first).
        """
        c = self.c
        if self.t0 is None:
            self.t0 = t
        if self.k >= len(self.kinds):
            return self._goal(p, yaw, v, wz, holds_yaw)
        a, b = self.points[self.k], self.points[self.k + 1]
        if self.kinds[self.k] == TURN:
            return self._turn(t, a, p, yaw, v, wz, holds_yaw, holds_z)
        seg = b - a
        length = float(np.linalg.norm(seg))
        u = seg / length
        s = float((p - a) @ u)
        cross = (p - a) - s * u
        v_along = float(v @ u)
        v_end = self._end_speed(self.k)
        if length - s <= 0.01 and (v_end > 0 or float(np.linalg.norm(v)) < STOP_SPEED) or s >= length + 0.05:
            self._next(t)
            return self.step(t, p, yaw, v, wz, holds_yaw, holds_z)
        if abs(seg[2]) > 1e-6 and (holds_z or self._signalling(t)):
            # a lift (or a lowering) where the team holds z: ask first, holding the spot
            hold = -c.k_spot * (p - a) - c.k_speed * v
            hold[2] = math.copysign(c.signal_force, seg[2]) * self._signal_ramp(t, "z")
            self.t0 = t
            torque = self._heading(self.yaws[self.k], yaw, wz, holds_yaw)
            return Lead(self._bounded(hold, torque), self.k, "signal", "z", False)
        v_d = self._profile(t, length - s, v_end, c.cruise_speed, c.accel)
        # the carrot: the direction from here to a point `lookahead` ahead on the path
        ahead = a + min(s + c.lookahead_m, length) * u
        aim = ahead - p
        aim_u = aim / max(float(np.linalg.norm(aim)), 1e-9)
        self.b_move = max(0.0, self.b_move + c.ki_speed * (v_d - v_along) / max(v_d, 0.02) * self.dt)
        force = (self.b_move * v_d) * aim_u + c.k_speed * (v_d * aim_u - v) - c.k_cross * cross
        if holds_z:
            force[2] = 0.0  # z is held by the team: never pushed (a push there would signal)
        torque = self._heading(self.yaws[self.k], yaw, wz, holds_yaw)
        return Lead(self._bounded(force, torque), self.k, MOVE, None, False)

    def _heading(self, target: float, yaw: float, wz: float, holds_yaw: bool) -> np.ndarray:
        """The yaw torque that keeps the heading on a move: a PI where the team holds yaw (the
        helpers then feel what is left of the moment, not the moment), a yaw-rate loop where it
        follows."""
        c = self.c
        err = _wrap(target - yaw)
        if holds_yaw:
            lim = c.heading_torque_max
            self.i_heading = float(np.clip(self.i_heading + c.ki_yaw * err * self.dt, -lim, lim))
            tz = float(np.clip(c.k_yaw * err + self.i_heading - c.kd_yaw * wz, -lim, lim))
        else:  # a yaw-rate loop toward the heading, with an integral for a steady moment
            rate, lim = math.radians(c.turn_rate_deg_s), c.max_torque
            w_d = float(np.clip(HEADING_GAIN * err, -rate, rate))
            self.i_heading = float(
                np.clip(self.i_heading + HEADING_GAIN * c.ki_yaw_rate * err * self.dt, -lim, lim)
            )
            tz = self.b_turn * w_d + c.k_yaw_rate * (w_d - wz) + self.i_heading
        return np.array([0.0, 0.0, tz])

    def _signalling(self, t: float) -> bool:
        """A signal of this segment began and has not lasted `signal_s` yet."""
        return self.signal_t0 is not None and t - self.signal_t0 < self.c.signal_s

    def _signal_ramp(self, t: float, dimension: str) -> float:
        """The signal's ramp (0 to 1), its start noted at the first call of the segment."""
        if self.signal_t0 is None:
            self.signal_t0 = t
            self.signals.append((t, dimension))
        return min(1.0, (t - self.signal_t0) / SIGNAL_RAMP_S)

    def _turn(
        self,
        t: float,
        at: np.ndarray,
        p: np.ndarray,
        yaw: float,
        v: np.ndarray,
        wz: float,
        holds_yaw: bool,
        holds_z: bool,
    ) -> Lead:
        c = self.c
        target = self.yaws[self.k + 1]
        err = _wrap(target - yaw)
        direction = 1.0 if _wrap(target - self.yaws[self.k]) >= 0 else -1.0  # the way the course turns
        hold = -c.k_spot * (p - at) - c.k_speed * v  # stay on the spot
        hold[2] = 0.0
        if holds_yaw or self._signalling(t):
            # ask the team to turn: a sustained torque, until it lets the load turn
            torque = np.array([0.0, 0.0, direction * c.signal_torque * self._signal_ramp(t, "yaw")])
            self.t0 = t  # the turn's profile starts when the signal ends
            return Lead(self._bounded(hold, torque), self.k, "signal", "yaw", False)
        if abs(err) < math.radians(c.goal_tol_deg) * 0.2 and abs(wz) < STOP_RATE:
            self._next(t)
            return self.step(t, p, yaw, v, wz, holds_yaw, holds_z)
        rate, accel = math.radians(c.turn_rate_deg_s), math.radians(c.accel * 100.0)
        w_d = math.copysign(self._profile(t, abs(err), 0.0, rate, accel), err)
        learn = (w_d - wz) * math.copysign(1.0, w_d) / max(abs(w_d), 0.02)
        self.b_turn = max(0.0, self.b_turn + c.ki_yaw_rate * learn * self.dt)
        torque = np.array([0.0, 0.0, self.b_turn * w_d + c.k_yaw_rate * (w_d - wz)])
        return Lead(self._bounded(hold, torque), self.k, TURN, None, False)

    def _goal(self, p: np.ndarray, yaw: float, v: np.ndarray, wz: float, holds_yaw: bool) -> Lead:
        c = self.c
        goal = self.points[-1]
        err = p - goal
        hold = -c.k_cross * err - c.k_speed * v
        hold[2] = 0.0
        torque = self._heading(self.yaws[-1], yaw, wz, holds_yaw)
        done = float(np.linalg.norm(err[:2])) <= c.goal_tol_m and abs(
            _wrap(self.yaws[-1] - yaw)
        ) <= math.radians(c.goal_tol_deg)
        return Lead(self._bounded(hold, torque), len(self.kinds), "goal", None, done)

    def _bounded(self, force: np.ndarray, torque: np.ndarray) -> np.ndarray:
        """The wrench within the follower's limits (force and torque each by its norm)."""
        return np.concatenate([_clip_norm(force, self.c.max_force), _clip_norm(torque, self.c.max_torque)])
