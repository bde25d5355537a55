"""`swarm render RUN_DIR`: a video of a run, replayed from its record (DIR/record.mcap).

The world is rebuilt from the record's resolved config (`config` metadata) and posed at each
frame from the latest /mujoco sample at or before the frame's sim time, so any run renders
after the fact, from its record alone, with no physics stepped. Each frame shows the leader's
wrench as arrows at its point and the load's CoM, each robot's context as the colour of its
hand (red once it is stopped), and the sim time (docs/render.md).

The headless OpenGL backend is chosen and opened by launch/viz/gl_backend.py, what a frame shows
besides the world (arrows, colours, text, cameras) is in launch/viz/scene.py, and the MP4 is
encoded by launch/viz/video.py.

Heavy modules (mujoco, the world, the record reader, the encoder) are imported where they are
used: `swarm --help` and the other subcommands build this module's parser too.
"""

from __future__ import annotations

import argparse
import logging
import math
import re
import time
from collections.abc import Iterator
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from launch.viz import gl_backend as gl
from launch.viz import scene
from launch.viz.video import VideoWriter, check_size
from swarm import record_format as fmt
from swarm.errors import SwarmError, UsageError

if TYPE_CHECKING:
    from launch.run.record import Record
    from physics_server.world import World

log = logging.getLogger("swarm")

DEFAULT_SIZE = (960, 540)  # px (width, height)
MAX_FPS = 240.0
PROGRESS_EVERY_S = 10.0  # wall s between progress lines of a long render
TIME_EPS = 1e-9  # s: a sample at a frame's time (to rounding) belongs to that frame
RENDERED = "swarm: rendered %d frames in %.1f s (%.1f frames/s; %.1f ms per frame p50, %.1f p99) to %s"


class RenderError(SwarmError):
    """A record that cannot be rendered (it has no config or no /mujoco samples, or another
    version's world)."""


class RenderResult(NamedTuple):
    """Attributes:
    path: the MP4 written.
    frames: frames in it.
    seconds: wall-clock time the render took (s), from the record read to the file closed.
    render_fps: frames per wall-clock second, over the whole render.
    frame_ms_p50: median time to pose, render and read back one frame (ms), encoding excluded.
    frame_ms_p99: its 99th percentile (ms).
    """

    path: Path
    frames: int
    seconds: float
    render_fps: float
    frame_ms_p50: float = math.nan
    frame_ms_p99: float = math.nan


# --- small pure helpers ---------------------------------------------------------------------------
def frame_times(t0: float, t1: float, fps: float) -> np.ndarray:
    """The output frames' sim times (s): t0 + k/fps for k = 0 … ⌊(t1 − t0)·fps⌋, so a record
    spanning D s gives ⌊D·fps⌋ + 1 frames (a frame at each end when D·fps is whole)."""
    n = math.floor(max(0.0, t1 - t0) * fps + 1e-6) + 1
    return t0 + np.arange(n) / fps


def latest(times: np.ndarray, t: float) -> int:
    """Index of the latest of the sorted `times` at or before `t` (to TIME_EPS); −1 if none."""
    return int(np.searchsorted(times, t + TIME_EPS, side="right")) - 1


def parse_size(text: str) -> tuple[int, int]:
    """`WxH` → (width, height) px; refused (UsageError) unless both are even (H.264 in yuv420p
    needs it: an odd size is refused, not rounded, so the file is the size asked for), at least
    MIN_SIDE and at most MAX_SIZE."""
    m = re.fullmatch(r"\s*(\d+)\s*[xX×]\s*(\d+)\s*", text)
    if m is None:
        raise UsageError(f"--size {text!r}: expected WIDTHxHEIGHT in pixels, e.g. 960x540")
    return check_size((int(m.group(1)), int(m.group(2))))


def check_fps(fps: float) -> float:
    if not (math.isfinite(fps) and 0 < fps <= MAX_FPS):
        raise UsageError(f"--fps must be above 0 and at most {MAX_FPS:g}, got {fps}")
    return float(fps)


