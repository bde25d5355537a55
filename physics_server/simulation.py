"""The spine: steps the shared world at the 1 ms control period and exchanges plain messages.

Transport-free, so the same code runs under Zenoh (`server.py`) and in-process (tests).
Per tick k: `sensor_messages()` (every robot's, read in one pass), `command(i, payload)` for
each answer (checked and held), `step()` (every held command limited and applied at once, then
`mj_step`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections import Counter
from collections.abc import Sequence
from typing import Any, Protocol

import mujoco
import numpy as np

from physics_server.grasp_pose import grasp_pose
from physics_server.grasp_wrenches import grasp_points, grasp_wrenches
from physics_server.layout import LAYOUTS
from physics_server.leader import LeaderWrench
from physics_server.safe_stop import Guards
from physics_server.sensors import SensorModel
from physics_server.world import TIMESTEP, LoadSpec, World, panda_spec
from swarm import arms, messages, protocol, wire
from swarm.arms import MAX_JOINTS
from swarm.config import LeaderLimits, SwarmConfig
from swarm.internal_wrench import characteristic_length
from swarm.protocol import SENSOR_ROW
from swarm.record_format import GRASP, JOIN, LEADER_PUSH, RELEASE, RESET, STOP, Event, Sample
from swarm.safety import TeamTorqueLimiter

REGRASP_SOFT_S = 0.1  # s: the time constant a weld that closes again starts from
REGRASP_RAMP_S = 0.3  # s: and how long it takes to stiffen to the configured one


class RecordSink(Protocol):
    """Where the spine's ground truth goes: a record writer, or an in-memory log in tests."""

    def sample(self, s: Sample) -> None: ...

    def event(self, e: Event) -> None: ...


