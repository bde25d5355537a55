"""Each robot's local sensor readings, with seeded Gaussian noise and a constant per-robot bias.

The figures are Panda-like, defined once in `swarm.config.SensorNoise` and explained in
docs/sensor-model.md. Biases are drawn once per robot from N(0, bias²) with the run's seed.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from physics_server.world import World
from swarm.config import SensorNoise

# One robot's row in the sensor model's buffer: named slices, used only in this module.
_Q, _DQ, _TAU = slice(0, 7), slice(7, 14), slice(14, 21)
_FORCE, _TORQUE, _FT = slice(21, 24), slice(24, 27), slice(21, 27)
_GRAVITY, _BASE, _HEADING = slice(27, 30), slice(30, 36), 36
_NOISY = slice(0, 27)  # q … wrist torque: white noise on each
_BIASED = slice(14, 27)  # joint torques and wrist F/T: a constant bias on each
_ODOMETRY_NOISY = slice(33, 37)  # odometry velocity and heading
_WIDTH = 40  # (3 spare)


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
    """Reads every robot's sensors from the world into preallocated arrays, adding noise."""

    def __init__(self, world: World, noise: SensorNoise, seed: int):
        self.world, self.noise = world, noise
        n = world.layout.n
        self.rngs = [np.random.default_rng([seed, i]) for i in range(n)]
        bias_std = np.array([noise.tau_bias] * 7 + [noise.force_bias] * 3 + [noise.torque_bias] * 3)
        self.bias = [(rng.normal(size=13) * bias_std if noise.enabled else np.zeros(13)) for rng in self.rngs]
        self.std = np.array(
            [noise.q] * 7 + [noise.dq] * 7 + [noise.tau] * 7 + [noise.force] * 3 + [noise.torque] * 3
        )
        g = world.model.opt.gravity
        self._g_world = g / np.linalg.norm(g)
        self.out = np.zeros((n, _WIDTH))
        self.start = world.base_poses()  # odometry counts from here
        self.odom_std = np.array([noise.base_vel] * 3 + [noise.heading])

    def read(self, i: int) -> Readings:
        """Robot i's readings. Odometry is the base's [x, y, yaw] since the start, in its start
        frame, then its [vx, vy, ω] in its own frame (zero for a fixed base); heading is its yaw
        in the shared reference frame (a compass, the paper's assumption 5)."""
        w, r = self.world, self.world.robots[i]
        d = w.data
        row = self.out[i]
        row[_Q] = d.qpos[r.qpos]
        row[_DQ] = d.qvel[r.dof]
        row[_TAU] = d.qfrc_actuator[r.dof]
        row[_FORCE] = d.sensordata[r.force_adr : r.force_adr + 3]
        row[_TORQUE] = d.sensordata[r.torque_adr : r.torque_adr + 3]
        base_R = d.xmat[r.base_body].reshape(3, 3)
        row[_GRAVITY] = base_R.T @ self._g_world
        if w.mobile:
            self._odometry(i, row)
        else:
            row[_HEADING] = self.start[i, 2]
        if self.noise.enabled:
            row[_NOISY] += self.rngs[i].standard_normal(27) * self.std
            row[_BIASED] += self.bias[i]
            if w.mobile:
                row[_ODOMETRY_NOISY] += self.rngs[i].standard_normal(4) * self.odom_std
        return Readings(
            row[_Q], row[_DQ], row[_TAU], row[_FT], row[_GRAVITY], row[_BASE], float(row[_HEADING])
        )

    def _odometry(self, i: int, row: np.ndarray) -> None:
        r, d = self.world.robots[i], self.world.data
        x, y, yaw = d.qpos[r.base_qpos]  # displacement of the base joints from the start
        x0, y0, yaw0 = self.start[i]
        c0, s0 = np.cos(yaw0), np.sin(yaw0)
        vx, vy, wz = d.qvel[r.base_dof]
        c, s = np.cos(yaw), np.sin(yaw)
        row[_BASE.start : _HEADING + 1] = (
            c0 * x + s0 * y,
            -s0 * x + c0 * y,
            yaw - yaw0,
            c * vx + s * vy,
            -s * vx + c * vy,
            wz,
            yaw,
        )
