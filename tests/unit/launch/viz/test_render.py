"""`swarm render`: frame times, the record's timeline, and frames rendered offscreen from
simulated states (arrows, hand colours, cameras). The GL backend's choice is tested in
test_gl_backend.py; the MP4 encoder and the command run ffmpeg, a process: they are tested in
tests/system/test_render.py."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest

from launch.run.inprocess import run_inprocess
from launch.run.record import Record
from launch.scenarios.scenario import load_scenario
from launch.viz import gl_backend as gl
from launch.viz import render as rd
from launch.viz import scene
from physics_server.build import build_world
from swarm import record_format as fmt
from swarm.errors import UsageError

SIZE = (160, 120)


# --- pure helpers ---------------------------------------------------------------------------------
def test_frame_times_one_frame_per_period_and_one_at_each_end():
    assert len(rd.frame_times(0.0, 1.0, 30)) == 31
    assert len(rd.frame_times(0.0, 1.0000000000000007, 30)) == 31  # a record's last sample time
    assert len(rd.frame_times(0.0, 0.999, 30)) == 30
    assert len(rd.frame_times(2.0, 2.0, 30)) == 1
    np.testing.assert_allclose(rd.frame_times(0.5, 0.6, 20), [0.5, 0.55, 0.6])


def test_latest_is_the_sample_at_or_before():
    t = np.array([0.0, 0.01, 0.02])
    assert [rd.latest(t, x) for x in (-1, 0.0, 0.005, 0.01, 0.01 - 1e-12, 0.5)] == [-1, 0, 0, 1, 1, 2]
    assert rd.latest(np.zeros(0), 1.0) == -1


def test_size_and_fps_are_validated_in_one_line():
    assert rd.parse_size("960x540") == (960, 540) and rd.parse_size(" 160X120 ") == (160, 120)
    for bad, words in [
        ("961x540", "even"),
        ("960x541", "960x542"),
        ("0x540", "at most"),
        ("7680x4320", "at most"),
        ("960", "WIDTHxHEIGHT"),
        ("axb", "WIDTHxHEIGHT"),
    ]:
        with pytest.raises(UsageError) as info:
            rd.parse_size(bad)
        assert words in str(info.value) and "\n" not in str(info.value)
    assert rd.check_fps(240) == 240.0 and rd.check_fps(0.5) == 0.5
    for bad in (0, -1, 241, math.nan, math.inf):
        with pytest.raises(UsageError, match="--fps"):
            rd.check_fps(bad)


# --- the record's timeline ------------------------------------------------------------------------------
def _record(messages) -> Record:
    return Record(Path("r.mcap"), {}, messages, {k: len(v) for k, v in messages.items()}, {}, True, 0.0)


def test_timeline_looks_up_the_latest_of_everything():
    rec = _record(
        {
            fmt.MUJOCO: [
                {"t": 0.0, "qpos": [0.0, 0.0], "mocap_pos": [[0, 0, 0]], "mocap_quat": [[1, 0, 0, 0]]},
                {"t": 0.1, "qpos": [1.0, 0.0], "mocap_pos": [[0, 0, -1]], "mocap_quat": [[1, 0, 0, 0]]},
            ],
            fmt.LEADER: [{"t": 0.05, "wrench": [5, 0, 0, 0, 0, 0], "point": [1, 2, 3]}],
            fmt.robot_state(0): [{"t": 0.0, "stopped": False}, {"t": 0.1, "stopped": True}],
            fmt.robot_state(1): [{"t": 0.0, "stopped": False}],
            fmt.EVENTS: [
                {"t": 0.06, "kind": "switch", "robot": 1, "detail": "x", "data": {"source": 0, "target": 1}},
                {"t": 0.08, "kind": "switch", "robot": 0, "detail": "robot 0: context 0 -> 2"},
                {"t": 0.0, "kind": "leader", "robot": -1, "detail": "push"},
            ],
        }
    )
    tl = rd.timeline(rec, 2, nq=2, nmocap=1)
    s = tl.at(0.0)
    assert s.qpos.tolist() == [0, 0] and not s.leader_wrench.any() and s.contexts.tolist() == [0, 0]
    s = tl.at(0.07)
    assert s.qpos.tolist() == [0, 0] and s.leader_wrench[0] == 5 and s.leader_point.tolist() == [1, 2, 3]
    assert s.contexts.tolist() == [0, 1] and s.stopped.tolist() == [False, False]
    s = tl.at(0.1)
    assert s.qpos.tolist() == [1, 0] and s.mocap_pos.tolist() == [[0, 0, -1]]
    assert s.contexts.tolist() == [2, 1] and s.stopped.tolist() == [True, False]
    assert len(list(rd.frames_of(tl, 30))) == 4  # 0, 1/30, 2/30, 3/30 s
    np.testing.assert_allclose(tl.load_path(0), [[0, 0], [1, 0]])


def test_timeline_refuses_another_worlds_record():
    rec = _record({fmt.MUJOCO: [{"t": 0.0, "qpos": [0.0] * 5, "mocap_pos": [], "mocap_quat": []}]})
    with pytest.raises(rd.RenderError, match="5 values.*3"):
        rd.timeline(rec, 1, nq=3, nmocap=0)
    with pytest.raises(rd.RenderError, match="no /mujoco samples"):
        rd.timeline(_record({}), 1, nq=3, nmocap=0)


def test_timeline_of_a_recorded_run_with_a_stop(tmp_path):
    """The record writer's own file (an in-process run): the world rebuilt from its config fits
    its /mujoco samples, and robot 1's injected stop shows from the moment it happens."""
    from launch.run.record import read_record

    sets = ["server.inject_stop_robot=1", "server.inject_stop_at_s=0.2"]
    run_inprocess(load_scenario("hold", robots=2, duration=0.4, sets=sets), record=tmp_path / fmt.RECORD_FILE)
    rec = read_record(tmp_path)
    world = rd.world_of(rec)
    tl = rd.timeline(rec, world.layout.n, world.model.nq, world.model.nmocap)
    assert rd.scenario_name(rec) == "hold" and len(tl.t) == 41
    assert tl.at(0.1).stopped.tolist() == [False, False]
    assert tl.at(0.3).stopped.tolist() == [False, True]
    assert tl.at(0.3).contexts.tolist() == [0, 0]
    np.testing.assert_allclose(tl.at(0.4).qpos, rec.messages[fmt.MUJOCO][-1]["qpos"])


