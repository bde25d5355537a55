"""Where the robots stand and what they hold: base poses, grasp configuration and load geometry.

Two layouts: `ring` (robots on a circle around a square plate) and `rows` (two rows facing each
other across a beam). The load grows with the team; its mass is set by the scenario.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from swarm.config import MAX_ROBOTS

# The TCP's reach and height at the grasp pose come from the URDF (`build.tcp_offset`); the
# spacing between bases is `robots.spacing` (swarm.config.TeamConfig).
MIN_BASE_RADIUS = 0.6  # m from the load centre to a base
PLATE_THICKNESS = 0.04  # m
SINGLE_BOX = (0.08, 0.08, 0.05)  # half-sizes of the box one robot holds (m)
BEAM_HALF_WIDTH = 0.25  # m: half the width of the beam two rows of robots carry
BEAM_THICKNESS = 0.06  # m


@dataclass(frozen=True)
class Placement:
    """One robot's base in the world (planar pose), its arm and its joint configuration at the
    grasp."""

    base_pos: np.ndarray  # (3,) world
    base_yaw: float  # rad, about world z
    q_grasp: np.ndarray  # (n,) its arm's joints
    model: str = "panda"  # its arm (swarm/arms.py)


@dataclass(frozen=True)
class Layout:
    placements: tuple[Placement, ...]
    load_center: np.ndarray  # (3,) world position of the load frame's origin
    load_half_size: np.ndarray  # (3,) box half-sizes

    @property
    def n(self) -> int:
        return len(self.placements)


def ring(n: int, q_grasp: np.ndarray, tcp_reach: float, tcp_height: float, spacing: float) -> Layout:
    """n robots evenly spaced on a circle, each facing the centre, gripping a square plate.

    With one robot the load is a small box held at its centre.
    """
    if not 1 <= n <= MAX_ROBOTS:
        raise ValueError(f"robots must be between 1 and {MAX_ROBOTS}, got {n}")
    q = np.asarray(q_grasp, dtype=float)
    if n == 1:
        center = np.array([tcp_reach, 0.0, tcp_height])
        return Layout((Placement(np.zeros(3), 0.0, q),), center, np.array(SINGLE_BOX))
    base_r = max(MIN_BASE_RADIUS, spacing / (2 * math.sin(math.pi / n)), tcp_reach + 0.15)
    grasp_r = base_r - tcp_reach
    placements = []
    for i in range(n):
        theta = 2 * math.pi * i / n
        pos = np.array([base_r * math.cos(theta), base_r * math.sin(theta), 0.0])
        placements.append(Placement(pos, theta + math.pi, q))  # facing the centre
    half = np.array([grasp_r, grasp_r, PLATE_THICKNESS / 2])
    return Layout(tuple(placements), np.array([0.0, 0.0, tcp_height]), half)


def rows(n: int, q_grasp: np.ndarray, tcp_reach: float, tcp_height: float, spacing: float) -> Layout:
    """Two rows facing each other across a beam (or table) whose long axis is world x.

    ⌈n/2⌉ robots stand on the −y side facing +y (heading +90°), the rest on the +y side facing
    −y (heading −90°), `spacing` apart along x; the beam is as long as the longer row and
    2·`BEAM_HALF_WIDTH` wide, each hand gripping its long edge. One robot holds a small box.
    """
    if not 1 <= n <= MAX_ROBOTS:
        raise ValueError(f"robots must be between 1 and {MAX_ROBOTS}, got {n}")
    q = np.asarray(q_grasp, dtype=float)
    if n == 1:
        return ring(1, q, tcp_reach, tcp_height, spacing)
    base_y = BEAM_HALF_WIDTH + tcp_reach
    placements = []
    for side, count, yaw in ((-1.0, (n + 1) // 2, math.pi / 2), (1.0, n // 2, -math.pi / 2)):
        for k in range(count):
            x = (k - (count - 1) / 2) * spacing
            placements.append(Placement(np.array([x, side * base_y, 0.0]), yaw, q))
    length = spacing * ((n + 1) // 2)
    half = np.array([length / 2, BEAM_HALF_WIDTH, BEAM_THICKNESS / 2])
    return Layout(tuple(placements), np.array([0.0, 0.0, tcp_height]), half)


LAYOUTS = {"ring": ring, "rows": rows}
