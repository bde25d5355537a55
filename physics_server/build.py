"""A run's world built from its config (physics_server/world.py): the layout from the Panda's grasp
configuration, every other arm's grasp found by inverse kinematics; and the team's torque limiter."""

from __future__ import annotations

import dataclasses
import functools

import mujoco
import numpy as np

from physics_server.arm_spec import panda_spec
from physics_server.grasp_pose import grasp_pose
from physics_server.layout import LAYOUTS
from physics_server.world import LoadSpec, World
from swarm import arms
from swarm.arms import MAX_JOINTS
from swarm.config import SwarmConfig
from swarm.safety import TeamTorqueLimiter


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
