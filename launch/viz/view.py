"""`swarm view`: a live window on a running world, drawn by MuJoCo's own viewer, in which the
mouse is the leader (docs/view.md).

The viewer is a monitor: it asks the server for the world's description (its resolved config,
`swarm/<world>/world/description`), rebuilds the same MuJoCo world and mirrors it from the
world-state stream (every joint and mocap pose, at the state rate). Nothing is stepped here: the
server stays the only physics. Each frame shows the leader's wrench as arrows (yellow: the force
on its line of action; pink: the torque about the load's CoM), each robot's context as the
colour of its hand (red: stopped) and a status text.

The mouse is the leader: double-click the load to select it, then Ctrl + right-drag to pull it
and Ctrl + left-drag to twist it, as in MuJoCo's own viewer. The drag (launch/viz/drag.py) is a
spring from the load to the mouse (`drag_wrench`): its force and torque go to the server as the
leader's pushes, through the leader's key and with the leader's credential, bounded by the
world's leader limits, renewed while the drag lasts and released when the mouse lets go
(`LeaderLink`). Each push lasts `HOLD_S` of sim time unless renewed, so a viewer that dies or
hangs mid-drag lets go of the load by itself.

The window is best effort: on a machine without a GPU, MuJoCo's viewer renders in software
(Mesa's llvmpipe) as fast as it can. It is held to one rendering thread and runs at a lower
CPU priority (`--nice`) than the world, so on a busy machine the picture's frame rate drops
and the world's real-time factor does not.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from launch.viz.drag import DragGains, LeaderLink, SyntheticDrag, apply_synthetic, drag_wrench
from swarm import keys, messages, protocol, wire
from swarm.config import CLIENT_WAIT_S, LeaderLimits
from swarm.errors import SwarmError, UsageError

if TYPE_CHECKING:
    from physics_server.world import World

log = logging.getLogger("swarm")

FIRST_STATE_S = 20.0  # s to wait for the first world state
STALE_S = 3.0  # s without a world state: the world is gone
DESCRIPTION_S = 10.0  # s to wait for the world's description
MATCH_S = 5.0  # s to wait for the server's leader subscription
DEFAULT_FPS = 30.0
DEFAULT_NICE = 10
SHADOW_PX = 1024  # shadow map size (MuJoCo's default 4096 is four times slower on a CPU)


class ViewError(SwarmError):
    """The viewer cannot go on (no description, no world state, the world is gone)."""


class Mirror:
    """The latest world state of a world of `nq` joint positions and `nmocap` mocap bodies, as
    Zenoh's thread delivers it; states that do not fit are counted, not shown."""

    def __init__(self, nq: int, nmocap: int):
        self.nq, self.nmocap = nq, nmocap
        self.lock = threading.Lock()
        self.state: messages.WorldState | None = None
        self.arrived = -math.inf  # time.monotonic() of the latest
        self.received = 0
        self.rejected = 0
        self.why: str | None = None  # the first rejection's reason

    def __call__(self, sample: Any) -> None:
        try:
            s = protocol.decode_world_state(sample.payload.to_bytes())
            if s.qpos.shape != (self.nq,) or s.mocap_pos.shape != (self.nmocap, 3):
                shape = f"{s.qpos.shape[0]} joint positions and {s.mocap_pos.shape[0]} mocap bodies"
                raise wire.ProtocolError("length", f"world state of another world ({shape})")
            if s.mocap_quat.shape != (self.nmocap, 4) or len(s.contexts) not in (0, s.n):
                raise wire.ProtocolError("length", "world state with mismatched mocap or contexts")
        except wire.ProtocolError as exc:
            with self.lock:
                self.rejected += 1
                if self.why is None:
                    self.why = str(exc)
                    log.error(f"swarm view: rejected world state: {exc}")
            return
        with self.lock:
            self.state, self.arrived = s, time.monotonic()
            self.received += 1

    def latest(self) -> tuple[messages.WorldState | None, float]:
        """(the latest state, seconds since it arrived)."""
        with self.lock:
            return self.state, time.monotonic() - self.arrived


