"""`swarm render RUN_DIR`: a video of a run, replayed from its record (DIR/record.mcap).

The world is rebuilt from the record's resolved config (`config` metadata) and posed at each
frame from the latest /mujoco sample at or before the frame's sim time, so any run renders
after the fact, from its record alone, with no physics stepped. Each frame shows the leader's
wrench as arrows at its point and the load's CoM, each robot's context as the colour of its
hand (red once it is stopped), and the sim time (docs/render.md).

The headless OpenGL backend is chosen and opened by launch/viz/gl_backend.py, and the MP4 is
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
from collections.abc import Iterator, Sequence
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from launch.viz.gl_backend import (
    INSTALL_HINT,
    NoHeadlessGL,
    choose_backend,
    gl_context,
    import_mujoco,
    one_line,
)
from launch.viz.video import VideoWriter, check_size
from swarm import record_format as fmt
from swarm.errors import SwarmError, UsageError

if TYPE_CHECKING:
    from launch.run.record import Record
    from physics_server.world import World

log = logging.getLogger("swarm")

DEFAULT_SIZE = (960, 540)  # px (width, height)
MAX_FPS = 240.0
FORCE_SCALE = 0.01  # m of arrow per N of the leader's force
FORCE_ARROW_MAX = 0.6  # m: the force arrow's longest
TORQUE_SCALE = 0.05  # m of arrow per N·m of the leader's torque about the load's CoM
TORQUE_ARROW_MAX = 0.5  # m
ARROW_WIDTH = 0.025  # m
MIN_FORCE = 0.05  # N: a smaller force draws no arrow
MIN_TORQUE = 0.01  # N·m
PROGRESS_EVERY_S = 10.0  # wall s between progress lines of a long render
TEAM_MARGIN = 0.5  # m framed beyond the bases and the load: an arm's elbow, an arrow
TIME_EPS = 1e-9  # s: a sample at a frame's time (to rounding) belongs to that frame

FORCE_RGBA = (1.0, 0.85, 0.1, 1.0)  # yellow
TORQUE_RGBA = (1.0, 0.3, 0.7, 1.0)  # pink
# hand colour of context 0, 1, 2, ... (cycling), and of a stopped robot
CONTEXT_RGBA = (
    (0.2, 0.45, 1.0, 1.0),  # blue
    (0.15, 0.8, 0.3, 1.0),  # green
    (0.65, 0.35, 0.95, 1.0),  # violet
    (0.1, 0.8, 0.8, 1.0),  # teal
    (1.0, 0.6, 0.1, 1.0),  # orange
)
STOPPED_RGBA = (0.9, 0.08, 0.08, 1.0)  # red


class CameraPreset(NamedTuple):
    """A free camera around the team (angles in degrees, MuJoCo's convention: azimuth 90 looks
    along +y, elevation < 0 looks down)."""

    azimuth: float
    elevation: float
    zoom: float  # distance relative to the one that frames the team


PRESETS: dict[str, CameraPreset] = {
    "iso": CameraPreset(60.0, -35.0, 1.0),  # the default: a 3/4 view from above, from -x, -y
    "side": CameraPreset(90.0, -8.0, 1.0),  # along +y: the rows' beam seen along its length
    "front": CameraPreset(180.0, -12.0, 1.0),  # along -x
    "top": CameraPreset(90.0, -89.0, 1.05),  # straight down, +x to the right
}
DEFAULT_CAMERA = "iso"


class RenderError(SwarmError):
    """A record that cannot be rendered (it has no config or no /mujoco samples, or another
    version's world)."""


class FrameState(NamedTuple):
    """Everything one frame shows, at sim time `t` (s).

    Attributes:
        t: sim time (s).
        qpos: (nq,) the world's joint positions.
        mocap_pos: (nmocap, 3) mocap body positions (m, world).
        mocap_quat: (nmocap, 4) mocap body orientations (w, x, y, z).
        leader_wrench: (6,) the leader's [force (N), torque about the load's CoM (N·m)], world.
        leader_point: (3,) where the leader pushes (m, world).
        contexts: (N,) ints, each robot's current context index.
        stopped: (N,) bools, each robot's safe stop.
    """

    t: float
    qpos: np.ndarray
    mocap_pos: np.ndarray
    mocap_quat: np.ndarray
    leader_wrench: np.ndarray
    leader_point: np.ndarray
    contexts: np.ndarray
    stopped: np.ndarray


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


def font_scale(height: int) -> int:
    """MuJoCo's font scale (50 … 300, in steps of 50) for a frame `height` px tall: 150 at 540."""
    return int(min(300, max(50, 50 * round(height / 180))))


def team_framing(points: np.ndarray, load_center: np.ndarray) -> tuple[np.ndarray, float]:
    """A free camera's lookat (3,) and distance (m) that keep `points` (K, 3: the bases, the
    load's corners and path, m, world) and TEAM_MARGIN around them in MuJoCo's 45° field of
    view, looking at the middle of their horizontal extent a little below the load."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    lo, hi = p[:, :2].min(axis=0), p[:, :2].max(axis=0)
    mid = (lo + hi) / 2
    lookat = np.array([mid[0], mid[1], 0.7 * float(load_center[2])])
    radius = float(np.linalg.norm(p[:, :2] - mid, axis=1).max()) + TEAM_MARGIN
    radius = max(radius, 0.8, float(load_center[2]) + 0.4)
    return lookat, radius / math.sin(math.radians(45 / 2))


def context_rgba(context: int, stopped: bool) -> tuple[float, float, float, float]:
    """The hand colour of a robot in `context`, red once stopped."""
    return STOPPED_RGBA if stopped else CONTEXT_RGBA[int(context) % len(CONTEXT_RGBA)]


def overlay_text(s: FrameState, leader: bool = True) -> str:
    """The top-left lines: sim time, and (`leader`) the leader's force and torque when it acts."""
    f, m = float(np.linalg.norm(s.leader_wrench[:3])), float(np.linalg.norm(s.leader_wrench[3:]))
    lines = [f"t = {s.t:.2f} s"]
    if leader and (f >= MIN_FORCE or m >= MIN_TORQUE):
        lines.append(f"leader {f:.1f} N, {m:.2f} Nm")
    return "\n".join(lines)


def legend_text(s: FrameState, per_line: int = 1) -> str:
    """The bottom-left lines: each robot's context, or that it is stopped, `per_line` a line."""
    items = [
        f"r{i} {'STOPPED' if stop else f'context {int(c)}'}"
        for i, (c, stop) in enumerate(zip(s.contexts, s.stopped))
    ]
    return "\n".join("   ".join(items[k : k + per_line]) for k in range(0, len(items), per_line))


def overlay_layout(height: int, char_height: int, n: int) -> tuple[bool, int]:
    """The text a frame `height` px tall has room for, at `char_height` px a line: (the leader
    line, robots per legend line; 0: no legend). Below 240 px only the time is written, below
    360 px no legend; the legend takes at most 40 % of the height, several robots a line if need
    be."""
    if height < 360 or n == 0:
        return height >= 240, 0
    lines = max(1, int(0.4 * height / (1.3 * char_height)))
    return True, math.ceil(n / lines)


def line_box(
    origin: np.ndarray, direction: np.ndarray, center: np.ndarray, R: np.ndarray, half: np.ndarray
) -> tuple[float, float] | None:
    """Where the line origin + s·direction crosses a box (centre (3,), orientation R (3, 3), half
    sizes (3,); world): (s_in, s_out), or None if it misses."""
    o = R.T @ (np.asarray(origin, float) - center)
    d = R.T @ np.asarray(direction, float)
    lo, hi = -math.inf, math.inf
    for k in range(3):
        if abs(d[k]) < 1e-12:
            if abs(o[k]) > half[k]:
                return None
            continue
        a, b = (-half[k] - o[k]) / d[k], (half[k] - o[k]) / d[k]
        lo, hi = max(lo, min(a, b)), min(hi, max(a, b))
    return (lo, hi) if lo <= hi else None


def _unit(v: np.ndarray, floor: float) -> tuple[np.ndarray, float] | None:
    n = float(np.linalg.norm(v))
    return (np.asarray(v, float) / n, n) if math.isfinite(n) and n >= floor else None


def force_arrow(
    point: np.ndarray, force: np.ndarray, box: tuple[np.ndarray, np.ndarray, np.ndarray]
) -> tuple[np.ndarray, np.ndarray] | None:
    """The leader force's arrow (tail, head; world, m): FORCE_SCALE m per N up to
    FORCE_ARROW_MAX, along its line of action through `point`, its head where that line enters
    the load (`box`: centre, R, half sizes), so it shows outside the load however deep the point
    lies (sliding a force along its line of action leaves the wrench unchanged). None when
    |force| < MIN_FORCE."""
    u = _unit(force, MIN_FORCE)
    if u is None:
        return None
    d, n = u
    hit = line_box(point, d, *box)
    head = np.asarray(point, float) + (hit[0] if hit else 0.0) * d
    return head - min(FORCE_ARROW_MAX, FORCE_SCALE * n) * d, head


def torque_arrow(
    com: np.ndarray, torque: np.ndarray, box: tuple[np.ndarray, np.ndarray, np.ndarray]
) -> tuple[np.ndarray, np.ndarray] | None:
    """The leader torque's double arrow (tail, head; world, m): TORQUE_SCALE m per N·m up to
    TORQUE_ARROW_MAX, on the axis through the load's CoM, starting where the axis leaves the
    load. None when |torque| < MIN_TORQUE."""
    u = _unit(torque, MIN_TORQUE)
    if u is None:
        return None
    d, n = u
    hit = line_box(com, d, *box)
    tail = np.asarray(com, float) + (max(hit[1], 0.0) if hit else 0.0) * d
    return tail, tail + min(TORQUE_ARROW_MAX, TORQUE_SCALE * n) * d


# --- the renderer ---------------------------------------------------------------------------------
def camera_names(model: Any) -> list[str]:
    """The model's own named cameras."""
    import mujoco

    return [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, k) or f"#{k}" for k in range(model.ncam)]