def tcp_pose(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The Panda's TCP position (3,) and orientation (3, 3) in its base frame at configuration q,
    from MuJoCo's own kinematics."""
    m = panda_spec().compile()
    d = mujoco.MjData(m)
    d.qpos[:7] = q
    mujoco.mj_kinematics(m, d)
    b = m.body("panda_hand_tcp").id
    return d.xpos[b].copy(), d.xmat[b].reshape(3, 3).copy()


def tcp_offset(q: np.ndarray) -> np.ndarray:
    """TCP position in the base frame at configuration q, from MuJoCo's own kinematics."""
    return tcp_pose(q)[0]


@functools.cache
def _grasp_q(name: str, target: tuple[float, ...], approach: tuple[float, ...]) -> np.ndarray:
    return grasp_pose(name, np.array(target), np.array(approach)).q


def build_world(cfg: SwarmConfig) -> World:
    """The run's world. The layout's geometry comes from the Panda's grasp configuration
    (`robots.grasp_q`): every robot's TCP at the same point of its base frame, its tool axis the
    same way. A Panda stands at `robots.grasp_q` itself; every other arm at its own
    configuration there, found by inverse kinematics (physics_server/grasp_pose.py)."""
    q = np.array(cfg.robots.grasp_q)
    tcp, R = tcp_pose(q)
    team = cfg.robots
    layout = LAYOUTS[team.layout](team.count, q, float(tcp[0]), float(tcp[2]), spacing=team.spacing)
    target, approach = tuple(float(v) for v in tcp), tuple(float(v) for v in R[:, 2])
    placements = tuple(
        dataclasses.replace(p, model=name, q_grasp=q if name == "panda" else _grasp_q(name, target, approach))
        for p, name in zip(layout.placements, cfg.models)
    )
    layout = dataclasses.replace(layout, placements=placements)
    load = LoadSpec(cfg.load_mass, np.array(cfg.load.com), layout.load_half_size)
    return World(layout, load, cfg.world, cfg.robot)


def team_limiter(world: World) -> TeamTorqueLimiter:
    """The torque limiter of a team of the world's arms: each robot's joints limited to its own
    URDF's effort limits, and its rate to its model's (swarm/arms.py)."""
    limits = np.zeros((world.layout.n, MAX_JOINTS))
    rates = np.zeros(world.layout.n)
    for i, name in enumerate(world.models):
        a = arms.arm(name)
        limits[i, : a.n] = a.torque_limits
        rates[i] = a.spec.rate_nm_per_tick
    return TeamTorqueLimiter(world.layout.n, limits, rates)


class Simulation:
    def __init__(self, cfg: SwarmConfig, seed: int = 0, sink: RecordSink | None = None):
        """Args:
        cfg: the run's configuration.
        seed: seeds the sensor noise and biases.
        sink: receives a `Sample` at the state rate (`server.state_rate_hz`) and every `Event`
            (None: nothing is sampled, e.g. for a timing bench).
        """
        self.cfg = cfg
        self.world = build_world(cfg)
        self.sensors = SensorModel(self.world, cfg.sensors, seed)
        self.leader = LeaderWrench(self.world, cfg.leader)
        self.n = self.world.layout.n
        self._joints = self.world.joint_counts.tolist()  # each robot's arm's
        self.limiter = team_limiter(self.world)
        # (n, MAX_JOINTS) arrays over the team's joints: a shorter arm's row ends in zeros
        self.tau = np.zeros((self.n, MAX_JOINTS))  # torque applied at the last step
        self.raw = np.zeros((self.n, MAX_JOINTS))  # this tick's accepted commands, as sent (rows: received)
        self.raw_base = np.zeros((self.n, 3))  # and their base setpoints (rows: has_base)
        self.has_base = np.zeros(self.n, bool)
        self.base_cmd = np.zeros((self.n, 3))  # base velocity setpoints (own frames)
        r = cfg.robot
        self.base_limit = np.array([r.base_max_speed] * 2 + [r.base_max_yaw_rate])
        self.base_clamps = 0
        self.received = np.zeros(self.n, bool)  # answered the current tick
        self.status = ["starting"] * self.n
        self.last_answer = np.full(self.n, -1)  # tick of each robot's latest accepted command
        self.answered = np.zeros(self.n, bool)  # has had a command applied
        self._all_answered = False
        self.raw_prev = np.zeros((self.n, MAX_JOINTS))  # the last command as sent, before limiting
        self._ctrl = np.zeros(len(self.world.act_ids))  # a mixed team's torques, actuator by actuator
        self.cmd_step = np.zeros(self.n)  # its largest per-tick change since the last record
        self.tick = 0
        self.missed = 0
        self.post_peak = 0.0  # N: the largest force of the post on the load, over every tick
        self.released = np.zeros(self.n, int)  # grasps opened (helpers that left), per robot
        self.joining = np.zeros(self.n, bool)  # asked to join: their sensors show their handle
        self._no_handles: list[bytes | None] = [None] * self.n  # the sensors of a team that holds on
        self._stiffening: dict[int, float] = {}  # robot → when its weld closed again (s)
        self.grips_refused = np.zeros(self.n, int)  # gripper closes away from the handle
        self.grasped_again = np.zeros(self.n, int)  # and closed again (helpers that joined)
        self.late = 0
        self.duplicates = 0
        self.ignored_while_stopped = 0
        self.rejected: Counter[str] = Counter()
        self.guards = Guards(self.n, cfg.server.missed_ticks_limit)
        self.stop_mode = cfg.server.stop_mode
        self._injected = False
        self._grasps_closed = cfg.world.grasp_close_s < 0  # the scripted close, done (or none)
        self._left = self._joined = False  # the scripted leave and join, done
        self.realtime = cfg.server.mode == "realtime"
        self.nonfinite_state = False
        self.support_drop = 0.0
        self.record_every = max(1, round(1.0 / (cfg.server.state_rate_hz * TIMESTEP)))
        self.sink = sink
        self.length = characteristic_length(self.world.layout.load_half_size)
        self._record()

    def attach(self, sink: RecordSink) -> None:
        """Send samples and events to `sink` from now on, starting with a sample of now."""
        self.sink = sink
        self._record()

    @property
    def time(self) -> float:
        return self.world.data.time

    # --- messages --------------------------------------------------------------------------------
    def sensor_messages(self) -> list[bytes]:
        """Every robot's sensor message for the current tick, robot by robot. One read of the
        whole team (one noise draw): call it once per tick; a tick offered again re-sends these
        bytes."""
        rows = self.sensors.read_all()
        raw = rows[:, :SENSOR_ROW].tobytes()
        width = 8 * SENSOR_ROW
        w = self.world
        grasped = w.data.eq_active[w.grasp_eqs].astype(bool).tolist()
        headings = rows[:, SENSOR_ROW].tolist()
        tick, t = self.tick, self.time
        handles = self._no_handles  # a joining robot sees its own handle; nobody else anything
        if self.joining.any():
            handles = list(handles)
            for k in np.flatnonzero(self.joining & ~np.asarray(grasped)).tolist():
                handles[k] = wire.pack_array(w.handle_pose(k))
        joints = self._joints
        return [
            protocol.encode_sensor_row(
                tick, t, raw[i * width : (i + 1) * width], grasped[i], headings[i], handles[i], joints[i]
            )
            for i in range(self.n)
        ]

    def command(self, i: int, payload: bytes, source: Any = None) -> bool:
        """Accept robot i's command if it answers the current tick; count and drop it otherwise.
        An accepted command is held for the step, which limits and applies the team's at once.

        `source` identifies the sender (its Zenoh entity): the first source whose command is
        accepted owns the robot, and commands from any other are refused (`foreign_source`). A
        wrong tick is `stale` (older than the previous tick), `late` (the previous tick: a slow
        answer) or `future`. A fault status or a non-finite command latches a safe stop.
        """
        if not 0 <= i < self.n:
            self.rejected["range"] += 1
            return False
        guards = self.guards
        if not guards.accepts_source(i, source):
            self.rejected["foreign_source"] += 1
            return False
        try:
            msg = protocol.decode_command(payload, self._joints[i])  # its own arm's joint count
        except wire.ProtocolError as exc:
            self.rejected[exc.reason] += 1
            if exc.reason == "nonfinite":
                self.stop(i, "non-finite command")
            return False
        if msg.seq != self.tick:
            if msg.seq > self.tick:
                self.rejected["future"] += 1
            elif msg.seq == self.tick - 1:
                self.late += 1
            else:
                self.rejected["stale"] += 1
            return False
        if self.received[i]:  # a repeat answer (a re-offered tick)
            self.duplicates += 1
            return False
        if guards.stopped[i]:  # latched: nothing is applied until an operator resets it
            self.ignored_while_stopped += 1
            return False
        if msg.status == "fault":
            self.stop(i, "the agent reported a fault")
            return False
        guards.accepted(i, source)
        self.raw[i, : self._joints[i]] = msg.tau  # limited and applied with the team's at the step
        if msg.base is not None and self.world.mobile:
            self.raw_base[i] = msg.base
            self.has_base[i] = True
        self.received[i] = True
        self.status[i] = msg.status
        self.last_answer[i] = self.tick
        if msg.grip is not None:
            self._grip(i, msg.grip)
        return True

    def _grip(self, i: int, grip: str) -> None:
        """Robot i's own gripper command: "open" lets go; "close" takes hold if its hand is at
        its handle (within `world.grasp_reach_m` and `grasp_reach_rad`), else nothing closes
        and it is counted (`grips_refused`)."""
        grasped = self.world.grasped(i)
        if grip == "open" and grasped:
            self.release_robot(i, "its own gripper")
        elif grip == "close" and not grasped:
            err = self._take_hold(i, "its own gripper")
            if err is not None:
                self.grips_refused[i] += 1

    def leader_message(self, payload: bytes, limits: LeaderLimits | None = None) -> str | None:
        """Schedule a leader push; returns a one-line error if rejected.

        In order: above the rate limit (`max_rate_hz`, a token bucket in sim time) a message is
        dropped undecoded ("rate"); then it is decoded (the protocol's reasons) and checked on its
        worst case against the limits and the load's geometry (`check_leader_limits`, "range");
        then it must fit the schedule (`max_pending` messages not yet begun, "pending"; a release
        taking effect now always fits). Every rejection is counted by reason in `rejected`; the
        first few lines are kept in `leader.errors` (`LeaderWrench.reject`)."""
        lim = self.cfg.leader if limits is None else limits
        leader, now = self.leader, self.time
        if not leader.rate.take(lim.max_rate_hz, lim.rate_burst):
            self.rejected["rate"] += 1
            return leader.reject(f"leader message dropped: above the rate limit of {lim.max_rate_hz:g}/s")
        try:
            msg = protocol.decode_leader(payload)
            check_leader_limits(msg, lim, self.world, now)
        except wire.ProtocolError as exc:
            self.rejected[exc.reason] += 1
            return leader.reject(str(exc))
        if len(leader.pending) >= lim.max_pending and not (msg.action == "release" and msg.start <= now):
            self.rejected["pending"] += 1
            n, most = len(leader.pending), lim.max_pending
            return leader.reject(f"leader message refused: {n} already scheduled (max_pending {most})")
        if msg.queued and np.isinf(leader.schedule_end(now)):
            self.rejected["range"] += 1
            return leader.reject(
                "leader push refused: queued behind a push with no end; release that one, or send this "
                "one without --queue to replace it"
            )
        start = leader.submit(msg, now, lim)
        self.emit(
            LEADER_PUSH,
            -1,
            f"leader {msg.action}: force {np.round(msg.force, 2).tolist()} N, torque "
            f"{np.round(msg.torque, 2).tolist()} N·m, from t={start:.3f} s"
            + (" (queued)" if msg.queued else ""),
            {
                "action": msg.action,
                "force": msg.force.tolist(),
                "torque": msg.torque.tolist(),
                "point": msg.point.tolist(),
                "frame": msg.frame,
                "start": start,
                "duration": msg.duration if np.isfinite(msg.duration) else None,
                "ramp": msg.ramp,
            },
        )
        return None

    # --- safety --------------------------------------------------------------------------------
    def stop(self, i: int, reason: str) -> bool:
        """Latch robot i into a safe stop (docs/safety.md); False if it was stopped already."""
        if not self.guards.latch(i, self.time, self.tick, reason):
            return False
        self.world.brake(i)
        self.joining[i] = False
        self.emit(STOP, i, f"robot {i} stopped: {reason}", {"reason": reason, "mode": self.stop_mode})
        if self.stop_mode == "release":
            self.world.open_grasp(i)
        self.tau[i] = 0.0  # motors off: the brakes hold the arm
        self.limiter.last[i] = 0.0  # a reset ramps the torque up from here
        self.base_cmd[i] = 0.0
        self.received[i] = False
        return True

    def _no_robot(self, i: int) -> str:
        """The one-line refusal of an operator's command for a robot id out of range."""
        return f"no robot {i} (robots 0 to {self.n - 1})"

    def reset_robot(self, i: int) -> str | None:
        """An operator's reset of robot i's stop; a one-line error if there is nothing to reset."""
        if not 0 <= i < self.n:
            return self._no_robot(i)
        if not self.guards.unlatch(i, self.time, self.tick):
            return f"robot {i} is not stopped"
        self.emit(RESET, i, f"robot {i} reset by the operator")
        return None

    # --- the team: helpers leave and join ------------------------------------------------------
    def release_robot(self, i: int, why: str = "by the operator") -> str | None:
        """Open robot i's grasp: it lets go of the load and leaves the team (its agent sees its
        own grasp open, nothing else). A one-line error if it cannot."""
        if not 0 <= i < self.n:
            return self._no_robot(i)
        if not self.world.grasped(i):
            return f"robot {i} holds nothing to let go of"
        self.world.open_grasp(i)
        self.released[i] += 1
        self.emit(RELEASE, i, f"robot {i} lets go of the load ({why})", {"why": why})
        return None

    def grasp_robot(self, i: int, why: str = "by the operator") -> str | None:
        """Ask robot i to join: if its hand is at its handle (within `world.grasp_reach_m` and
        `grasp_reach_rad`), its grasp closes now; else its sensors show it its handle until its
        own gripper closes there (the agent approaches, tares and closes, agents/membership.py).
        A one-line error if it cannot be asked."""
        if not 0 <= i < self.n:
            return self._no_robot(i)
        if self.world.grasped(i):
            return f"robot {i} holds the load already"
        if self.guards.stopped[i]:
            return f"robot {i} is in a safe stop; reset it first"
        if self._take_hold(i, why) is None:
            return None
        if not self.joining[i]:
            self.joining[i] = True
            dist, _ = self.world.grasp_error(i)
            self.emit(JOIN, i, f"robot {i} is asked to join ({why}); its hand is {100 * dist:.1f} cm away")
        return None

    def _take_hold(self, i: int, why: str) -> str | None:
        """Close robot i's grasp if its hand is at its handle; the one-line reason if not."""
        wc = self.cfg.world
        dist, angle = self.world.grasp_error(i)
        if dist > wc.grasp_reach_m or angle > wc.grasp_reach_rad:
            return (
                f"robot {i}'s hand is {100 * dist:.1f} cm and {math.degrees(angle):.1f}° from its grasp "
                f"(reach {100 * wc.grasp_reach_m:g} cm, {math.degrees(wc.grasp_reach_rad):.1f}°)"
            )
        self.world.close_grasp(i)
        self._stiffening[i] = self.time  # the weld comes in soft and stiffens (`_stiffen`)
        self.joining[i] = False
        self.grasped_again[i] += 1
        self.emit(GRASP, i, f"robot {i} takes hold of the load ({why})", {"why": why, "reach_m": dist})
        return None

    def operator(self, cmd: messages.OperatorCommand) -> str | None:
        """An operator's command (reset, release, grasp); a one-line error if refused."""
        if cmd.action == "release":
            return self.release_robot(cmd.robot)
        if cmd.action == "grasp":
            return self.grasp_robot(cmd.robot)
        return self.reset_robot(cmd.robot)

    @property
    def waiting_for(self) -> np.ndarray:
        """The robots the current tick still waits for: active ones that have not answered."""
        return ~self.received & ~self.guards.stopped

    # --- stepping --------------------------------------------------------------------------------
    def step(self) -> None:
        """Apply the tick's commands and advance 1 ms. A missing command of an active robot
        reuses its last torque (real time only: lockstep waits) and counts toward its watchdog."""
        w = self.world
        missing = self.waiting_for
        if missing.any():
            self.missed += int(missing.sum())
            over = self.guards.tick_missed(missing)
            for i in np.flatnonzero(over) if self.realtime else ():  # lockstep waits instead
                self.stop(int(i), f"{self.guards.missed_ticks_limit} consecutive ticks without a command")
        else:
            self.guards.tick_answered()
        self._apply_commands()
        if w.uniform:
            w.data.ctrl[w.act_ids] = self.tau.ravel()
        else:  # each arm's own joints, gathered into a buffer (no array per tick)
            w.data.ctrl[w.act_ids] = np.take(self.tau, w.joint_flat, out=self._ctrl)
        if w.mobile:
            w.drive_bases(self.base_cmd)
        self.leader.update(self.time)
        self._schedule()
        mujoco.mj_step(w.model, w.data)
        if w.post_geom >= 0:  # the bump's peak, at the tick rate (a sample may fall between)
            self.post_peak = max(self.post_peak, float(np.linalg.norm(w.contact_force())))
        self.received[:] = False
        self.tick += 1
        if self.tick % self.record_every == 0:
            self._record()

    def _apply_commands(self) -> None:
        """The tick's accepted commands, all at once: each robot's largest per-tick change of its
        commanded torque (for the record), the team's torque limiter, the brakes of robots whose
        post-reset ramp reached their command, the bases' own speed limits."""
        rows = self.received
        everyone = bool(rows.all())
        if not everyone and not rows.any():
            return
        raw = self.raw
        if everyone and self._all_answered:  # the usual tick: no masks needed
            np.maximum(self.cmd_step, np.abs(raw - self.raw_prev).max(axis=1), out=self.cmd_step)
            self.raw_prev[:] = raw
        else:
            changed = rows & self.answered
            if changed.any():
                step = np.abs(raw - self.raw_prev).max(axis=1)
                np.maximum(self.cmd_step, step, out=self.cmd_step, where=changed)
            np.copyto(self.raw_prev, raw, where=rows[:, None])
            self.answered |= rows
            self._all_answered = bool(self.answered.all())
        tau = self.limiter(raw.copy(), rows)
        if everyone:
            self.tau[:] = tau
        else:
            np.copyto(self.tau, tau, where=rows[:, None])
        if self.guards.resuming.any():
            for i in np.flatnonzero(rows & self.guards.resuming & (tau == raw).all(axis=1)):
                self.world.release_brake(int(i))  # the post-reset ramp reached the command
                self.guards.resuming[i] = False
        if self.has_base.any():  # the base driver's own speed limits
            based = rows & self.has_base
            v = np.clip(self.raw_base, -self.base_limit, self.base_limit)
            self.base_clamps += int(((v != self.raw_base).any(axis=1) & based).sum())
            np.copyto(self.base_cmd, v, where=based[:, None])
            self.has_base[:] = False

    def _stiffen(self) -> None:
        """A weld that closed again comes in soft: its time constant falls from
        `REGRASP_SOFT_S` to the configured one over `REGRASP_RAMP_S`, geometrically, so what is
        left of the hand's motion relative to its handle (under 1 cm/s, agents/membership.py)
        is taken up over a tenth of a second instead of in one step."""
        if not self._stiffening:
            return
        m, stiff = self.world.model, float(self.cfg.world.weld_solref[0])
        for i, t0 in list(self._stiffening.items()):
            a = min(1.0, (self.time - t0) / REGRASP_RAMP_S)
            m.eq_solref[self.world.grasp_eqs[i], 0] = REGRASP_SOFT_S ** (1.0 - a) * stiff**a
            if a >= 1.0:
                del self._stiffening[i]

    def _schedule(self) -> None:
        """Scripted world events: the grasps close, the support is lowered away."""
        self._stiffen()
        wc, t = self.cfg.world, self.time
        sc = self.cfg.server
        if 0 <= sc.inject_stop_robot < self.n and t >= sc.inject_stop_at_s and not self._injected:
            self._injected = True
            self.stop(sc.inject_stop_robot, "an injected fault (server.inject_stop_robot)")
        if not self._grasps_closed and wc.grasp_close_s <= t:
            self._grasps_closed = True
            self.world.close_grasps()
            self.emit(GRASP, -1, "every grasp closes")
        if 0 <= wc.leave_robot < self.n:
            if not self._left and 0 <= wc.leave_s <= t:
                self._left = True
                err = self.release_robot(wc.leave_robot, "scheduled (world.leave_s)")
                if err:
                    self.emit(RELEASE, wc.leave_robot, f"scheduled release refused: {err}", {"refused": err})
            if not self._joined and 0 <= wc.join_s <= t:
                self._joined = True
                err = self.grasp_robot(wc.leave_robot, "scheduled (world.join_s)")
                if err:
                    self.emit(GRASP, wc.leave_robot, f"scheduled grasp refused: {err}", {"refused": err})
        if wc.support and t >= wc.support_lower_s and self.support_drop < wc.support_drop_m:
            dz = wc.support_speed * self.world.model.opt.timestep
            self.world.lower_support(dz)
            self.support_drop += dz

    def emit(self, kind: str, robot: int, detail: str, data: dict[str, Any] | None = None) -> None:
        """An event at the current sim time, to the sink."""
        if self.sink is not None:
            self.sink.event(Event(self.time, kind, robot, detail, data))

    def _record(self) -> None:
        w = self.world
        pose = w.load_pose()
        if not np.isfinite(pose).all():
            self.nonfinite_state = True
        if self.sink is None:
            return
        self.sink.sample(self.sample(pose))
        self.cmd_step[:] = 0.0

    def sample(self, pose: np.ndarray | None = None) -> Sample:
        """The ground truth now (`Sample`); every array is a copy."""
        w, d = self.world, self.world.data
        points = grasp_points(w)
        wrenches = grasp_wrenches(w, points)
        com = w.load_com()
        return Sample(
            t=self.time,
            load_pose=w.load_pose() if pose is None else pose,
            load_twist=w.load_twist(),
            load_com=com,
            contact_force=w.contact_force(),
            leader_wrench=self.leader.applied.copy(),
            leader_point=self.leader.point(),
            q=w.joint_values(d.qpos, w.qpos_pad),
            dq=w.joint_values(d.qvel, w.dof_pad),
            tau=self.tau.copy(),
            cmd_step=self.cmd_step.copy(),
            ft_world=w.wrist_wrenches(),
            hand_poses=w.hand_poses(),
            base_poses=w.base_poses(),
            grasped=d.eq_active[w.grasp_eqs].astype(bool),
            stopped=self.guards.stopped.copy(),
            status=tuple(self.status),
            grasp_wrenches=wrenches,
            grasp_points=points,
            load_length=self.length,
            qpos=d.qpos.copy(),
            mocap_pos=d.mocap_pos.copy(),
            mocap_quat=d.mocap_quat.copy(),
            joints=() if w.uniform else tuple(self._joints),
        )

    def world_state_message(self, contexts: Sequence[int] = ()) -> bytes:
        """The monitors' ground truth; `contexts` is each robot's context as its telemetry last
        reported it (the server's, from the record's stream)."""
        w = self.world
        return protocol.encode_world_state(
            self.tick,
            self.time,
            w.load_pose(),
            w.load_twist(),
            self.leader.applied,
            w.hand_poses(),
            self.answering(),
            stopped=np.flatnonzero(self.guards.stopped).tolist(),
            contexts=contexts,
            qpos=w.data.qpos,
            mocap_pos=w.data.mocap_pos,
            mocap_quat=w.data.mocap_quat,
            leader_point=self.leader.point(),
        )

    def answering(self, window: int = 100) -> int:
        """Robots whose command for one of the last `window` ticks was accepted."""
        return int((self.last_answer >= self.tick - window).sum()) if self.tick else int(self.received.sum())

    def stats(self) -> dict:
        lim = self.limiter
        clamps = int(lim.limit_clamps.sum() + lim.rate_clamps.sum())
        return (
            {
                "ticks": self.tick,
                "sim_time_s": self.time,
                "missed_commands": self.missed,
                "late_commands": self.late,
                "duplicate_commands": self.duplicates,
                "ignored_while_stopped": self.ignored_while_stopped,
                "releases": self.released.tolist(),
                "grasps": self.grasped_again.tolist(),
                "grips_refused": self.grips_refused.tolist(),
                "clamped_commands": clamps,
                "limit_clamps": int(lim.limit_clamps.sum()),
                "rate_clamps": int(lim.rate_clamps.sum()),
                "base_clamps": self.base_clamps,
                "rejected_messages": dict(self.rejected),
                "leader_errors_total": self.leader.error_count,
                "leader_clamps": self.leader.clamps,
                "leader_peak": list(self.leader.peak),
                "nonfinite_state": self.nonfinite_state,
                "physics_warnings": self.physics_warnings(),
            }
            | self.guards.stats()
            | ({"post_force_peak_n": self.post_peak} if self.world.post_geom >= 0 else {})
        )

    def physics_warnings(self) -> dict:
        """MuJoCo's own counters of diverging states (it resets the state when they occur)."""
        w = self.world.data.warning
        names = {
            "bad_qacc": mujoco.mjtWarning.mjWARN_BADQACC,
            "bad_qvel": mujoco.mjtWarning.mjWARN_BADQVEL,
            "bad_qpos": mujoco.mjtWarning.mjWARN_BADQPOS,
        }
        return {k: int(w[v].number) for k, v in names.items() if w[v].number}


def _load_geometry(world: World) -> tuple[np.ndarray, np.ndarray]:
    """The load's box half-sizes and its CoM, both in the load frame, as the model has them now."""
    return np.asarray(world.layout.load_half_size, float), world.model.body_ipos[world.load_body].copy()


def check_leader_limits(
    msg: messages.LeaderPush, limits: LeaderLimits, world: World | None = None, now: float = 0.0
) -> None:
    """Raise ProtocolError("range") if a leader push could exceed the configured limits at any tick.

    The worst case over the push: the force is at most |force| + |wobble| (each wobble component
    is an amplitude times a sine), and its moment about the CoM at most |torque| + |point − CoM|
    × that force; a rotation of the load changes neither length, as the point and the CoM are
    both fixed in the load frame. With `world`, the point must lie within the load's box plus
    `point_margin_m` and the lever is taken from the load's CoM (without it, from the load
    frame's origin); `start` may be at most `max_lead_s` after `now` (s of sim time)."""
    f, t = float(np.linalg.norm(msg.force)), float(np.linalg.norm(msg.torque))
    wobble = float(np.linalg.norm(msg.wobble))
    force = f + wobble
    if force > limits.max_force:
        what = f"up to {force:.1f} N (force {f:.1f} N + wobble {wobble:.1f} N)" if wobble else f"{f:.1f} N"
        raise wire.ProtocolError("range", f"leader force {what} exceeds the limit of {limits.max_force} N")
    if np.linalg.norm(msg.point) > 10.0:
        raise wire.ProtocolError("range", "leader point is more than 10 m from the load")
    com = np.zeros(3)
    if world is not None:
        half, com = _load_geometry(world)
        if (np.abs(msg.point) > half + limits.point_margin_m).any():
            p, h = (", ".join(f"{v:.3f}" for v in a) for a in (msg.point, half))
            raise wire.ProtocolError(
                "range",
                f"leader point ({p}) m is outside the load (half-sizes {h} m + {limits.point_margin_m} m)",
            )
    lever = float(np.linalg.norm(msg.point - com))
    moment = t + lever * force
    if moment > limits.max_torque:
        what = f"{t:.1f} N·m"
        if lever * force > 0:
            what = f"up to {moment:.1f} N·m about the CoM ({t:.1f} N·m + {lever:.3f} m × {force:.1f} N)"
        raise wire.ProtocolError(
            "range", f"leader torque {what} exceeds the limit of {limits.max_torque} N·m"
        )
    if msg.duration != float("inf") and msg.duration > limits.max_duration:
        raise wire.ProtocolError(
            "range", f"leader duration {msg.duration} s exceeds the limit of {limits.max_duration} s"
        )
    if msg.ramp < limits.min_ramp:
        raise wire.ProtocolError(
            "range", f"leader ramp {msg.ramp} s is below the minimum of {limits.min_ramp} s"
        )
    if msg.start - now > limits.max_lead_s:
        raise wire.ProtocolError(
            "range",
            f"leader start {msg.start} s is more than {limits.max_lead_s} s after the sim time {now:.3f} s",
        )