def pose(world: World, s: messages.WorldState, hands: list[np.ndarray]) -> None:
    """Set `world` to the state `s`: joints, mocap bodies, kinematics, and each robot's hand in
    the colour of its context (red once stopped)."""
    import mujoco

    from launch.viz.scene import context_rgba

    m, d = world.model, world.data
    d.qpos[:] = s.qpos
    if m.nmocap:
        d.mocap_pos[:] = s.mocap_pos
        d.mocap_quat[:] = s.mocap_quat
    d.time = s.t
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    mujoco.mj_camlight(m, d)
    stopped = set(s.stopped)
    for i, geoms in enumerate(hands):
        ctx = s.contexts[i] if i < len(s.contexts) else 0
        m.geom_rgba[geoms] = context_rgba(max(int(ctx), 0), i in stopped)


def status_text(s: messages.WorldState | None, n: int, rtf: float, drag: str) -> tuple[str, str]:
    """The overlay's two columns: names and values."""
    if s is None:
        return "world", "waiting for the world state..."
    f, tq = s.leader_wrench[:3], s.leader_wrench[3:]
    vec = lambda v: " ".join(f"{x:+.1f}" for x in v)  # noqa: E731
    ctx = " ".join("?" if c < 0 else str(c) for c in s.contexts) or "-"
    names = ["sim time", "real-time factor", "robots answering", "leader force", "leader torque", "contexts"]
    values = [f"{s.t:.2f} s", f"{rtf:.2f}", f"{s.answering}/{n}", f"{vec(f)} N", f"{vec(tq)} Nm", ctx]
    if s.stopped:
        names.append("STOPPED")
        values.append(" ".join(str(i) for i in s.stopped))
    names.append("mouse")
    values.append(drag)
    return "\n".join(names), "\n".join(values)


def _open(
    connect: str | None, zenoh_config: Path | None, wait_s: float, stop: Callable[[], bool], role: str
) -> Any:
    """A session to the world's server, waited for visibly up to `wait_s` (swarm/session_wait.py)."""
    from swarm import session_wait, transport

    return session_wait.open_waiting(
        [connect or transport.DEFAULT_ENDPOINT],
        who="swarm view",
        timeout_s=wait_s,
        stop=stop,
        credentials=zenoh_config,
        role=role,
    )


def describe(session: Any, world: str, timeout: float = DESCRIPTION_S) -> dict[str, Any]:
    """The world's resolved config tables, asked of its server."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for reply in session.get(keys.world_description(world), timeout=2.0):
            if reply.ok is None:
                continue
            try:
                name, tables = protocol.decode_description(reply.ok.payload.to_bytes())
            except wire.ProtocolError as exc:
                raise ViewError(f"the server's description of world {world!r} is unreadable: {exc}") from None
            if name == world:
                return tables
        time.sleep(0.2)
    raise ViewError(
        f"no description of world {world!r} from its server within {timeout:g} s: is it running, "
        "and is this the monitor's credential (DIR/zenoh/monitor.json5)?"
    )


def check_display() -> None:
    """UsageError (one line) when there is no display to open a window on."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise UsageError(
            "swarm view needs a display (DISPLAY is not set); on a headless machine run it under "
            "xvfb-run, or watch with swarm launch --foxglove, or render a run with swarm render"
        )


def _import_viewer() -> Any:
    """mujoco.viewer, with GLFW up: one line if it cannot open a window here."""
    os.environ.setdefault("LP_NUM_THREADS", "1")  # Mesa's software renderer: one thread, not all
    try:
        import glfw
        import mujoco.viewer
    except Exception as exc:
        raise UsageError(f"MuJoCo's viewer cannot start here: {exc}") from None
    if not glfw.init():
        raise UsageError(f"MuJoCo's viewer cannot open a window on display {os.environ.get('DISPLAY')!r}")
    return mujoco.viewer