def check_camera(name: str | None, model: Any) -> str:
    """`name` (default DEFAULT_CAMERA) if it is a preset or a model camera; else UsageError."""
    name = DEFAULT_CAMERA if name is None else name
    cams = camera_names(model)
    if name in PRESETS or name in cams:
        return name
    raise UsageError(
        f"unknown camera {name!r}: presets {', '.join(PRESETS)}; model cameras: {', '.join(cams) or 'none'}"
    )


def hand_geoms(model: Any, n: int) -> list[np.ndarray]:
    """Robot i's hand geom ids, i < n: those of its flange body (under `r{i}/`, whichever arm
    of swarm/arms.py it is) and every body hanging from it (the Panda's: link 8, its hand, TCP
    and fingers): the geoms that show its context."""
    import mujoco

    from swarm.arms import ARMS

    out = []
    parents = np.asarray(model.body_parentid)
    for i in range(n):
        flanges = [
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, fmt.frame_prefix(i) + a.flange)
            for a in ARMS.values()
        ]
        hand = {b for b in flanges if b >= 0}
        for b in range(model.nbody):  # bodies come after their parents
            if parents[b] in hand:
                hand.add(b)
        out.append(np.flatnonzero(np.isin(model.geom_bodyid, sorted(hand))))
    return out


