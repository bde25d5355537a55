"""Where the robots stand: the ring and rows layouts, in the world the server builds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from launch.scenarios.scenario import load_scenario
from physics_server.build import tcp_offset
from physics_server.layout import LAYOUTS, ring, rows
from physics_server.simulation import Simulation
from swarm.config import TeamConfig
from swarm.robot_description import NEUTRAL_Q


@pytest.mark.parametrize("n", [1, 2, 3, 5, 8, 16])
def test_rows_layout_puts_robots_facing_each_other_along_a_beam(n):
    scn = load_scenario("carry", robots=n, sets=["robot.mobile=false"])
    sim = Simulation(scn.config)
    bases = sim.world.base_poses()
    assert len(bases) == n
    if n > 1:
        assert {round(b[2], 6) for b in bases} <= {round(math.pi / 2, 6), round(-math.pi / 2, 6)}
        half = sim.world.layout.load_half_size
        assert half[0] >= 0.35 * ((n + 1) // 2) - 1e-9 and abs(half[1] - 0.25) < 1e-9
        xs = sorted(b[0] for b in bases if b[1] < 0)
        assert np.all(np.diff(xs) >= 0.7 - 1e-9)  # bases 0.7 m apart
    # every hand starts welded where it grasps: TCP on the load's edge
    hands = sim.world.hand_poses()[:, :3]
    assert np.all(np.abs(hands[:, 2] - sim.world.layout.load_center[2]) < 1e-6)


@pytest.mark.parametrize("n", [2, 3, 4, 8])
def test_ring_layout_faces_the_centre(n):
    tcp = tcp_offset(NEUTRAL_Q)
    layout = ring(n, NEUTRAL_Q, float(tcp[0]), float(tcp[2]), TeamConfig().spacing)
    assert layout.n == n and LAYOUTS["ring"] is ring and LAYOUTS["rows"] is rows
    for p in layout.placements:
        towards = math.atan2(-p.base_pos[1], -p.base_pos[0])
        assert math.isclose(math.remainder(p.base_yaw - towards, 2 * math.pi), 0.0, abs_tol=1e-9)
    bases = np.array([p.base_pos[:2] for p in layout.placements])
    gaps = np.linalg.norm(bases - np.roll(bases, 1, axis=0), axis=1)
    assert gaps.min() >= 0.7 - 1e-9  # the configured spacing between neighbours


@pytest.mark.parametrize("layout", [ring, rows])
def test_layouts_refuse_bad_team_sizes(layout):
    for n in (0, 17):
        with pytest.raises(ValueError):
            layout(n, NEUTRAL_Q, 0.5, 0.4, TeamConfig().spacing)