def run_view(
    *,
    monitor: tuple[str | None, Path | None],
    leader: tuple[str | None, Path | None] | None,
    world_name: str,
    gains: DragGains | None = None,
    fps: float = DEFAULT_FPS,
    camera: str = "iso",
    synthetic: SyntheticDrag | None = None,
    stop: threading.Event | None = None,
    wait_s: float = CLIENT_WAIT_S,
) -> int:
    """Open the window on world `world_name` and mirror it until the window closes (0), `stop`
    is set (0) or the world is gone (ViewError).

    Args:
        monitor: (connect, zenoh config) of the monitor's session, which reads.
        leader: (connect, zenoh config) of the leader's session, which pushes; None to only watch.
        world_name: the world's name (its keys' prefix).
        gains: the drag's spring (default DragGains()).
        fps: frames per second the mirror is updated at (the viewer draws at its own rate).
        camera: the initial camera, a preset of launch/viz/scene.py (iso, side, front, top).
        synthetic: a drag as if by the mouse (tests, demos).
        stop: set from another thread (a signal) to close the window.
        wait_s: the longest wait for the server (s), saying so.
    """
    from launch.viz.scene import hand_geoms, lower_floor
    from physics_server.build import build_world
    from swarm import transport
    from swarm.config import SwarmConfig
    from swarm.config_tables import ConfigError

    check_display()
    stop = stop or threading.Event()
    msession = _open(*monitor, wait_s, stop.is_set, "monitor")
    lsession = None
    subs: list[Any] = []
    try:
        tables = describe(msession, world_name)
        try:
            cfg = SwarmConfig.from_tables(tables, "the server's description")
        except ConfigError as exc:
            raise ViewError(f"the server's description does not build a world here: {exc}") from None
        world = build_world(cfg)
        m = world.model
        n = world.layout.n
        mirror = Mirror(m.nq, m.nmocap)
        subs.append(msession.declare_subscriber(keys.world_state(world_name), mirror))
        link: LeaderLink | None = None
        if leader is not None:
            lsession = msession if leader == monitor else _open(*leader, wait_s, stop.is_set, "leader")
            pub = lsession.declare_publisher(keys.leader_wrench(world_name))
            subs.append(pub)
            deadline = time.monotonic() + MATCH_S
            while not transport.matched(pub) and time.monotonic() < deadline:
                time.sleep(0.05)
            if transport.matched(pub):
                link = LeaderLink(publish=pub.put, limits=cfg.leader)
            else:
                log.warning(
                    "swarm view: the server does not hear this leader (no leader credential?); watching only"
                )
        else:
            log.info("swarm view: watching only (--watch, or a monitor credential without --leader-config)")
        t0 = time.monotonic()
        while mirror.latest()[0] is None:
            if time.monotonic() - t0 > FIRST_STATE_S:
                raise ViewError(f"no world state from world {world_name!r} within {FIRST_STATE_S:g} s")
            if stop.is_set():
                return 0
            time.sleep(0.05)
        viewer_mod = _import_viewer()
        floor = lower_floor(world)
        m.vis.quality.shadowsize = SHADOW_PX  # render-only, as for swarm render (4096: slow on a CPU)
        hands = hand_geoms(m, n)
        state, _ = mirror.latest()
        assert state is not None
        pose(world, state, hands)
        world.data.geom_xpos[floor] = m.geom_pos[floor]
        viewer = viewer_mod.launch_passive(m, world.data, show_left_ui=False, show_right_ui=False)
        gains = gains or DragGains()
        return _loop(viewer, world, mirror, link, hands, floor, gains, fps, camera, synthetic, stop)
    finally:
        for s in subs:
            try:
                s.undeclare()
            except Exception:
                pass
        if lsession is not None and lsession is not msession:
            lsession.close()
        msession.close()