# --- the renderer ---------------------------------------------------------------------------------
class Renderer:
    """Turns FrameStates of one world into RGB frames, reusing one GL context and scene.

    The renderer owns `world`'s model and data: it poses them, recolours the hands and grows
    the offscreen buffer. Render-only changes to the model: the floor sits just below the mobile
    bases' boxes (in the physics their tops are flush with it, which flickers), the headlight's
    ambient is doubled, shadow maps are 1024 px (4096 by default: four times slower on a CPU).
    """

    def __init__(
        self,
        world: World,
        size: tuple[int, int] = DEFAULT_SIZE,
        camera: str | None = None,
        backend: str | None = None,
        path: np.ndarray | None = None,
    ):
        """Args:
        world: a world built for this renderer (physics_server.build.build_world).
        size: (width, height) px, each even.
        camera: a preset (PRESETS) or a model camera's name; default DEFAULT_CAMERA.
        backend: "egl", "osmesa" or "glfw"; default `choose_backend()`.
        path: (K, 3) load positions over the run (m, world), so the free camera frames the
            whole trip; default the load's start only.
        """
        import mujoco

        self.world, self.size = world, check_size(size)
        m = world.model
        self.camera_name = scene.check_camera(camera, m)
        w, h = self.size
        self.backend = backend or gl.choose_backend()
        m.vis.global_.offwidth = max(int(m.vis.global_.offwidth), w)
        m.vis.global_.offheight = max(int(m.vis.global_.offheight), h)
        m.vis.quality.shadowsize = 1024
        m.vis.headlight.ambient[:] = 0.2
        m.vis.headlight.diffuse[:] = 0.4
        self._floor = scene.lower_floor(world)
        self.hands = scene.hand_geoms(m, world.layout.n)
        self._ctx = gl.gl_context(self.backend, w, h)
        self._con: Any = None
        try:
            self._con = mujoco.MjrContext(m, scene.font_scale(h))
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        except Exception as exc:
            self.close()
            why = gl.one_line(str(exc) or "it failed")
            raise gl.NoHeadlessGL(
                f"no usable OpenGL through {self.backend} ({why}): {gl.INSTALL_HINT}"
            ) from None
        self.scene = mujoco.MjvScene(m, maxgeom=m.ngeom + 64)
        self.option = mujoco.MjvOption()
        self.perturb = mujoco.MjvPerturb()
        self.camera = self._camera(path)
        self.rect = mujoco.MjrRect(0, 0, w, h)
        self._rgb = np.empty((h, w, 3), np.uint8)

    def _camera(self, path: np.ndarray | None) -> Any:
        return scene.camera_of(self.world, self.camera_name, path)

    def pose(self, s: scene.FrameState) -> None:
        """Set the world to `s`: joint and mocap positions, kinematics, hand colours."""
        import mujoco

        m, d = self.world.model, self.world.data
        d.qpos[:] = s.qpos
        if m.nmocap:
            d.mocap_pos[:] = np.asarray(s.mocap_pos).reshape(m.nmocap, 3)
            d.mocap_quat[:] = np.asarray(s.mocap_quat).reshape(m.nmocap, 4)
        d.time = s.t
        mujoco.mj_kinematics(m, d)
        d.geom_xpos[self._floor] = m.geom_pos[self._floor]  # kinematics leaves the world's own geoms
        for geoms, c, stop in zip(self.hands, s.contexts, s.stopped):
            m.geom_rgba[geoms] = scene.context_rgba(int(c), bool(stop))

    def render(self, s: scene.FrameState) -> np.ndarray:
        """One frame of `s`: (H, W, 3) uint8 RGB, row 0 at the top."""
        import mujoco

        m, d = self.world.model, self.world.data
        self._ctx.make_current()
        self.pose(s)
        mujoco.mjv_updateScene(
            m, d, self.option, self.perturb, self.camera, mujoco.mjtCatBit.mjCAT_ALL, self.scene
        )
        scene.add_leader_arrows(self.scene, self.world, s.leader_wrench, s.leader_point)
        mujoco.mjr_render(self.rect, self.scene, self._con)
        font, grid = mujoco.mjtFont.mjFONT_NORMAL, mujoco.mjtGridPos
        leader, per_line = scene.overlay_layout(self.size[1], int(self._con.charHeight), len(s.contexts))
        mujoco.mjr_overlay(font, grid.mjGRID_TOPLEFT, self.rect, scene.overlay_text(s, leader), "", self._con)
        if per_line:
            text = scene.legend_text(s, per_line)
            mujoco.mjr_overlay(font, grid.mjGRID_BOTTOMLEFT, self.rect, text, "", self._con)
        mujoco.mjr_readPixels(self._rgb, None, self.rect, self._con)
        return np.ascontiguousarray(self._rgb[::-1])  # GL's rows run bottom-up

    def close(self) -> None:
        """Free the render and GL contexts (idempotent)."""
        if self._ctx is not None:
            if self._con is not None:
                self._ctx.make_current()
                self._con.free()
                self._con = None
            self._ctx.free()
            self._ctx = None

    def __enter__(self) -> Renderer:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


