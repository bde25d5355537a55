"""LeaderWrench on a real one-robot world: ramps, torque of an off-CoM push, frames, release."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from launch.scenarios.scenario import load_scenario
from physics_server.build import build_world
from physics_server.leader import LeaderWrench
from swarm import messages, protocol

DT = 0.001
COM = (0.02, -0.01, 0.005)


def make_world(com=(0.0, 0.0, 0.0)):
    sets = [f"load.com={','.join(str(c) for c in com)}"]
    return build_world(load_scenario("hold", robots=1, sets=sets).config)


def leader_msg(**kw) -> messages.LeaderPush:
    """A leader message as the server gets it: encoded and decoded through the protocol."""
    return protocol.decode_leader(protocol.encode_leader(**kw))


def wrench_at(lw: LeaderWrench, t: float) -> np.ndarray:
    lw.update(t)
    np.testing.assert_array_equal(lw.world.data.xfrc_applied[lw.world.load_body], lw.applied)
    return lw.applied.copy()


def run_ticks(lw: LeaderWrench, t_from: float, t_to: float) -> tuple[np.ndarray, np.ndarray]:
    """Times and applied wrenches for 1 ms ticks in [t_from, t_to)."""
    ts = t_from + DT * np.arange(round((t_to - t_from) / DT))
    return ts, np.array([wrench_at(lw, t) for t in ts])


def wrench(force, torque=(0.0, 0.0, 0.0)) -> np.ndarray:
    return np.concatenate([np.asarray(force, float), np.asarray(torque, float)])


def rotate(quat, v) -> np.ndarray:
    out = np.empty(3)
    mujoco.mju_rotVecQuat(out, np.asarray(v, float), np.asarray(quat, float))
    return out


@pytest.fixture
def world():
    return make_world()


def test_push_ramps_holds_and_releases(world):
    F = np.array([12.0, -6.0, 3.0])
    lw = LeaderWrench(world)
    lw.submit(leader_msg(force=F, ramp=0.1, duration=0.4), now=0.0)
    full = wrench(F)
    expected = [
        (0.0, 0.0),
        (0.025, 0.25),
        (0.05, 0.5),
        (0.1, 1.0),
        (0.3, 1.0),  # ramp up, hold
        (0.4, 1.0),
        (0.425, 0.75),
        (0.45, 0.5),
        (0.475, 0.25),
    ]  # ramp down
    for t, s in expected:
        np.testing.assert_allclose(wrench_at(lw, t), s * full, atol=1e-9, err_msg=f"t={t}")
    assert lw.push is not None
    np.testing.assert_allclose(wrench_at(lw, 0.5), np.zeros(6), atol=1e-12)
    np.testing.assert_array_equal(wrench_at(lw, 0.5 + DT), np.zeros(6))
    assert lw.push is None and lw.pending == []  # finished: nothing active or scheduled
    np.testing.assert_array_equal(wrench_at(lw, 0.7), np.zeros(6))


def test_push_without_release_stays_at_full_force(world):
    F = np.array([0.0, 20.0, 0.0])
    lw = LeaderWrench(world)
    lw.submit(leader_msg(force=F, ramp=0.05), now=0.0)  # duration inf: until released
    for t in (0.05, 1.0, 100.0):
        np.testing.assert_allclose(wrench_at(lw, t), wrench(F), atol=1e-12)
    assert lw.push is not None


def test_off_com_force_adds_torque():
    world = make_world(COM)
    d, b = world.data, world.load_body
    np.testing.assert_allclose(d.xipos[b] - d.xpos[b], COM, atol=1e-12)
    F, T, p = np.array([5.0, 10.0, -20.0]), np.array([0.1, 0.2, 0.3]), np.array([0.08, 0.03, -0.05])
    lw = LeaderWrench(world)
    lw.submit(leader_msg(force=F, torque=T, point=p, ramp=0.01), now=0.0)
    w = wrench_at(lw, 0.02)
    R = d.xmat[b].reshape(3, 3)
    point_world = d.xpos[b] + R @ p
    np.testing.assert_allclose(w[:3], F, atol=1e-12)
    np.testing.assert_allclose(w[3:], T + np.cross(point_world - d.xipos[b], F), atol=1e-12)
    # at reset the load is not rotated, so this is (p - c) × F with the configured numbers
    np.testing.assert_allclose(w[3:], T + np.cross(p - np.array(COM), F), atol=1e-12)
    assert np.linalg.norm(w[3:] - T) > 0.5


def test_push_at_the_com_adds_no_torque():
    world = make_world(COM)
    F = np.array([3.0, -4.0, 5.0])
    lw = LeaderWrench(world)
    lw.submit(leader_msg(force=F, point=COM, ramp=0.01), now=0.0)
    np.testing.assert_allclose(wrench_at(lw, 0.02), wrench(F), atol=1e-12)


def test_load_frame_rotates_force_torque_and_point():
    world = make_world(COM)
    d, m, b = world.data, world.model, world.load_body
    axis = np.array([1.0, 2.0, 3.0]) / math.sqrt(14.0)
    angle = 0.7
    quat = np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])
    d.qpos[world.load_qpos + 3 : world.load_qpos + 7] = quat
    mujoco.mj_kinematics(m, d)
    F, T, p = np.array([10.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]), np.array([0.05, 0.02, 0.0])

    lw = LeaderWrench(world)
    lw.submit(leader_msg(force=F, torque=T, point=p, frame="load", ramp=0.01), now=0.0)
    w = wrench_at(lw, 0.02)
    f_world = rotate(quat, F)
    np.testing.assert_allclose(w[:3], f_world, atol=1e-12)
    lever = d.xpos[b] + rotate(quat, p) - d.xipos[b]
    np.testing.assert_allclose(lever, rotate(quat, p - np.array(COM)), atol=1e-12)
    np.testing.assert_allclose(w[3:], rotate(quat, T) + np.cross(lever, f_world), atol=1e-12)
    assert np.linalg.norm(w[:3] - F) > 1.0  # the rotation really changed the force

    world_lw = LeaderWrench(world)  # the same push in the world frame is not rotated
    world_lw.submit(leader_msg(force=F, frame="world", ramp=0.01), now=0.0)
    np.testing.assert_allclose(wrench_at(world_lw, 0.02)[:3], F, atol=1e-12)


def test_release_during_push_ramps_down_without_step(world):
    F = np.array([30.0, 0.0, 40.0])  # |F| = 50 N
    push_ramp, release_ramp, t_release = 0.05, 0.1, 0.03
    lw = LeaderWrench(world)
    lw.submit(leader_msg(force=F, ramp=push_ramp), now=0.0)
    _, before = run_ticks(lw, 0.0, t_release)
    lw.submit(leader_msg(kind="release", ramp=release_ramp), now=t_release)
    ts, after = run_ticks(lw, t_release, 0.2)

    np.testing.assert_allclose(before[-1], (t_release - DT) / push_ramp * wrench(F), atol=1e-9)
    np.testing.assert_allclose(after[0], before[-1], atol=1e-12)  # the release starts from here
    steps = np.linalg.norm(np.diff(np.vstack([before[-1:], after]), axis=0), axis=1)
    assert steps.max() <= np.linalg.norm(F) * DT / release_ramp + 1e-9
    half = int(np.argmin(np.abs(ts - (t_release + release_ramp / 2))))
    np.testing.assert_allclose(after[half], 0.5 * before[-1], atol=1e-9)
    done = ts >= t_release + release_ramp - 1e-9
    np.testing.assert_allclose(after[done], 0.0, atol=1e-12)
    assert np.linalg.norm(after[~done], axis=1).min() > 0.0
    assert lw.pending == []


def test_new_push_blends_from_current_wrench(world):
    F1, F2, ramp = np.array([20.0, 0.0, 0.0]), np.array([0.0, -20.0, 0.0]), 0.05
    lw = LeaderWrench(world)
    lw.submit(leader_msg(force=F1, ramp=ramp), now=0.0)
    _, first = run_ticks(lw, 0.0, 0.1)
    lw.submit(leader_msg(force=F2, ramp=ramp), now=0.1)
    _, second = run_ticks(lw, 0.1, 0.2)
    allw = np.vstack([first, second])
    steps = np.linalg.norm(np.diff(allw, axis=0), axis=1)
    assert steps.max() <= np.linalg.norm(F1 - F2) * DT / ramp + 1e-9
    np.testing.assert_allclose(second[-1], wrench(F2), atol=1e-12)


def test_scheduled_push_waits_for_its_start(world):
    F = np.array([0.0, 0.0, 15.0])
    lw = LeaderWrench(world)
    lw.submit(leader_msg(force=F, ramp=0.02, duration=0.1, start=0.25), now=0.0)
    for t in (0.0, 0.1, 0.2, 0.249):
        np.testing.assert_array_equal(wrench_at(lw, t), np.zeros(6))
        assert lw.push is None and len(lw.pending) == 1  # scheduled, not yet applied
    np.testing.assert_allclose(wrench_at(lw, 0.25), np.zeros(6), atol=1e-12)  # onset
    np.testing.assert_allclose(wrench_at(lw, 0.26), 0.5 * wrench(F), atol=1e-9)
    np.testing.assert_allclose(wrench_at(lw, 0.3), wrench(F), atol=1e-9)
    assert lw.t0 == 0.25


def test_start_in_the_past_begins_now(world):
    lw = LeaderWrench(world)
    lw.submit(leader_msg(force=(1.0, 0.0, 0.0), start=0.1), now=0.5)
    assert lw.pending[0].start == 0.5
    np.testing.assert_array_equal(wrench_at(lw, 0.4), np.zeros(6))


def test_short_push_never_steps():
    """leader.py: a push whose duration is shorter than its ramp jumps to full force at `duration`."""
    lw = LeaderWrench(build_world(load_scenario("hold", robots=1).config))
    F, ramp = np.array([10.0, 0.0, 0.0]), 0.05
    lw.submit(protocol.decode_leader(protocol.encode_leader(force=F, duration=0.01, ramp=ramp)), 0.0)
    prev, steps = np.zeros(6), []
    for k in range(100):
        lw.update(k * 1e-3)
        steps.append(np.linalg.norm(lw.applied - prev))
        prev = lw.applied.copy()
    assert max(steps) <= np.linalg.norm(F) * 1e-3 / ramp + 1e-9  # 0.2 N; actual 8.2 N at t=0.01


def test_submit_keeps_the_message_and_orders_by_start(world):
    lw = LeaderWrench(world)
    late, early = leader_msg(force=(1.0, 0.0, 0.0), start=0.3), leader_msg(force=(2.0, 0.0, 0.0), start=0.2)
    lw.submit(late, now=0.0)
    lw.submit(early, now=0.0)
    assert [m.start for m in lw.pending] == [0.2, 0.3]
    assert all(isinstance(m, messages.LeaderPush) for m in lw.pending)
    np.testing.assert_array_equal(lw.pending[0].force, [2.0, 0.0, 0.0])
    assert late.start == 0.3  # submitted records are not changed in place


def test_a_new_push_replaces_the_current_one_by_default_and_a_queued_one_waits(world):
    """By default a push takes over when it arrives (blending from what is applied); a queued
    push begins when everything scheduled before it has ended, so a 2 s push is held for 2 s."""
    F1, F2, ramp = np.array([20.0, 0.0, 0.0]), np.array([0.0, 15.0, 0.0]), 0.05
    lw = LeaderWrench(world)
    lw.submit(leader_msg(force=F1, ramp=ramp, duration=2.0), now=0.0)
    run_ticks(lw, 0.0, 0.3)
    assert lw.submit(leader_msg(force=F2, ramp=ramp, duration=0.5), now=0.3) == 0.3  # replaces
    np.testing.assert_allclose(run_ticks(lw, 0.3, 0.4)[1][-1], wrench(F2), atol=1e-9)

    lw = LeaderWrench(world)
    lw.submit(leader_msg(force=F1, ramp=ramp, duration=2.0), now=0.0)
    run_ticks(lw, 0.0, 0.3)
    start = lw.submit(leader_msg(force=F2, ramp=ramp, duration=0.5, queued=True), now=0.3)
    assert start == pytest.approx(2.0)  # the first one's onset plus its duration
    ts, w = run_ticks(lw, 0.3, 2.6)
    held = (ts >= 0.3) & (ts < 2.0)
    np.testing.assert_allclose(w[held], np.tile(wrench(F1), (held.sum(), 1)), atol=1e-9)  # F1 kept
    np.testing.assert_allclose(w[ts >= 2.0 + ramp][0], wrench(F2), atol=1e-9)  # then F2 took over
    third = lw.submit(leader_msg(force=F1, ramp=ramp, duration=0.2, queued=True), now=2.6)
    assert third == pytest.approx(2.6)  # behind the second, which is over: at once


def test_nothing_can_be_queued_behind_a_push_without_end():
    from physics_server.simulation import Simulation

    sim = Simulation(load_scenario("hold", robots=1).config)
    assert sim.leader_message(protocol.encode_leader(force=(10.0, 0, 0))) is None  # until released
    err = sim.leader_message(protocol.encode_leader(force=(0, 10.0, 0), duration=1.0, queued=True))
    assert err is not None and err.startswith("leader push refused: queued behind a push with no end")
    assert sim.rejected["range"] == 1 and len(sim.leader.pending) == 1
