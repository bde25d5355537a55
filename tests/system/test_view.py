"""`swarm view` and `swarm launch --view` on a real world, in a real X server (Xvfb): the window
draws the robots and follows the load, and a drag, sent through the same code path as the
mouse's (the viewer's MjvPerturb), pushes the load the way it was dragged, within the leader's
limits (launch/viz/view.py, docs/view.md)."""

from __future__ import annotations

import shutil
import signal
import struct
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import alive, free_port, read_pids, wait_dead, wait_for

from launch.run.record import read_record
from launch.viz import drag
from swarm import record_format as fmt
from swarm.config import LeaderLimits

pytestmark = pytest.mark.skipif(shutil.which("Xvfb") is None, reason="needs Xvfb (apt install xvfb)")

SCREEN = (1024, 768)


class Display:
    """An Xvfb server on a free display number, its screen mirrored to an XWD file (-fbdir)."""

    def __init__(self, tmp: Path):
        self.fbdir = tmp
        n = next(k for k in range(90, 400) if not Path(f"/tmp/.X11-unix/X{k}").exists()
                 and not Path(f"/tmp/.X{k}-lock").exists())  # fmt: skip
        self.name = f":{n}"
        w, h = SCREEN
        self.proc = subprocess.Popen(
            ["Xvfb", self.name, "-screen", "0", f"{w}x{h}x24", "-fbdir", str(tmp), "-nolisten", "tcp"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        wait_for(lambda: Path(f"/tmp/.X11-unix/X{n}").exists() or self.proc.poll() is not None, 20, "Xvfb")
        assert self.proc.poll() is None, "Xvfb did not start"

    def screenshot(self) -> np.ndarray:
        """The screen now, (H, W, 3) uint8 RGB, from Xvfb's XWD framebuffer file."""
        raw = (self.fbdir / "Xvfb_screen0").read_bytes()
        head = struct.unpack(">25I", raw[:100])
        size, width, height, bytes_per_line, ncolors = head[0], head[4], head[5], head[12], head[19]
        assert head[11] == 32, "expected 32 bits per pixel"
        start = size + 12 * ncolors
        rows = np.frombuffer(raw, np.uint8, bytes_per_line * height, start).reshape(height, bytes_per_line)
        return rows[:, : 4 * width].reshape(height, width, 4)[:, :, 2::-1].copy()  # BGRX → RGB

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()


@pytest.fixture
def display(tmp_path):
    fb = tmp_path / "fb"
    fb.mkdir()
    d = Display(fb)
    yield d
    d.close()


def hand_pixels(rgb: np.ndarray) -> int:
    """Pixels in the colour of context 0's hands (blue, launch/viz/scene.py CONTEXT_RGBA[0])."""
    r, g, b = (rgb[..., k].astype(int) for k in range(3))
    return int(((b > 150) & (b > r + 60) & (b > g + 20)).sum())


def load_centroid(rgb: np.ndarray) -> np.ndarray:
    """The mean pixel (x, y) of the load's orange."""
    r, g, b = (rgb[..., k].astype(int) for k in range(3))
    ys, xs = np.nonzero((r > 150) & (g > 60) & (g < 170) & (b < 90) & (r > g + 50))
    assert len(xs) > 200, f"no load drawn ({len(xs)} orange pixels)"
    return np.array([xs.mean(), ys.mean()])


def log_has(path: Path, needle: str) -> bool:
    return path.is_file() and needle in path.read_text()


def test_the_window_draws_the_team_and_a_drag_pushes_the_load_where_it_was_dragged(
    started, display, tmp_path
):
    out = tmp_path / "world"
    env = {"DISPLAY": display.name}
    launch = started.swarm(
        "launch", "team", "--robots", "2", "--port", str(free_port()), "--out", str(out), "--view",
        out=out, env=env,
    )  # fmt: skip
    viewer_log = out / "logs" / "viewer.log"
    wait_for(
        lambda: log_has(viewer_log, "swarm view: showing world") or launch.poll() is not None, 180, "viewer"
    )
    assert launch.poll() is None, "".join(launch.lines)
    assert any("a viewer opens" in ln for ln in launch.lines)
    pids = read_pids(out)

    # a second viewer, whose "mouse" drags the load 0.25 m along +x, 4 sim s after it starts
    monitor, leader = (str(out / "zenoh" / f"{role}.json5") for role in ("monitor", "leader"))
    dragger = started.swarm(
        "view", "--zenoh-config", monitor, "--leader-config", leader,
        "--synthetic-drag", "0.25", "0", "0", "--drag-at", "4", "--drag-for", "4", "--nice", "0",
        env=env,
    )  # fmt: skip
    wait_for(
        lambda: any("showing world" in ln for ln in dragger.lines) or dragger.poll() is not None, 120, "view"
    )
    assert dragger.poll() is None, "".join(dragger.lines)
    time.sleep(3.0)  # the window is up and drawn (its "LOADING" screen is black and text)
    before = display.screenshot()
    assert before.std() > 20, "a blank screen"
    assert hand_pixels(before) > 50, "no robot hands drawn in their context's colour"
    at_start = load_centroid(before)
    wait_for(lambda: any("synthetic drag ended" in ln for ln in dragger.lines), 120, "the drag")
    time.sleep(2.0)
    after = display.screenshot()
    moved = load_centroid(after) - at_start
    assert np.linalg.norm(moved) > 10, f"the drawn load moved only {moved} px"

    # the world ends: the dragging viewer says so and exits 1; the launch stops its own viewer
    launch.send_signal(signal.SIGINT)
    assert launch.wait(60) == 0, "".join(launch.lines)
    assert dragger.wait(30) == 1
    # the failure table's row for the view (README "Faults and safety"): its exact line, exit 1
    assert "swarm view: the world is gone: no world state for 3 s\n" in dragger.lines, "".join(dragger.lines)
    assert any("pushes" in ln and "closed after" in ln for ln in dragger.lines)
    assert not wait_dead(pids.values()), "a process of the world outlived it"
    assert log_has(viewer_log, "closed after")

    # what the record says: the leader pushed along +x, within its limits, and the load followed
    rec = read_record(out)
    lead = rec.messages[fmt.LEADER]
    force = np.array([m["wrench"][:3] for m in lead])
    t_lead = np.array([m["t"] for m in lead])
    pushing = np.linalg.norm(force, axis=1) > 0.5
    assert pushing.any(), "no push reached the load"
    assert force[pushing, 0].min() > 0 and np.abs(force[pushing, 1:]).max() < 0.2 * force[pushing, 0].max()
    assert np.linalg.norm(force, axis=1).max() <= LeaderLimits().max_force + 1e-9
    loads = rec.messages[fmt.LOAD]
    t = np.array([m["t"] for m in loads])
    pos = np.array([m["pose"][:3] for m in loads])
    t0, t1 = t_lead[pushing][0], t_lead[pushing][-1]
    dx = pos[t <= t1 + 0.5][-1] - pos[t <= t0][-1]
    assert dx[0] > 0.05, f"the load moved {dx} m under a +x drag of 0.25 m"
    assert abs(dx[1]) < 0.3 * dx[0] and abs(dx[2]) < 0.3 * dx[0], dx
    # renewed while the "mouse" held on, released when it let go: pushes for the drag's 4 s
    # (sim time), and no longer than the drag and one push's hold
    assert 3.0 < t1 - t0 < 4.0 + drag.HOLD_S + drag.RELEASE_RAMP_S + 0.1, (t0, t1)
    assert all(not alive(p) for p in (launch.pid, dragger.pid))
