"""The spine: steps the shared world at the 1 ms control period and exchanges plain messages.

Transport-free, so the same code runs under Zenoh (`server.py`) and in-process (tests).
Per tick k: `sensor_message(i)` for every robot, `command(i, payload)` for each answer, `step()`.
"""

from __future__ import annotations

from collections import Counter

import mujoco
import numpy as np

from physics_server.grasp_wrenches import grasp_points, grasp_wrenches
from physics_server.layout import LAYOUTS
from physics_server.leader import LeaderWrench
from physics_server.recorder import Recorder
from physics_server.sensors import SensorModel
from physics_server.world import TIMESTEP, LoadSpec, World, panda_spec
from swarm import protocol
from swarm.config import LeaderLimits, SwarmConfig
from swarm.safety import TorqueLimiter


def tcp_offset(q: np.ndarray) -> np.ndarray:
    """TCP position in the base frame at configuration q, from MuJoCo's own kinematics."""
    m = panda_spec().compile()
    d = mujoco.MjData(m)
    d.qpos[:7] = q
    mujoco.mj_kinematics(m, d)
    return d.xpos[m.body("panda_hand_tcp").id].copy()


def build_world(cfg: SwarmConfig) -> World:
    q = np.array(cfg.robots.grasp_q)
    tcp = tcp_offset(q)
    team = cfg.robots
    layout = LAYOUTS[team.layout](team.count, q, float(tcp[0]), float(tcp[2]), spacing=team.spacing)
    load = LoadSpec(cfg.load_mass, np.array(cfg.load.com), layout.load_half_size)
    return World(layout, load, cfg.world, cfg.robot)