# --- frames -------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def world():
    return build_world(load_scenario("fig5").config)  # four robots on mobile bases, a support


@pytest.fixture(scope="module")
def renderer(world):
    backend = gl._loaded_backend() or os.environ.get("MUJOCO_GL") or "egl"  # no probe: no child here
    try:
        r = rd.Renderer(world, SIZE, backend=backend)
    except gl.NoHeadlessGL as exc:
        pytest.skip(str(exc))
    yield r
    r.close()


def changed(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(H, W) pixels that differ by more than rounding."""
    return np.abs(a.astype(int) - b.astype(int)).max(axis=2) > 8


def test_a_frame_shows_the_world(renderer, world):
    img = renderer.render(scene.snapshot(world))
    assert img.shape == (SIZE[1], SIZE[0], 3) and img.dtype == np.uint8
    assert img.std() > 20  # not blank
    orange = (img[..., 0] > 150) & (img[..., 1] > 70) & (img[..., 1] < 170) & (img[..., 2] < 90)
    assert orange.sum() > 200  # the load is in view


def test_frames_follow_a_simulated_run(renderer):
    """States of an in-process run (agents, leader push): the load moves, the frames differ."""
    scn = load_scenario("hold", robots=2, duration=0.3, sets=["sensors.noise=false"])
    sim, _, _ = run_inprocess(scn)
    world = sim.world
    with rd.Renderer(world, SIZE, backend=renderer.backend) as r:
        start = r.render(scene.snapshot(world))
        world.data.qpos[world.load_qpos : world.load_qpos + 3] += [0.15, 0.1, 0.05]
        for rob in world.robots:
            world.data.qpos[rob.qpos[:4]] += 0.3
        moved = r.render(scene.snapshot(world))
    assert start.std() > 20 and changed(start, moved).sum() > 500


def test_the_leader_force_and_torque_draw_arrows(renderer, world):
    base = scene.snapshot(world)
    point = world.data.xipos[world.load_body]

    def leader(*wrench: float) -> np.ndarray:
        return renderer.render(base._replace(leader_wrench=np.array(wrench), leader_point=point))

    plain = renderer.render(base)
    pushed = leader(40.0, 0, 0, 0, 0, 0)  # its head on the load's -x end, the near one
    twisted = leader(0, 0, 0, 10.0, 0, 0)  # 0.5 m, beyond the +x end
    tiny = leader(1e-3, 0, 0, 0, 0, 0)
    body = np.zeros(plain.shape[:2], bool)
    body[SIZE[1] // 6 :] = True  # below the text overlay
    arrow = changed(plain, pushed) & body
    assert arrow.sum() > 30
    px = pushed[arrow]
    assert (px[:, 0] > 150).mean() > 0.5 and (px[:, 2] < 100).mean() > 0.5  # yellow
    assert (changed(plain, twisted) & body).sum() > 30
    assert not (changed(plain, tiny) & body).any()  # ~0 N: no arrow


def test_a_hand_changes_colour_with_its_context_and_turns_red_when_stopped(renderer, world):
    base = scene.snapshot(world)
    ctx0 = renderer.render(base)
    ctx1 = renderer.render(base._replace(contexts=np.array([1, 0, 0, 0])))
    stop = renderer.render(base._replace(stopped=np.array([False, False, True, False])))
    body = np.zeros(ctx0.shape[:2], bool)
    body[SIZE[1] // 6 : SIZE[1] * 2 // 3] = True  # between the time and the legend
    diff = changed(ctx0, ctx1) & body
    assert diff.sum() > 5
    g = ctx1[diff].astype(int)
    assert (g[:, 1] > g[:, 2]).mean() > 0.8  # blue (context 0) became green (context 1)
    diff = changed(ctx0, stop) & body
    assert diff.sum() > 5
    r = stop[diff].astype(int)
    assert (r[:, 0] > 2 * r[:, 1]).mean() > 0.8  # red


def test_the_time_is_written_on_the_frame(renderer, world):
    a = renderer.render(scene.snapshot(world)._replace(t=0.0))
    b = renderer.render(scene.snapshot(world)._replace(t=12.34))
    rows = np.flatnonzero(changed(a, b).any(axis=1))
    assert len(rows) and rows.max() < SIZE[1] // 4  # only the top-left overlay changed


def test_camera_presets_differ_and_unknown_names_are_refused(renderer, world):
    frames = {}
    for name in scene.PRESETS:
        with rd.Renderer(world, SIZE, camera=name, backend=renderer.backend) as r:
            frames[name] = r.render(scene.snapshot(world))
            assert frames[name].std() > 15
    names = list(frames)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            assert changed(frames[a], frames[b]).mean() > 0.05, (a, b)
    with pytest.raises(UsageError) as info:
        rd.Renderer(world, SIZE, camera="overhead", backend=renderer.backend)
    text = str(info.value)
    assert "'overhead'" in text and "iso, side, front, top" in text and "model cameras: none" in text


def test_odd_sizes_are_refused_before_any_gl(world):
    with pytest.raises(UsageError, match="even"):
        rd.Renderer(world, (161, 120), backend="no such backend")


def test_close_is_idempotent(renderer, world):
    r = rd.Renderer(world, SIZE, backend=renderer.backend)
    r.close()
    r.close()


# --- the command line (no processes: every case fails before the encoder starts) -----------------------
def test_cli_refuses_bad_options_and_missing_runs_in_one_line(tmp_path, capsys):
    from launch import cli, cli_parser
    from swarm.errors import one_line_errors

    def swarm(*argv: str) -> int:  # cli.main without its process-wide setup (logging, runtime)
        args = cli_parser.parser().parse_args(list(argv))
        return one_line_errors("swarm", lambda: cli.COMMANDS[args.command](args))

    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / fmt.RECORD_FILE).write_text("not mcap")
    assert swarm("render", str(tmp_path / "nowhere")) == 2
    assert swarm("render", str(tmp_path)) == 2
    assert swarm("render", str(tmp_path), "--size", "961x540") == 2
    assert swarm("render", str(tmp_path), "--fps", "0") == 2
    assert swarm("render", str(tmp_path / "junk")) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 5 and all(line.startswith("swarm: error: ") for line in err), err
    assert "no run folder" in err[0] and "no record in" in err[1] and "even" in err[2] and "--fps" in err[3]
    assert "not a readable MCAP record" in err[4]
