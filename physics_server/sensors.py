"""Each robot's local sensor readings, with seeded Gaussian noise and a constant per-robot bias.

Defaults are Panda-like (documented in README, "Sensor model"):
- joint positions: 1e-5 rad noise (the Panda's encoders resolve far finer than the controller needs);
- joint velocities: 1e-3 rad/s noise (numerically differentiated encoders);
- joint torques: 0.05 N·m noise and a 0.1 N·m bias per joint (strain-gauge joint torque sensors);
- wrist F/T: 0.1 N and 0.005 N·m noise, 0.5 N and 0.02 N·m bias per axis (an ATI Mini45 class
  sensor before taring).
Biases are drawn once per robot from N(0, bias²) with the run's seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from physics_server.world import World


@dataclass(frozen=True)
class SensorNoise:
    q: float = 1e-5
    dq: float = 1e-3
    tau: float = 0.05
    tau_bias: float = 0.1
    force: float = 0.1
    force_bias: float = 0.5
    torque: float = 0.005
    torque_bias: float = 0.02
    base_vel: float = 1e-3   # odometry velocity (m/s, rad/s)
    heading: float = 1e-3    # compass (rad)
    enabled: bool = True


class SensorModel:
    """Reads every robot's sensors from the world into preallocated arrays, adding noise."""

    def __init__(self, world: World, noise: SensorNoise, seed: int):
        self.world, self.noise = world, noise
        n = world.layout.n
        self.rngs = [np.random.default_rng([seed, i]) for i in range(n)]
        bias_std = np.array([noise.tau_bias] * 7 + [noise.force_bias] * 3 + [noise.torque_bias] * 3)
        self.bias = [(rng.normal(size=13) * bias_std if noise.enabled else np.zeros(13))
                     for rng in self.rngs]
        self.std = np.array([noise.q] * 7 + [noise.dq] * 7 + [noise.tau] * 7
                            + [noise.force] * 3 + [noise.torque] * 3)
        g = world.model.opt.gravity
        self._g_world = g / np.linalg.norm(g)
        # per robot: q 7, dq 7, tau 7, ft 6, gravity 3, base odometry 6, heading 1 (+3 spare)
        self.out = np.zeros((n, 40))
        self.start = world.base_poses()  # odometry counts from here
        self.odom_std = np.array([noise.base_vel] * 3 + [noise.heading])

    def read(self, i: int) -> np.ndarray:
        """Robot i's readings as one row [q, dq, tau, ft, gravity, odometry, heading]; a view
        into `self.out`. Odometry is the base's [x, y, yaw] since the start, in its start frame,
        then its [vx, vy, ω] in its own frame (zero for a fixed base); heading is its yaw in
        the shared reference frame (a compass, the paper's assumption 5)."""
        w, r = self.world, self.world.robots[i]
        d = w.data
        row = self.out[i]
        row[0:7] = d.qpos[r.qpos]
        row[7:14] = d.qvel[r.dof]
        row[14:21] = d.qfrc_actuator[r.dof]
        row[21:24] = d.sensordata[r.force_adr:r.force_adr + 3]
        row[24:27] = d.sensordata[r.torque_adr:r.torque_adr + 3]
        base_R = d.xmat[r.base_body].reshape(3, 3)
        row[27:30] = base_R.T @ self._g_world
        if w.mobile:
            self._odometry(i, row)
        else:
            row[36] = self.start[i, 2]
        if self.noise.enabled:
            row[0:27] += self.rngs[i].standard_normal(27) * self.std
            row[14:27] += self.bias[i]
            if w.mobile:
                row[33:37] += self.rngs[i].standard_normal(4) * self.odom_std
        return row

    def _odometry(self, i: int, row: np.ndarray) -> None:
        r, d = self.world.robots[i], self.world.data
        x, y, yaw = d.qpos[r.base_qpos]  # displacement of the base joints from the start
        x0, y0, yaw0 = self.start[i]
        c0, s0 = np.cos(yaw0), np.sin(yaw0)
        vx, vy, wz = d.qvel[r.base_dof]
        c, s = np.cos(yaw), np.sin(yaw)
        row[30:37] = (c0 * x + s0 * y, -s0 * x + c0 * y, yaw - yaw0,
                      c * vx + s * vy, -s * vx + c * vy, wz, yaw)