# --- the record -----------------------------------------------------------------------------------
class Timeline(NamedTuple):
    """A record's samples as arrays, to look a FrameState up at any sim time (`at`).

    Attributes:
        t: (T,) /mujoco sample times (s); qpos (T, nq), mocap_pos (T, nmocap, 3), mocap_quat
            (T, nmocap, 4) their values.
        leader_t: (L,) /leader sample times (s); leader_wrench (L, 6), leader_point (L, 3).
        state_t: per robot, (S,) /robot/{i}/state times (s); stopped its (S,) stops.
        switch_t: per robot, (W,) context switch times (s); switch_to the (W,) contexts entered.
    """

    t: np.ndarray
    qpos: np.ndarray
    mocap_pos: np.ndarray
    mocap_quat: np.ndarray
    leader_t: np.ndarray
    leader_wrench: np.ndarray
    leader_point: np.ndarray
    state_t: list[np.ndarray]
    stopped: list[np.ndarray]
    switch_t: list[np.ndarray]
    switch_to: list[np.ndarray]

    def at(self, t: float) -> scene.FrameState:
        """The latest of everything at or before sim time `t` (before the first sample: the
        first; no leader sample yet: no wrench; no switch yet: context 0)."""
        k = max(0, latest(self.t, t))
        j = latest(self.leader_t, t)
        n = len(self.state_t)
        stopped = np.zeros(n, bool)
        contexts = np.zeros(n, int)
        for i in range(n):
            s = latest(self.state_t[i], t)
            stopped[i] = s >= 0 and bool(self.stopped[i][s])
            w = latest(self.switch_t[i], t)
            contexts[i] = int(self.switch_to[i][w]) if w >= 0 else 0
        return scene.FrameState(
            t=float(t),
            qpos=self.qpos[k],
            mocap_pos=self.mocap_pos[k],
            mocap_quat=self.mocap_quat[k],
            leader_wrench=self.leader_wrench[j] if j >= 0 else np.zeros(6),
            leader_point=self.leader_point[j] if j >= 0 else np.full(3, np.nan),
            contexts=contexts,
            stopped=stopped,
        )

    def load_path(self, load_qpos: int) -> np.ndarray:
        """(T, 3) the load's frame origin at every /mujoco sample (m, world)."""
        return self.qpos[:, load_qpos : load_qpos + 3]


def _switch_target(event: dict[str, Any]) -> int | None:
    """The context a switch event enters: `data.target`, else `-> K` in its detail line."""
    data = event.get("data")
    if isinstance(data, dict) and isinstance(data.get("target"), (int, float)):
        return int(data["target"])
    m = re.search(r"->\s*(\d+)", str(event.get("detail", "")))
    return int(m.group(1)) if m else None