def _loop(
    viewer: Any,
    world: World,
    mirror: Mirror,
    link: LeaderLink | None,
    hands: list[np.ndarray],
    floor: np.ndarray,
    gains: DragGains,
    fps: float,
    camera: str,
    synthetic: SyntheticDrag | None,
    stop: threading.Event,
) -> int:
    import mujoco

    from launch.viz.scene import add_leader_arrows, camera_of

    m, n = world.model, world.layout.n
    limits = link.limits if link is not None else LeaderLimits()
    with viewer.lock():
        camera_of(world, camera, None, viewer.cam)
    frames, anchor = 0, []  # type: ignore[var-annotated]
    t_first: float | None = None  # sim time of the first state shown
    prev: tuple[float, float] | None = None
    rtf = 0.0
    hint = "double-click the load, then Ctrl+right-drag: pull, Ctrl+left-drag: twist"
    if link is None:
        hint = "watching only"
    drag_text = hint
    period = 1.0 / fps
    log.info(f"swarm view: showing world {mirror.nq} joint positions, {n} robots")
    code = 0
    try:
        while viewer.is_running() and not stop.is_set():
            t_loop = time.monotonic()
            s, age = mirror.latest()
            if age > STALE_S:
                raise ViewError(f"the world is gone: no world state for {STALE_S:g} s")
            assert s is not None
            now = time.monotonic()
            if prev is not None and now - prev[1] >= 0.5:
                rtf, prev = (s.t - prev[0]) / (now - prev[1]), (s.t, now)
            elif prev is None:
                prev = (s.t, now)
            with viewer.lock():
                pose(world, s, hands)
                world.data.geom_xpos[floor] = m.geom_pos[floor]
                scn = viewer.user_scn
                scn.ngeom = 0
                add_leader_arrows(scn, world, s.leader_wrench, s.leader_point)
                if synthetic is not None:
                    t_first = s.t if t_first is None else t_first
                    apply_synthetic(viewer.perturb, world, synthetic, s.t - t_first, anchor)
                drag = drag_wrench(world, viewer.perturb, gains, limits) if link is not None else None
            if link is not None:
                sent = link.update(drag, s.t)
                if sent == "push":
                    log.debug("swarm view: push %s N", np.round(drag.force, 1).tolist() if drag else None)
                if drag is not None:
                    cut = f" (limited to {100 * drag.scale:.0f} %)" if drag.scale < 1 else ""
                    f, t = np.linalg.norm(drag.force), np.linalg.norm(drag.torque)
                    drag_text = f"pushing {f:.1f} N, {t:.1f} Nm{cut}"
                else:
                    drag_text = hint
            names, values = status_text(s, n, rtf, drag_text)
            viewer.set_texts(
                (mujoco.mjtFontScale.mjFONTSCALE_150, mujoco.mjtGridPos.mjGRID_TOPLEFT, names, values)
            )
            viewer.sync()
            frames += 1
            time.sleep(max(0.0, period - (time.monotonic() - t_loop)))
    except ViewError:
        code = 1
        raise
    finally:
        if link is not None:
            link.release()
        _close(viewer)
        pushes = f", {link.pushes} pushes, {link.releases} releases" if link is not None else ""
        log.info(
            f"swarm view: closed after {frames} frames{pushes}, {mirror.received} world states, "
            f"{mirror.rejected} rejected"
        )
    return code


def _close(viewer: Any, timeout: float = 5.0) -> None:
    """Close the window and wait for the viewer's thread to let go of its GL context: a process
    that exits while that thread tears down crashes in GLX."""
    viewer.close()
    deadline = time.monotonic() + timeout
    while viewer.is_running() and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(0.1)


