"""launch/viz/drag.py: the drag's spring and its limits, and the pushes it turns into."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from launch.scenarios.scenario import load_scenario
from launch.viz import drag
from physics_server.build import build_world
from swarm import protocol
from swarm.config import LeaderLimits

LIMITS = LeaderLimits()
GAINS = drag.DragGains(stiffness=100.0, torsion=10.0)
TRANSLATE = int(mujoco.mjtPertBit.mjPERT_TRANSLATE)
ROTATE = int(mujoco.mjtPertBit.mjPERT_ROTATE)


@pytest.fixture(scope="module")
def world():
    w = build_world(load_scenario("team").config)
    mujoco.mj_kinematics(w.model, w.data)
    return w


def grab(world, offset=(0.0, 0.0, 0.0), active=TRANSLATE, localpos=None, turn=None):
    """A perturbation of the load as MuJoCo's viewer leaves it mid-drag."""
    p = mujoco.MjvPerturb()
    b = world.load_body
    p.select, p.active = b, active
    p.localpos[:] = world.model.body_ipos[b] if localpos is None else localpos
    p.refpos[:] = world.data.xipos[b] + np.asarray(offset)
    q = world.data.xquat[b].copy()
    if turn is not None:  # (axis, angle): the mouse's orientation, turned from the load's
        dq = np.empty(4)
        mujoco.mju_axisAngle2Quat(dq, np.asarray(turn[0], float), turn[1])
        mujoco.mju_mulQuat(q, dq, world.data.xquat[b].copy())
    p.refquat[:] = q
    return p


def test_a_pull_is_a_spring_from_the_loads_com_to_the_mouse(world):
    d = drag.drag_wrench(world, grab(world, (0.1, -0.05, 0.0)), GAINS, LIMITS)
    assert d is not None and d.scale == 1.0
    np.testing.assert_allclose(d.force, [10.0, -5.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(d.torque, 0.0, atol=1e-12)
    np.testing.assert_allclose(d.at, world.model.body_ipos[world.load_body])


def test_a_twist_is_a_torsion_spring_about_the_mouses_axis(world):
    d = drag.drag_wrench(world, grab(world, active=ROTATE, turn=((0, 0, 1), 0.2)), GAINS, LIMITS)
    assert d is not None
    np.testing.assert_allclose(d.torque, [0.0, 0.0, 2.0], atol=1e-9)  # 10 N·m/rad × 0.2 rad about z
    np.testing.assert_allclose(d.force, 0.0, atol=1e-12)


def test_no_drag_unless_the_mouse_holds_the_load(world):
    p = grab(world, (0.1, 0, 0))
    p.active = 0
    assert drag.drag_wrench(world, p, GAINS, LIMITS) is None
    p = grab(world, (0.1, 0, 0))
    p.select = world.load_body + 1  # a robot's body: not the leader's to push
    assert drag.drag_wrench(world, p, GAINS, LIMITS) is None


def test_a_hard_drag_saturates_at_the_force_limit(world):
    d = drag.drag_wrench(world, grab(world, (5.0, 0, 0)), GAINS, LIMITS)  # 500 N asked
    assert d is not None and d.scale < 1
    assert np.linalg.norm(d.force) == pytest.approx(drag.LIMIT_MARGIN * LIMITS.max_force)
    np.testing.assert_allclose(d.force / np.linalg.norm(d.force), [1, 0, 0], atol=1e-12)  # same direction


def test_a_drag_far_from_the_com_saturates_at_the_moment_limit(world):
    """The server bounds |torque| + lever × |force|: a pull at the beam's end is cut to that."""
    half = np.asarray(world.layout.load_half_size)
    end = world.model.body_ipos[world.load_body] + [half[0], 0, 0]
    d = drag.drag_wrench(world, grab(world, (0, 1.0, 0), localpos=end), GAINS, LIMITS)  # 100 N
    assert d is not None
    lever = np.linalg.norm(d.at - world.model.body_ipos[world.load_body])
    moment = np.linalg.norm(d.torque) + lever * np.linalg.norm(d.force)
    assert lever * 100.0 > LIMITS.max_torque  # it would have exceeded it
    assert moment == pytest.approx(drag.LIMIT_MARGIN * LIMITS.max_torque)


def test_the_grab_point_is_kept_on_the_load(world):
    far = np.array([10.0, -10.0, 10.0])
    d = drag.drag_wrench(world, grab(world, (0.1, 0, 0), localpos=far), GAINS, LIMITS)
    assert d is not None
    bound = np.asarray(world.layout.load_half_size) + LIMITS.point_margin_m
    np.testing.assert_allclose(np.abs(d.at), bound)


class Sent(list):
    def __call__(self, msg: bytes) -> None:
        self.append(protocol.decode_leader(msg))


def pull(fx: float) -> drag.Drag:
    return drag.Drag(np.array([fx, 0.0, 0.0]), np.zeros(3), np.zeros(3), 1.0)


def test_a_drag_is_pushed_renewed_and_released():
    sent = Sent()
    link = drag.LeaderLink(publish=sent, limits=LIMITS)
    assert link.update(pull(10.0), 1.0) == "push"
    first = sent[-1]
    assert first.action == "push" and first.frame == "world" and not first.queued
    np.testing.assert_allclose(first.force, [10, 0, 0])
    assert first.duration == drag.HOLD_S  # a viewer that dies lets go by itself
    # a steady drag is renewed every RENEW_S of sim time, not every frame
    assert link.update(pull(10.0), 1.0 + drag.RENEW_S / 2) is None
    assert link.update(pull(10.0), 1.0 + drag.RENEW_S) == "push"
    # a change beyond CHANGE_N goes out early, though not faster than MIN_GAP_S
    t = 1.0 + drag.RENEW_S
    assert link.update(pull(10.0 + 5 * drag.CHANGE_N), t + drag.MIN_GAP_S / 2) is None
    assert link.update(pull(10.0 + 5 * drag.CHANGE_N), t + drag.MIN_GAP_S) == "push"
    assert link.update(None, 2.0) == "release"
    assert sent[-1].action == "release" and sent[-1].ramp == drag.RELEASE_RAMP_S
    assert link.update(None, 2.1) is None  # released once
    assert (link.pushes, link.releases) == (3, 1)


def test_pushes_stay_within_the_servers_rate_limit():
    """One push per MIN_GAP_S of sim time at most, whatever the frame rate and the drag."""
    sent = Sent()
    link = drag.LeaderLink(publish=sent, limits=LIMITS)
    for k in range(1000):  # 1 s of sim time, a frame per ms, a drag that changes every frame
        link.update(pull(10.0 + 20.0 * (k % 2)), k * 1e-3)
    assert len(sent) <= 1.0 / drag.MIN_GAP_S + 1
    assert len(sent) <= LIMITS.max_rate_hz