def timeline(rec: Record, n: int, nq: int, nmocap: int) -> Timeline:
    """The Timeline of `rec` for a world of `n` robots, `nq` joint positions and `nmocap`
    mocap bodies; RenderError if its /mujoco samples do not fit that world."""
    ms = rec.messages.get(fmt.MUJOCO, [])
    if not ms:
        raise RenderError(f"{rec.path} has no {fmt.MUJOCO} samples to replay")
    t = np.array([m["t"] for m in ms], dtype=float)
    qpos = np.array([m["qpos"] for m in ms], dtype=float)
    if qpos.ndim != 2 or qpos.shape[1] != nq:
        width = qpos.shape[1] if qpos.ndim == 2 else "varying"
        raise RenderError(
            f"{rec.path}: {fmt.MUJOCO} qpos has {width} values, the world rebuilt from its config "
            f"{nq}: recorded by another version of the world"
        )
    mpos = np.array([m.get("mocap_pos", []) for m in ms], dtype=float).reshape(len(ms), nmocap, 3)
    mquat = np.array([m.get("mocap_quat", []) for m in ms], dtype=float).reshape(len(ms), nmocap, 4)
    order = np.argsort(t, kind="stable")
    lead = rec.messages.get(fmt.LEADER, [])
    state_t, stopped, switch_t, switch_to = [], [], [], []
    for i in range(n):
        st = rec.messages.get(fmt.robot_state(i), [])
        state_t.append(np.array([m["t"] for m in st], dtype=float))
        stopped.append(np.array([bool(m.get("stopped", False)) for m in st], dtype=bool))
        sw = [
            (float(e["t"]), k)
            for e in rec.messages.get(fmt.EVENTS, [])
            if e.get("kind") == fmt.SWITCH and e.get("robot") == i and (k := _switch_target(e)) is not None
        ]
        sw.sort()
        switch_t.append(np.array([s[0] for s in sw], dtype=float))
        switch_to.append(np.array([s[1] for s in sw], dtype=int))
    return Timeline(
        t[order],
        qpos[order],
        mpos[order],
        mquat[order],
        np.array([m["t"] for m in lead], dtype=float),
        np.array([m["wrench"] for m in lead], dtype=float).reshape(-1, 6),
        np.array([m["point"] for m in lead], dtype=float).reshape(-1, 3),
        state_t,
        stopped,
        switch_t,
        switch_to,
    )


def world_of(rec: Record) -> World:
    """The world the record was made in, rebuilt from its resolved config."""
    from physics_server.build import build_world
    from swarm.config import SwarmConfig

    tables = rec.json_metadata("config")
    if not isinstance(tables, dict):
        raise RenderError(f"{rec.path} has no config metadata to rebuild its world from")
    return build_world(SwarmConfig.from_tables(tables, "record"))


def scenario_name(rec: Record) -> str:
    return rec.metadata.get("run", {}).get("scenario") or "run"


# --- the command ----------------------------------------------------------------------------------
def frames_of(tl: Timeline, fps: float) -> Iterator[scene.FrameState]:
    """The FrameState of every output frame (`frame_times` over the /mujoco samples' span)."""
    for t in frame_times(float(tl.t[0]), float(tl.t[-1]), fps):
        yield tl.at(float(t))