# --- the command ----------------------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser) -> None:
    """`swarm view [--world W] [--zenoh-config FILE --leader-config FILE | --connect EP] ...`."""
    from launch.clients.options import wait_arg
    from launch.viz.scene import PRESETS

    p.add_argument("--world", default=keys.DEFAULT_WORLD, help="the world's name (default: the one running)")
    p.add_argument("--connect", help="tcp/HOST:PORT of a world without access control")
    p.add_argument("--zenoh-config", type=Path, help="the monitor's credential, DIR/zenoh/monitor.json5")
    p.add_argument(
        "--leader-config",
        type=Path,
        help="the leader's credential, DIR/zenoh/leader.json5 (else: only watch)",
    )
    p.add_argument("--watch", action="store_true", help="only watch: the mouse pushes nothing")
    wait_arg(p)
    p.add_argument(
        "--camera", default="iso", choices=sorted(PRESETS), help="the initial camera (default iso)"
    )
    p.add_argument(
        "--fps", type=float, default=DEFAULT_FPS, help=f"mirror updates per second (default {DEFAULT_FPS:g})"
    )
    p.add_argument(
        "--stiffness",
        type=float,
        default=DragGains().stiffness,
        help="the drag's spring, N/m (default %(default)g)",
    )
    p.add_argument(
        "--torsion",
        type=float,
        default=DragGains().torsion,
        help="the twist's spring, N·m/rad (default %(default)g)",
    )
    p.add_argument(
        "--nice",
        type=int,
        default=DEFAULT_NICE,
        help=f"CPU priority below the world's (default {DEFAULT_NICE})",
    )
    p.add_argument(
        "--synthetic-drag",
        type=float,
        nargs=3,
        metavar=("DX", "DY", "DZ"),
        help="drag the load as if by the mouse, towards where it was plus D (m, world): for tests and demos",
    )
    p.add_argument("--drag-at", type=float, default=1.0, help="the synthetic drag's start, sim s (default 1)")
    p.add_argument("--drag-for", type=float, default=2.0, help="the synthetic drag's length, s (default 2)")


def main(args: argparse.Namespace) -> int:
    """`swarm view`: every error is one line (the CLI's `one_line_errors`)."""
    from launch.run.worlds import find_target

    for name in ("fps", "stiffness", "torsion", "drag_at", "drag_for", "wait"):
        v = getattr(args, name)
        if not math.isfinite(v) or v < 0 or (name == "fps" and not 0 < v <= 240):
            raise UsageError(
                f"--{name.replace('_', '-')} must be a finite number ≥ 0 (fps: in (0, 240]), got {v}"
            )
    from swarm.transport import read_config_file

    for path in (args.zenoh_config, args.leader_config):
        if path is not None:
            read_config_file(path)  # missing or unreadable: one line, exit 2
    check_display()
    mon = find_target(args.connect, args.zenoh_config, args.world, "monitor")
    leader: tuple[str | None, Path | None] | None = None
    if not args.watch:
        if args.leader_config is not None:
            leader = (None, args.leader_config)
        elif args.zenoh_config is None:  # found (or --connect): the same world's leader
            lead = find_target(args.connect, None, args.world, "leader")
            leader = (lead.connect, lead.zenoh_config)
    synthetic = None
    if args.synthetic_drag is not None:
        offset = np.array(args.synthetic_drag, dtype=float)
        if not np.isfinite(offset).all() or np.linalg.norm(offset) > 2.0:
            raise UsageError("--synthetic-drag must be finite and at most 2 m")
        synthetic = SyntheticDrag(offset, args.drag_at, args.drag_for)
    if args.nice:
        try:
            os.nice(args.nice)
        except OSError:
            pass
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        return run_view(
            monitor=(mon.connect, mon.zenoh_config),
            leader=leader,
            world_name=mon.world,
            gains=DragGains(args.stiffness, args.torsion),
            fps=args.fps,
            camera=args.camera,
            synthetic=synthetic,
            stop=stop,
            wait_s=args.wait,
        )
    except ViewError as exc:
        log.error(f"swarm view: {exc}")
        return 1
