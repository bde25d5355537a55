"""`swarm render` with its processes: the backend probe (a child interpreter), the MP4 encoder
(ffmpeg), and a recorded in-process run rendered end to end, by `render()` and by the command."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pytest
from conftest import swarm

from launch.run.record import read_record
from launch.viz import gl_backend, video
from launch.viz import render as rd
from swarm import record_format as fmt


def read_mp4(path: Path) -> tuple[tuple[int, int], list[np.ndarray]]:
    """The video's (width, height) and its frames, (H, W, 3) uint8 each."""
    gen = imageio_ffmpeg.read_frames(str(path))
    meta = next(gen)
    w, h = meta["size"]
    return (w, h), [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in gen]


@pytest.fixture(scope="module")
def gl() -> str:
    """A headless backend that works here (probed in children, as `swarm render` does)."""
    for b in gl_backend.BACKENDS:
        if gl_backend.probe_backend(b) is None:
            return b
    pytest.skip("no headless OpenGL here (install libegl1 and libgl1-mesa-dri)")


def test_a_process_that_imported_mujoco_first_still_renders_headless(gl):
    """`import mujoco` with MUJOCO_GL unset binds mujoco.GLContext to GLFW (a display); the
    renderer probes and loads its backend module itself."""
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    code = (
        "import mujoco\n"
        "from launch.viz import render as rd\n"
        "from launch.viz import scene\n"
        "from launch.scenarios.scenario import load_scenario\n"
        "from physics_server.simulation import build_world\n"
        "w = build_world(load_scenario('hold', robots=1).config)\n"
        "with rd.Renderer(w, (64, 48)) as r:\n"
        "    print(r.backend, r.render(scene.snapshot(w)).std() > 10)\n"
    )
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout.split() == [gl, "True"]


def test_mp4_round_trip(tmp_path):
    w, h = 160, 120
    frames = []
    for k in range(12):
        f = np.zeros((h, w, 3), np.uint8)
        f[:, : (k + 1) * 12] = (200, 40, 40)  # a red bar that grows
        frames.append(f)
    path = tmp_path / "bars.mp4"
    assert video.write_mp4(frames, path, fps=30) == 12
    size, back = read_mp4(path)
    assert size == (w, h) and len(back) == 12
    for a, b in zip(frames, back):
        assert np.abs(a.astype(int) - b).mean() < 6  # lossy, but the same picture
    with video.VideoWriter(tmp_path / "bad.mp4", (w, h), 30) as v, pytest.raises(ValueError, match="shape"):
        v.write(np.zeros((h, w + 2, 3), np.uint8))


def test_render_a_recorded_run_one_frame_per_period(gl, recorded, monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", gl)
    fps = 20.0
    res = rd.render(recorded, fps=fps, size=(160, 120))
    assert res.path == recorded / "hold.mp4" and res.path.is_file()
    t = read_record(recorded).series(fmt.MUJOCO, "t")
    expected = math.floor((t[-1] - t[0]) * fps + 1e-6) + 1  # rd.frame_times' rule
    assert res.frames == expected == 21
    assert res.render_fps > 0 and res.frame_ms_p50 > 0
    size, frames = read_mp4(res.path)
    assert size == (160, 120) and len(frames) == expected
    assert max(f.std() for f in frames) > 20
    assert np.abs(frames[0].astype(int) - frames[-1]).max(axis=2).mean() > 0  # the time moved on


def test_swarm_render_command(gl, recorded, tmp_path):
    out = tmp_path / "top.mp4"
    r = swarm(
        "render", str(recorded), "--out", str(out), "--fps", "10", "--size", "320x240", "--camera", "top"
    )
    assert r.returncode == 0, r.stderr
    assert "rendered 11 frames" in r.stderr and str(out) in r.stderr
    size, frames = read_mp4(out)
    assert size == (320, 240) and len(frames) == 11
    r = swarm("render", str(recorded), "--camera", "overhead")
    lines = [ln for ln in (r.stdout + r.stderr).splitlines() if ln.strip()]
    assert r.returncode == 2 and len(lines) == 1 and "iso, side, front, top" in lines[0], lines


@pytest.mark.parametrize("value,needle", [("bogus", "MUJOCO_GL=bogus"), ("wgl", "MUJOCO_GL=wgl")])
def test_a_mujoco_gl_render_cannot_use_is_one_line(recorded, value, needle):
    """mujoco itself fails to import with a bad MUJOCO_GL: still one line, exit 2."""
    env = dict(os.environ, MUJOCO_GL=value)
    p = subprocess.run(
        [sys.executable, "-m", "launch.cli", "render", str(recorded)],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        stdin=subprocess.DEVNULL,
    )
    lines = [ln for ln in (p.stdout + p.stderr).splitlines() if ln.strip()]
    assert p.returncode == 2 and len(lines) == 1 and needle in lines[0], (p.returncode, lines)
