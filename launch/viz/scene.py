"""What a frame of the world shows besides the world itself (launch/viz/render.py, launch/viz/view.py):
the leader's arrows, each hand's context colour, the text overlay, the camera presets and the
framing of the team."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from swarm import record_format as fmt
from swarm.errors import UsageError

if TYPE_CHECKING:
    from physics_server.world import World

FORCE_SCALE = 0.01  # m of arrow per N of the leader's force
FORCE_ARROW_MAX = 0.6  # m: the force arrow's longest
TORQUE_SCALE = 0.05  # m of arrow per N·m of the leader's torque about the load's CoM
TORQUE_ARROW_MAX = 0.5  # m
ARROW_WIDTH = 0.025  # m
MIN_FORCE = 0.05  # N: a smaller force draws no arrow
MIN_TORQUE = 0.01  # N·m
TEAM_MARGIN = 0.5  # m framed beyond the bases and the load: an arm's elbow, an arrow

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


def snapshot(world: World) -> FrameState:
    """The FrameState of a live world now (copies): no leader wrench (its point at the load's
    CoM), every robot in context 0 and running."""
    d, n = world.data, world.layout.n
    return FrameState(
        t=float(d.time),
        qpos=d.qpos.copy(),
        mocap_pos=d.mocap_pos.copy(),
        mocap_quat=d.mocap_quat.copy(),
        leader_wrench=np.zeros(6),
        leader_point=d.xipos[world.load_body].copy(),
        contexts=np.zeros(n, int),
        stopped=np.zeros(n, bool),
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