def snapshot(
    world: World,
    wrench: np.ndarray | None = None,
    point: np.ndarray | None = None,
    contexts: Sequence[int] | None = None,
    stopped: Sequence[bool] | None = None,
) -> FrameState:
    """The FrameState of a live world now (copies): no leader wrench, every robot in context 0
    and running unless given."""
    d, n = world.data, world.layout.n
    return FrameState(
        t=float(d.time),
        qpos=d.qpos.copy(),
        mocap_pos=d.mocap_pos.copy(),
        mocap_quat=d.mocap_quat.copy(),
        leader_wrench=np.zeros(6) if wrench is None else np.asarray(wrench, dtype=float).copy(),
        leader_point=d.xipos[world.load_body].copy() if point is None else np.asarray(point, float).copy(),
        contexts=np.zeros(n, int) if contexts is None else np.asarray(contexts, dtype=int),
        stopped=np.zeros(n, bool) if stopped is None else np.asarray(stopped, dtype=bool),
    )


def lower_floor(world: World) -> np.ndarray:
    """Put the floor just below the mobile bases' boxes (in the physics their tops are flush
    with it, which flickers when drawn); returns the floor's geom ids."""
    m = world.model
    bases = [m.geom(f"{fmt.frame_prefix(i)}base").id for i in range(world.layout.n) if world.mobile]
    floor = np.flatnonzero((m.geom_type == 0) & (m.geom_bodyid == 0))  # mjGEOM_PLANE
    if bases and len(floor):
        bottom = min(float(m.geom_pos[g][2] - m.geom_size[g][2]) for g in bases)
        m.geom_pos[floor, 2] = min(0.0, bottom - 1e-3)
    return floor


