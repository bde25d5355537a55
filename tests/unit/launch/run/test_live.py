"""`swarm launch`'s live line (launch/run/live.py): the load's displacement in six dimensions since it
was first seen, each robot's context and the robots in a safe stop."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from launch.run.live import Status, load_displacement
from swarm import protocol


def pose(x: float, y: float, z: float, yaw_deg: float = 0.0, roll_deg: float = 0.0) -> np.ndarray:
    """[position, quaternion wxyz] of a yaw then roll (world axes: R = Rz Rx)."""
    a, b = math.radians(yaw_deg) / 2, math.radians(roll_deg) / 2
    qz = np.array([math.cos(a), 0.0, 0.0, math.sin(a)])
    qx = np.array([math.cos(b), math.sin(b), 0.0, 0.0])
    w1, x1, y1, z1 = qz
    w2, x2, y2, z2 = qx
    q = [w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
         w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2]  # fmt: skip
    return np.array([x, y, z, *q])


def message(load_pose, n=3, stopped=(), contexts=()) -> SimpleNamespace:
    payload = protocol.encode_world_state(
        7, 1.5, load_pose, np.zeros(6), [20.0, 0, 0, 0, 0, 0], np.zeros((n, 7)), n, stopped, contexts
    )
    return SimpleNamespace(payload=SimpleNamespace(to_bytes=lambda: payload))


def test_the_displacement_is_position_and_roll_pitch_yaw_since_the_first_pose():
    d = load_displacement(pose(1.0, 2.0, 0.5), pose(1.012, 1.99, 0.5, yaw_deg=15.0))
    np.testing.assert_allclose(d[:3], [0.012, -0.01, 0.0], atol=1e-12)
    np.testing.assert_allclose(np.degrees(d[3:]), [0.0, 0.0, 15.0], atol=1e-9)
    d = load_displacement(pose(0, 0, 0, yaw_deg=90.0), pose(0, 0, 0, yaw_deg=90.0, roll_deg=20.0))
    np.testing.assert_allclose(
        np.degrees(d[3:]), [0.0, 20.0, 0.0], atol=1e-9
    )  # roll about the load's x, now world y


def test_the_live_line_shows_what_moved_the_contexts_and_the_stopped_robots():
    status = Status()
    assert status.line(3) == "waiting for the world state..."
    status(message(pose(0.0, 0.0, 0.4)))
    status(message(pose(0.025, 0.0, 0.4, yaw_deg=-3.0), stopped=(2,), contexts=(0, 1, -1)))
    line = status.line(3)
    assert "robots 3/3" in line and "leader F=[+20.0 +0.0 +0.0] N" in line
    assert "load moved [+25.0 +0.0 +0.0] mm [+0.0 +0.0 -3.0]°" in line
    assert line.endswith("contexts 0 1 ?  STOPPED 2")
    status(message(pose(0.0, 0.0, 0.4)))  # back where it started; nobody stopped
    assert "load moved [+0.0 +0.0 +0.0] mm" in status.line(3) and "STOPPED" not in status.line(3)