class Simulation:
    def __init__(self, cfg: SwarmConfig, seed: int = 0):
        """Args:
        cfg: the run's configuration.
        seed: seeds the sensor noise and biases.
        """
        self.cfg = cfg
        self.world = build_world(cfg)
        self.sensors = SensorModel(self.world, cfg.sensors, seed)
        self.leader = LeaderWrench(self.world)
        self.n = self.world.layout.n
        self.limiters = [TorqueLimiter() for _ in range(self.n)]
        self.tau = np.zeros((self.n, 7))  # torque applied at the last step
        self.base_cmd = np.zeros((self.n, 3))  # base velocity setpoints (own frames)
        r = cfg.robot
        self.base_limit = np.array([r.base_max_speed] * 2 + [r.base_max_yaw_rate])
        self.base_clamps = 0
        self.received = np.zeros(self.n, bool)  # answered the current tick
        self.status = ["starting"] * self.n
        self.last_answer = np.full(self.n, -1)  # tick of each robot's latest accepted command
        self.raw_prev = np.zeros((self.n, 7))  # the last command as sent, before limiting
        self.cmd_step = np.zeros(self.n)  # its largest per-tick change since the last record
        self.tick = 0
        self.missed = 0
        self.late = 0
        self.duplicates = 0
        self.rejected: Counter[str] = Counter()
        self.nonfinite_state = False
        self.support_drop = 0.0
        self.record_every = max(1, round(1.0 / (cfg.server.state_rate_hz * TIMESTEP)))
        self.recorder = Recorder()
        self._record()

    @property
    def time(self) -> float:
        return self.world.data.time

    # --- messages --------------------------------------------------------------------------------
    def sensor_message(self, i: int) -> bytes:
        r = self.sensors.read(i)
        return protocol.encode_sensors(
            self.tick,
            self.time,
            r.q,
            r.dq,
            r.tau,
            r.ft,
            r.gravity,
            grasp=self.world.grasped(i),
            base=r.base,
            heading=r.heading,
        )

    def command(self, i: int, payload: bytes) -> bool:
        """Accept robot i's command if it answers the current tick; count and drop it otherwise."""
        try:
            msg = protocol.decode_command(payload)
        except protocol.ProtocolError as exc:
            self.rejected[exc.reason] += 1
            return False
        if not 0 <= i < self.n:
            self.rejected["range"] += 1
            return False
        if msg.seq != self.tick:
            self.late += 1
            return False
        if self.received[i]:  # a repeat answer (the ready phase re-offers tick 0)
            self.duplicates += 1
            return False
        raw = msg.tau
        if self.last_answer[i] >= 0:  # largest per-tick change of a commanded torque
            self.cmd_step[i] = max(self.cmd_step[i], float(np.abs(raw - self.raw_prev[i]).max()))
        self.raw_prev[i] = raw
        self.tau[i] = self.limiters[i](raw.copy())
        if msg.base is not None and self.world.mobile:  # the base driver's own speed limits
            v = np.clip(msg.base, -self.base_limit, self.base_limit)
            self.base_clamps += int(not np.array_equal(v, msg.base))
            self.base_cmd[i] = v
        self.received[i] = True
        self.status[i] = msg.status
        self.last_answer[i] = self.tick
        return True

    def leader_message(self, payload: bytes, limits: LeaderLimits | None = None) -> str | None:
        """Schedule a leader push; returns a one-line error if rejected."""
        try:
            msg = protocol.decode_leader(payload)
            check_leader_limits(msg, self.cfg.leader if limits is None else limits)
        except protocol.ProtocolError as exc:
            self.rejected[exc.reason] += 1
            return str(exc)
        self.leader.submit(msg, self.time)
        return None

    # --- stepping --------------------------------------------------------------------------------
    def step(self) -> None:
        """Apply the tick's commands (a missing one reuses the last torque) and advance 1 ms."""
        w = self.world
        self.missed += int(self.n - self.received.sum())
        w.data.ctrl[w.act_ids] = self.tau.ravel()
        if w.mobile:
            w.drive_bases(self.base_cmd)
        self.leader.update(self.time)
        self._schedule()
        mujoco.mj_step(w.model, w.data)
        self.received[:] = False
        self.tick += 1
        if self.tick % self.record_every == 0:
            self._record()

    def _schedule(self) -> None:
        """Scripted world events: the grasps close, the support is lowered away."""
        wc, t = self.cfg.world, self.time
        if 0 <= wc.grasp_close_s <= t and not self.world.grasped(0):
            self.world.close_grasps()
        if wc.support and t >= wc.support_lower_s and self.support_drop < wc.support_drop_m:
            dz = wc.support_speed * self.world.model.opt.timestep
            self.world.lower_support(dz)
            self.support_drop += dz

    def _record(self) -> None:
        w = self.world
        pose = w.load_pose()
        if not np.isfinite(pose).all():
            self.nonfinite_state = True
        points = grasp_points(w)
        self.recorder.add(
            t=self.time,
            load_pose=pose,
            load_twist=w.load_twist(),
            load_com=w.load_com(),
            leader_wrench=self.leader.applied,
            hand_poses=w.hand_poses(),
            tau=self.tau,
            cmd_step=self.cmd_step,
            ft_world=w.wrist_wrenches(),
            hand_mass=w.hand_mass,
            base_poses=w.base_poses(),
            grasp_wrenches=grasp_wrenches(w, points),
            grasp_points=points,
            load_half_size=w.layout.load_half_size,
        )
        self.cmd_step[:] = 0.0

    def world_state_message(self) -> bytes:
        w = self.world
        return protocol.encode_world_state(
            self.tick,
            self.time,
            w.load_pose(),
            w.load_twist(),
            self.leader.applied,
            w.hand_poses(),
            self.answering(),
        )

    def answering(self, window: int = 100) -> int:
        """Robots whose command for one of the last `window` ticks was accepted."""
        return int((self.last_answer >= self.tick - window).sum()) if self.tick else int(self.received.sum())

    def stats(self) -> dict:
        clamps = sum(lim.limit_clamps + lim.rate_clamps for lim in self.limiters)
        return {
            "ticks": self.tick,
            "sim_time_s": self.time,
            "missed_commands": self.missed,
            "late_commands": self.late,
            "clamped_commands": clamps,
            "limit_clamps": sum(lim.limit_clamps for lim in self.limiters),
            "rate_clamps": sum(lim.rate_clamps for lim in self.limiters),
            "base_clamps": self.base_clamps,
            "rejected_messages": dict(self.rejected),
            "nonfinite_state": self.nonfinite_state,
            "physics_warnings": self.physics_warnings(),
        }

    def physics_warnings(self) -> dict:
        """MuJoCo's own counters of diverging states (it resets the state when they occur)."""
        w = self.world.data.warning
        names = {
            "bad_qacc": mujoco.mjtWarning.mjWARN_BADQACC,
            "bad_qvel": mujoco.mjtWarning.mjWARN_BADQVEL,
            "bad_qpos": mujoco.mjtWarning.mjWARN_BADQPOS,
        }
        return {k: int(w[v].number) for k, v in names.items() if w[v].number}


def check_leader_limits(msg: protocol.LeaderPush, limits: LeaderLimits) -> None:
    """Raise ProtocolError("range") if a leader push exceeds the configured limits."""
    f, t = float(np.linalg.norm(msg.force)), float(np.linalg.norm(msg.torque))
    if f > limits.max_force:
        raise protocol.ProtocolError(
            "range", f"leader force {f:.1f} N exceeds the limit of {limits.max_force} N"
        )
    if t > limits.max_torque:
        raise protocol.ProtocolError(
            "range", f"leader torque {t:.1f} N·m exceeds the limit of {limits.max_torque} N·m"
        )
    if msg.duration != float("inf") and msg.duration > limits.max_duration:
        raise protocol.ProtocolError(
            "range", f"leader duration {msg.duration} s exceeds the limit of {limits.max_duration} s"
        )
    if msg.ramp < limits.min_ramp:
        raise protocol.ProtocolError(
            "range", f"leader ramp {msg.ramp} s is below the minimum of {limits.min_ramp} s"
        )
    if np.linalg.norm(msg.point) > 10.0:
        raise protocol.ProtocolError("range", "leader point is more than 10 m from the load")