def render(
    run_dir: Path,
    out: Path | None = None,
    fps: float = 30,
    camera: str | None = None,
    size: tuple[int, int] = DEFAULT_SIZE,
) -> RenderResult:
    """Render the run in `run_dir` (a folder holding record.mcap, or the file itself) to MP4.

    One frame every 1/fps s of sim time from the first /mujoco sample to the last: a record
    spanning D s gives ⌊D·fps⌋ + 1 frames (`frame_times`), played back at `fps` (real time).

    Args:
        run_dir: the run folder (or its record file).
        out: the MP4 (default RUN_DIR/<scenario>.mp4, the scenario from the `run` metadata, else
            run.mp4).
        fps: frames per second of sim time and of the video, in (0, 240].
        camera: a preset (PRESETS: iso, side, front, top) or a model camera; default iso.
        size: (width, height) px, each even, at most 3840x2160.

    Returns:
        RenderResult: the file, its frames, the wall time and the render rate.
    """
    from launch.run.record import read_record

    fps, size = check_fps(fps), check_size(size)
    start = time.perf_counter()
    gl.import_mujoco()  # before the world: a MUJOCO_GL that breaks mujoco's import is one line
    rec = read_record(Path(run_dir))
    world = world_of(rec)
    m = world.model
    scene.check_camera(camera, m)  # before any GL work
    tl = timeline(rec, world.layout.n, m.nq, m.nmocap)
    folder = rec.path.parent
    out = Path(out) if out is not None else folder / f"{scenario_name(rec)}.mp4"
    out.parent.mkdir(parents=True, exist_ok=True)
    per_frame: list[float] = []
    with Renderer(world, size, camera, path=tl.load_path(world.load_qpos)) as r:
        try:
            with VideoWriter(out, size, fps) as video:
                told = time.perf_counter()
                for s in frames_of(tl, fps):
                    t0 = time.perf_counter()
                    frame = r.render(s)
                    per_frame.append(time.perf_counter() - t0)
                    video.write(frame)
                    if time.perf_counter() - told > PROGRESS_EVERY_S:
                        told = time.perf_counter()
                        log.info(
                            "swarm: render: %d frames, sim time %.2f of %.2f s", video.frames, s.t, tl.t[-1]
                        )
        except BaseException:
            out.unlink(missing_ok=True)  # no half-written video
            raise
    seconds = time.perf_counter() - start
    ms = np.array(per_frame) * 1e3
    rate = video.frames / seconds if seconds > 0 else math.inf
    return RenderResult(
        out, video.frames, seconds, rate, float(np.percentile(ms, 50)), float(np.percentile(ms, 99))
    )


def add_arguments(p: argparse.ArgumentParser) -> None:
    """`swarm render RUN_DIR [--out FILE.mp4] [--fps 30] [--camera NAME] [--size WxH]`."""
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a run folder holding record.mcap")
    p.add_argument("--out", type=Path, help="the MP4 (default RUN_DIR/<scenario>.mp4)")
    p.add_argument(
        "--fps", type=float, default=30.0, help=f"frames per sim second, up to {MAX_FPS:g} (default 30)"
    )
    p.add_argument(
        "--camera",
        help=f"a preset ({', '.join(scene.PRESETS)}; default {scene.DEFAULT_CAMERA}) or a camera of "
        "the model",
    )
    w, h = DEFAULT_SIZE
    p.add_argument("--size", default=f"{w}x{h}", metavar="WxH", help=f"pixels, even (default {w}x{h})")


def main(args: argparse.Namespace) -> int:
    """Render `args.run_dir`; every error is one line (the CLI's `one_line_errors`): a bad
    option, a missing run folder, a missing, unreadable or unrenderable record, or no headless
    OpenGL exit 2."""
    from launch.run.record import RecordError

    fps, size = check_fps(args.fps), parse_size(args.size)
    run_dir = Path(args.run_dir)
    if not run_dir.exists():
        raise UsageError(f"no run folder {run_dir}")
    if run_dir.is_dir() and not (run_dir / fmt.RECORD_FILE).is_file():
        raise UsageError(f"no record in {run_dir} (expected {run_dir / fmt.RECORD_FILE})")
    try:
        res = render(run_dir, args.out, fps, args.camera, size)
    except (RecordError, RenderError) as exc:
        raise UsageError(str(exc)) from None
    log.info(RENDERED, res.frames, res.seconds, res.render_fps, res.frame_ms_p50, res.frame_ms_p99, res.path)
    return 0
