"""The spine: steps the shared world at the 1 ms control period and exchanges plain messages.

Transport-free, so the same code runs under Zenoh (`server.py`) and in-process (tests).
Per tick k: `sensor_messages()` (every robot's, read in one pass), `command(i, payload)` for
each answer (checked and held), `step()` (every held command limited and applied at once, then
`mj_step`).

One file because command intake, stepping and the counters read and write the same per-robot
arrays every tick; what separates cleanly already lives apart (`LeaveJoin`, `CommandWindow`,
`Guards`, the team limiter).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from typing import Any, Protocol

import mujoco
import numpy as np

from physics_server.build import build_world, team_limiter
from physics_server.command_window import Arrival, CommandWindow
from physics_server.course_leader import ExternalCourse
from physics_server.grasp_wrenches import grasp_points, grasp_wrenches
from physics_server.leader import LeaderWrench
from physics_server.leader_limits import check_leader_limits
from physics_server.leave_join import LeaveJoin
from physics_server.safe_stop import Guards
from physics_server.sensors import SensorModel
from physics_server.world import TIMESTEP
from swarm import messages, protocol, wire
from swarm.arms import MAX_JOINTS
from swarm.config import LeaderLimits, SwarmConfig
from swarm.internal_wrench import characteristic_length
from swarm.protocol import SENSOR_ROW
from swarm.record_format import GRASP, LEADER_PUSH, RELEASE, RESET, STOP, Event, Sample


class RecordSink(Protocol):
    """Where the spine's ground truth goes: a record writer, or an in-memory log in tests."""

    def sample(self, s: Sample) -> None: ...

    def event(self, e: Event) -> None: ...


class Simulation(LeaveJoin):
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
        lead = cfg.team
        # the course pushed from outside, at the leader robot's grasp (issue 28's comparison)
        self.course = (
            ExternalCourse(self.world, cfg) if lead.leader == "external" and lead.leader_robot >= 0 else None
        )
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
        self.arrived = -1  # the seq of the last command decoded
        self.ignored_while_stopped = 0
        self.rejected: Counter[str] = Counter()
        self.guards = Guards(self.n, cfg.server.missed_ticks_limit)
        self.window = CommandWindow(
            n=self.n, latency_ticks=cfg.server.latency_ticks, max_age=cfg.server.max_command_age
        )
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

    @property
    def skipped(self) -> int:
        """Lockstep: answers to a tick due that never came (an agent that skipped a reading)."""
        return self.window.skipped

    def command(self, i: int, payload: bytes, source: Any = None) -> bool:
        """Take robot i's command if it may act at this step, hold it for the next if it is
        early (`CommandWindow`), count and drop it otherwise; True if it was accepted. A command
        due at a step is limited and applied there with the team's.

        `source` identifies the sender (its Zenoh entity): the first source whose command is
        accepted owns the robot, and commands from any other are refused (`foreign_source`). A
        wrong tick is `stale`, `late` or `future` (`Arrival`). A fault status or a non-finite
        command latches a safe stop.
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
        self.arrived = msg.seq  # the tick the last decoded command answers (the timing's)
        arrival = self.window.arrival(i, msg.seq, self.tick, bool(self.received[i]), self.realtime)
        if arrival is Arrival.DUPLICATE:  # a repeat answer (a re-offered tick)
            self.duplicates += 1
            return False
        if arrival is Arrival.LATE:
            self.late += 1
            return False
        if arrival is not Arrival.DUE and arrival is not Arrival.EARLY:
            self.rejected[arrival.value] += 1
            return False
        if guards.stopped[i]:  # latched: nothing is applied until an operator resets it
            self.ignored_while_stopped += 1
            return False
        if arrival is Arrival.EARLY:
            self.window.hold_early(i, msg, source)
            return True
        return self._take(i, msg, source)

    def _take(self, i: int, msg: messages.Command, source: Any) -> bool:
        """Robot i's command, due at this step: held for it (False if it reports a fault)."""
        if msg.status == "fault":
            self.stop(i, "the agent reported a fault")
            return False
        self.guards.accepted(i, source)
        self.raw[i, : self._joints[i]] = msg.tau  # limited and applied with the team's at the step
        if msg.base is not None and self.world.mobile:
            self.raw_base[i] = msg.base
            self.has_base[i] = True
        self.received[i] = True
        self.window.seq[i] = msg.seq
        self.status[i] = msg.status
        self.last_answer[i] = self.tick
        if msg.grip is not None:
            self._grip(i, msg.grip)
        return True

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
        self.window.drop(i)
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
        self.window.restart(i, self.tick)
        self.emit(RESET, i, f"robot {i} reset by the operator")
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
        reuses its last torque (real time only: lockstep waits); in real time it counts toward
        its watchdog once its newest command is older than `server.max_command_age`. Afterwards
        the early commands (`CommandWindow`) are due."""
        w = self.world
        held = self.window.count(self.tick, self.received, ~self.guards.stopped, self.realtime)
        missing = held if self.realtime else self.waiting_for  # real time: none young enough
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
        if self.course is not None:
            self.course.update(self.time)
        self._schedule()
        mujoco.mj_step(w.model, w.data)
        if w.post_geoms:  # the bump's peak, at the tick rate (a sample may fall between)
            self.post_peak = max(self.post_peak, float(np.linalg.norm(w.contact_force())))
        # lockstep: a robot's first step's answer is due again at its next
        keep = [i for i in self.window.keep_after_step(self.tick) if self.received[i] and not self.realtime]
        self.received[:] = False
        if keep:
            self.received[keep] = True
        self.tick += 1
        for r, msg, source in self.window.take_early():  # they answer the tick before this one
            if not self.guards.stopped[r]:
                self._take(r, msg, source)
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
            leader_wrench=self._leader_wrench(),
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
            self._leader_wrench(),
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
                "command_ages": self.window.histogram(),
                "skipped_ticks": self.window.skipped,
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
            | ({"post_force_peak_n": self.post_peak} if self.world.post_geoms else {})
            | ({"course": self.course.report()} if self.course is not None else {})
        )

    def _leader_wrench(self) -> np.ndarray:
        """The wrench from outside the team on the load now: the leader's pushes, and the
        external course leader's (about the CoM, world)."""
        w = self.leader.applied.copy()
        return w if self.course is None else w + self.course.applied

    def physics_warnings(self) -> dict:
        """MuJoCo's own counters of diverging states (it resets the state when they occur)."""
        w = self.world.data.warning
        names = {
            "bad_qacc": mujoco.mjtWarning.mjWARN_BADQACC,
            "bad_qvel": mujoco.mjtWarning.mjWARN_BADQVEL,
            "bad_qpos": mujoco.mjtWarning.mjWARN_BADQPOS,
        }
        return {k: int(w[v].number) for k, v in names.items() if w[v].number}