def camera_of(world: World, name: str, path: np.ndarray | None = None, camera: Any = None) -> Any:
    """An MjvCamera (`camera`, or a new one) set to a preset (PRESETS) around the team, or to
    the model's camera `name`. `path`: (K, 3) load positions (m, world) the preset also frames."""
    import mujoco

    m, w = world.model, world
    cam = mujoco.MjvCamera() if camera is None else camera
    if name not in PRESETS:
        cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        cam.fixedcamid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, name)
        return cam
    preset = PRESETS[name]
    center, half = w.layout.load_center, w.layout.load_half_size
    corners = center + half * np.array([[sx, sy, 0] for sx in (-1, 1) for sy in (-1, 1)])
    points = [corners] + [p.base_pos[None] for p in w.layout.placements]
    if path is not None and len(path):
        points.append(np.asarray(path, float).reshape(-1, 3))
    lookat, distance = team_framing(np.concatenate(points), center)
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = lookat
    cam.distance = distance * preset.zoom
    cam.azimuth, cam.elevation = preset.azimuth, preset.elevation
    return cam


def add_arrow(scn: Any, ends: tuple[np.ndarray, np.ndarray] | None, kind: Any, rgba: Sequence[float]) -> None:
    """Append an arrow from ends[0] to ends[1] (world, m) to the scene `scn` (an MjvScene), if
    it has room. MuJoCo's renderer draws mjGEOM_ARROW from its pos along its z axis over
    size[2]/2, and mjGEOM_ARROW2 centred on its pos over size[2] (render_gl3.c), so both are
    placed here by hand."""
    import mujoco

    if ends is None or scn.ngeom >= scn.maxgeom:
        return
    tail, head = np.asarray(ends[0], float), np.asarray(ends[1], float)
    length = float(np.linalg.norm(head - tail))
    if length <= 0:
        return
    quat, mat = np.zeros(4), np.zeros(9)
    mujoco.mju_quatZ2Vec(quat, (head - tail) / length)
    mujoco.mju_quat2Mat(mat, quat)
    double = kind == mujoco.mjtGeom.mjGEOM_ARROW2
    pos, size = ((tail + head) / 2, length) if double else (tail, 2 * length)
    g = scn.geoms[scn.ngeom]
    size3 = np.array([ARROW_WIDTH, ARROW_WIDTH, size])
    mujoco.mjv_initGeom(g, kind, size3, pos, mat, np.asarray(rgba, np.float32))
    g.category = mujoco.mjtCatBit.mjCAT_DECOR
    scn.ngeom += 1


