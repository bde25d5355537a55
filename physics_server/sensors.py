"""Every robot's local sensor readings, with seeded Gaussian noise and a constant per-robot bias.

The figures are Panda-like, defined once in `swarm.config.SensorNoise` and explained in
docs/sensor-model.md. Biases are drawn once per robot from N(0, bias²), each robot from its own
stream of the run's seed. The readings of the whole team are taken in one pass per tick
(`SensorModel.read_all`): a handful of gathers from MuJoCo's arrays, one batched rotation for
gravity and one draw of white noise for every robot, so the cost barely grows with the team.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from physics_server.world import World
from swarm.config import MAX_ROBOTS, SensorNoise
from swarm.protocol import SENSOR_ROW

# One robot's row in the sensor model's buffer: the wire's arrays in the wire's order
# (q, dq, tau, ft, gravity, base: `swarm.protocol.SENSOR_ROW` values), then the heading.
_Q, _DQ, _TAU = slice(0, 7), slice(7, 14), slice(14, 21)
_FORCE, _TORQUE, _FT = slice(21, 24), slice(24, 27), slice(21, 27)
_GRAVITY, _BASE, _HEADING = slice(27, 30), slice(30, 36), 36
_NOISY = slice(0, 27)  # q … wrist torque: white noise on each
_BIASED = slice(14, 27)  # joint torques and wrist F/T: a constant bias on each
_ODOMETRY_NOISY = slice(33, 37)  # odometry velocity and heading
_WIDTH = 40  # (3 spare)
assert _BASE.stop == SENSOR_ROW


class Readings(NamedTuple):
    """One robot's readings (views into the sensor model's buffer, valid until its next read)."""

    q: np.ndarray  # (7,) rad
    dq: np.ndarray  # (7,) rad/s
    tau: np.ndarray  # (7,) N·m
    ft: np.ndarray  # (6,) wrist [force, torque], sensor frame
    gravity: np.ndarray  # (3,) unit gravity direction, base frame
    base: np.ndarray  # (6,) odometry [x, y, yaw] in the start frame, [vx, vy, ω] own frame
    heading: float  # rad: the base's yaw in the shared frame (compass)


class SensorModel:
    """Reads every robot's sensors from the world into one preallocated array, adding noise."""

    def __init__(self, world: World, noise: SensorNoise, seed: int):
        """Args:
        world: the shared world.
        noise: the noise figures (`enabled` false: the readings are the truth).
        seed: the run's seed. Robot i's bias comes from the stream [seed, i]; the white noise of
            the whole team from one stream [seed, MAX_ROBOTS], one draw per read.
        """
        self.world, self.noise = world, noise
        n = self.n = world.layout.n
        robots = world.robots
        bias_std = np.array([noise.tau_bias] * 7 + [noise.force_bias] * 3 + [noise.torque_bias] * 3)
        self.bias = np.zeros((n, 13))
        if noise.enabled:
            for i in range(n):
                self.bias[i] = np.random.default_rng([seed, i]).normal(size=13) * bias_std
        self.rng = np.random.default_rng([seed, MAX_ROBOTS])
        std = np.array(
            [noise.q] * 7 + [noise.dq] * 7 + [noise.tau] * 7 + [noise.force] * 3 + [noise.torque] * 3
        )
        self.odom_std = np.array([noise.base_vel] * 3 + [noise.heading])
        self.mobile = world.mobile
        # the white noise's scale per column of a draw, and the constant offset of each row
        self.std = np.concatenate([std, self.odom_std]) if self.mobile else std
        self.offset = np.zeros((n, 27))
        self.offset[:, _BIASED] = self.bias
        g = world.model.opt.gravity
        self._g_world = g / np.linalg.norm(g)
        self.qpos = world.qpos_pad  # (n, 7) addresses (a 6-joint arm's last repeats its 6th)
        self.dof = world.dof_pad
        self.ft = np.array(  # (n, 6): wrist force then torque
            [np.r_[r.force_adr : r.force_adr + 3, r.torque_adr : r.torque_adr + 3] for r in robots]
        )
        self.base_body = np.array([r.base_body for r in robots])
        self.out = np.zeros((n, _WIDTH))
        self.start = world.base_poses()  # odometry counts from here
        self.out[:, _HEADING] = self.start[:, 2]
        if self.mobile:
            self.base_qpos = np.array([r.base_qpos for r in robots])  # (n, 3)
            self.base_dof = np.array([r.base_dof for r in robots])
            yaw0 = self.start[:, 2]
            self._c0, self._s0 = np.cos(yaw0), np.sin(yaw0)

    def read_all(self) -> np.ndarray:
        """Every robot's readings now: (n, 40), row i robot i's, columns q, dq, tau (0:21), ft
        (21:27, wrist [force, torque], sensor frame), gravity (27:30, unit, base frame), base
        (30:36, odometry: [x, y, yaw] since the start in its start frame, then [vx, vy, ω] in
        its own frame, zero for a fixed base), heading (36, rad: the base's yaw in the shared
        frame, a compass, the paper's assumption 5). The array is reused by the next read."""
        d, out = self.world.data, self.out
        out[:, _Q] = d.qpos[self.qpos]
        out[:, _DQ] = d.qvel[self.dof]
        out[:, _TAU] = d.qfrc_actuator[self.dof]
        out[:, _FT] = d.sensordata[self.ft]
        base_R = d.xmat[self.base_body].reshape(-1, 3, 3)
        out[:, _GRAVITY] = self._g_world @ base_R  # row i: base_R_iᵀ g
        if self.mobile:
            self._odometry(out)
        if self.noise.enabled:
            white = self.rng.standard_normal((self.n, len(self.std))) * self.std
            out[:, _NOISY] += white[:, :27] + self.offset
            if self.mobile:
                out[:, _ODOMETRY_NOISY] += white[:, 27:]
        return out

    def readings(self, i: int) -> Readings:
        """Robot i's readings from the last `read_all` (named views into its row)."""
        row = self.out[i]
        return Readings(
            row[_Q], row[_DQ], row[_TAU], row[_FT], row[_GRAVITY], row[_BASE], float(row[_HEADING])
        )

    def _odometry(self, out: np.ndarray) -> None:
        d = self.world.data
        q, v = d.qpos[self.base_qpos], d.qvel[self.base_dof]  # (n, 3): displacements from the start
        x, y, yaw = q[:, 0], q[:, 1], q[:, 2]
        vx, vy = v[:, 0], v[:, 1]
        c0, s0 = self._c0, self._s0
        c, s = np.cos(yaw), np.sin(yaw)
        out[:, 30] = c0 * x + s0 * y
        out[:, 31] = -s0 * x + c0 * y
        out[:, 32] = yaw - self.start[:, 2]
        out[:, 33] = c * vx + s * vy
        out[:, 34] = -s * vx + c * vy
        out[:, 35] = v[:, 2]
        out[:, _HEADING] = yaw