def add_leader_arrows(scn: Any, world: World, wrench: np.ndarray, point: np.ndarray) -> None:
    """The leader's force (on its line of action, at `point`) and torque (about the load's CoM)
    as arrows in `scn`, for a world posed and through its kinematics."""
    import mujoco

    d, b = world.data, world.load_body
    box = (d.xpos[b], d.xmat[b].reshape(3, 3), np.asarray(world.load_spec.half_size, dtype=float))
    w = np.asarray(wrench, dtype=float)
    add_arrow(scn, force_arrow(point, w[:3], box), mujoco.mjtGeom.mjGEOM_ARROW, FORCE_RGBA)
    add_arrow(scn, torque_arrow(d.xipos[b], w[3:], box), mujoco.mjtGeom.mjGEOM_ARROW2, TORQUE_RGBA)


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
        world: a world built for this renderer (physics_server.simulation.build_world).
        size: (width, height) px, each even.
        camera: a preset (PRESETS) or a model camera's name; default DEFAULT_CAMERA.
        backend: "egl", "osmesa" or "glfw"; default `choose_backend()`.
        path: (K, 3) load positions over the run (m, world), so the free camera frames the
            whole trip; default the load's start only.
        """
        import mujoco

        self.world, self.size = world, check_size(size)
        m = world.model
        self.camera_name = check_camera(camera, m)
        w, h = self.size
        self.backend = backend or choose_backend()
        m.vis.global_.offwidth = max(int(m.vis.global_.offwidth), w)
        m.vis.global_.offheight = max(int(m.vis.global_.offheight), h)
        m.vis.quality.shadowsize = 1024
        m.vis.headlight.ambient[:] = 0.2
        m.vis.headlight.diffuse[:] = 0.4
        self._floor = lower_floor(world)
        self.hands = hand_geoms(m, world.layout.n)
        self._ctx = gl_context(self.backend, w, h)
        self._con: Any = None
        try:
            self._con = mujoco.MjrContext(m, font_scale(h))
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        except Exception as exc:
            self.close()
            why = one_line(str(exc) or type(exc).__name__)
            raise NoHeadlessGL(f"no usable OpenGL through {self.backend} ({why}): {INSTALL_HINT}") from None
        self.scene = mujoco.MjvScene(m, maxgeom=m.ngeom + 64)
        self.option = mujoco.MjvOption()
        self.perturb = mujoco.MjvPerturb()
        self.camera = self._camera(path)
        self.rect = mujoco.MjrRect(0, 0, w, h)
        self._rgb = np.empty((h, w, 3), np.uint8)

    def _camera(self, path: np.ndarray | None) -> Any:
        return camera_of(self.world, self.camera_name, path)

    def pose(self, s: FrameState) -> None:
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
            m.geom_rgba[geoms] = context_rgba(int(c), bool(stop))

    def render(self, s: FrameState) -> np.ndarray:
        """One frame of `s`: (H, W, 3) uint8 RGB, row 0 at the top."""
        import mujoco

        m, d = self.world.model, self.world.data
        self._ctx.make_current()
        self.pose(s)
        mujoco.mjv_updateScene(
            m, d, self.option, self.perturb, self.camera, mujoco.mjtCatBit.mjCAT_ALL, self.scene
        )
        add_leader_arrows(self.scene, self.world, s.leader_wrench, s.leader_point)
        mujoco.mjr_render(self.rect, self.scene, self._con)
        font, grid = mujoco.mjtFont.mjFONT_NORMAL, mujoco.mjtGridPos
        leader, per_line = overlay_layout(self.size[1], int(self._con.charHeight), len(s.contexts))
        mujoco.mjr_overlay(font, grid.mjGRID_TOPLEFT, self.rect, overlay_text(s, leader), "", self._con)
        if per_line:
            text = legend_text(s, per_line)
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

    def at(self, t: float) -> FrameState:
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
        return FrameState(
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
    from physics_server.simulation import build_world
    from swarm.config import SwarmConfig

    tables = rec.json_metadata("config")
    if not isinstance(tables, dict):
        raise RenderError(f"{rec.path} has no config metadata to rebuild its world from")
    return build_world(SwarmConfig.from_tables(tables, "record"))


def scenario_name(rec: Record) -> str:
    return rec.metadata.get("run", {}).get("scenario") or "run"


# --- the command ----------------------------------------------------------------------------------
def frames_of(tl: Timeline, fps: float) -> Iterator[FrameState]:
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
    import_mujoco()  # before the world: a MUJOCO_GL that breaks mujoco's import is one line
    rec = read_record(Path(run_dir))
    world = world_of(rec)
    m = world.model
    check_camera(camera, m)  # before any GL work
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
    return RenderResult(
        out,
        video.frames,
        seconds,
        video.frames / seconds if seconds > 0 else math.inf,
        float(np.percentile(ms, 50)),
        float(np.percentile(ms, 99)),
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
        help=f"a preset ({', '.join(PRESETS)}; default {DEFAULT_CAMERA}) or a camera of the model",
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
    log.info(
        "swarm: rendered %d frames in %.1f s (%.1f frames/s; %.1f ms per frame p50, %.1f p99) to %s",
        res.frames,
        res.seconds,
        res.render_fps,
        res.frame_ms_p50,
        res.frame_ms_p99,
        res.path,
    )
    return 0
