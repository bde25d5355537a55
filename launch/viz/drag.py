"""The mouse as the leader in `swarm view` (launch/viz/view.py, docs/view.md): a drag of the load as a
spring's wrench (`drag_wrench`), turned into the leader's pushes, renewals and release
(`LeaderLink`), and a synthetic drag for tests and demos."""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from swarm.config import LeaderLimits

if TYPE_CHECKING:
    from physics_server.world import World

log = logging.getLogger("swarm")

HOLD_S = 0.5  # s of sim time a push lasts unless renewed: how long a dead viewer's drag lingers
RENEW_S = 0.05  # s of sim time between renewals of a steady drag (20 per sim second)
MIN_GAP_S = 0.01  # s of sim time between pushes however fast the drag changes (≤ 100 per s)
RAMP_S = 0.05  # s: each push's ramp from the wrench before it
RELEASE_RAMP_S = 0.2  # s: the ramp down when the mouse lets go
LIMIT_MARGIN = 0.95  # a drag is cut to this fraction of the leader's limits (the server checks too)
CHANGE_N = 1.0  # N (or N·m): a change of the drag's wrench that is pushed before the renewal is due


class DragGains(NamedTuple):
    """The spring from the load to the mouse.

    Attributes:
        stiffness: N per m between the mouse's point and the load's CoM.
        torsion: N·m per rad between the mouse's orientation and the load's.
    """

    stiffness: float = 150.0
    torsion: float = 20.0


class Drag(NamedTuple):
    """A drag as the leader's push.

    Attributes:
        force: (3,) N, world axes.
        torque: (3,) N·m, world axes (besides the force's own moment about the CoM).
        at: (3,) m, where the mouse holds the load, in the load's frame.
        scale: the fraction of the spring's wrench left by the limits (1: none cut).
    """

    force: np.ndarray
    torque: np.ndarray
    at: np.ndarray
    scale: float


def drag_wrench(world: World, pert: Any, gains: DragGains, limits: LeaderLimits) -> Drag | None:
    """The leader's push for the mouse's perturbation `pert` (an MjvPerturb) of the posed
    `world`, or None when the mouse does not drag the load.

    Translation (mjPERT_TRANSLATE) pulls the load's CoM towards `pert.refpos` with `stiffness`;
    rotation (mjPERT_ROTATE) turns it towards `pert.refquat` with `torsion`. The push acts at
    the point the mouse grabbed (`pert.localpos`, load frame, kept within the load's box and the
    limits' margin) and is scaled down as a whole to `LIMIT_MARGIN` of the leader's force and
    moment limits, so a hard drag saturates instead of being refused."""
    import mujoco

    b = world.load_body
    if int(pert.select) != b or not int(pert.active):
        return None
    d, m = world.data, world.model
    force, torque = np.zeros(3), np.zeros(3)
    if int(pert.active) & int(mujoco.mjtPertBit.mjPERT_TRANSLATE):
        force = gains.stiffness * (np.asarray(pert.refpos, float) - d.xipos[b])
    if int(pert.active) & int(mujoco.mjtPertBit.mjPERT_ROTATE):
        err, rot = np.empty(4), np.empty(3)
        conj = d.xquat[b] * np.array([1.0, -1.0, -1.0, -1.0])
        mujoco.mju_mulQuat(err, np.asarray(pert.refquat, float), conj)
        mujoco.mju_quat2Vel(rot, err, 1.0)  # rotation vector of R_ref R_nowᵀ (world axes)
        torque = gains.torsion * rot
    bound = np.asarray(world.layout.load_half_size, float) + limits.point_margin_m
    at = np.clip(np.asarray(pert.localpos, float), -bound, bound)
    f, t = float(np.linalg.norm(force)), float(np.linalg.norm(torque))
    lever = float(np.linalg.norm(at - m.body_ipos[b]))
    scale = 1.0
    if f > 0:
        scale = min(scale, LIMIT_MARGIN * limits.max_force / f)
    if t + lever * f > 0:
        scale = min(scale, LIMIT_MARGIN * limits.max_torque / (t + lever * f))
    if not (math.isfinite(scale) and all(np.isfinite(force)) and all(np.isfinite(torque))):
        return None
    return Drag(force * scale, torque * scale, at, scale)


class LeaderLink:
    """Turns drags into the leader's pushes: a push when a drag starts or changes by more than
    `CHANGE_N`, renewed every `RENEW_S` of sim time while it lasts (each lasting `HOLD_S`), and a
    release when it ends. Times are the world's sim time, so the rate stays within the server's
    limit however fast or slow the world runs.

    Args:
        publish: puts one leader message (bytes) on the leader's key.
        limits: the world's leader limits (each push is checked against them before it goes).
    """

    def __init__(self, *, publish: Callable[[bytes], None], limits: LeaderLimits):
        self.publish, self.limits = publish, limits
        self.pushing = False
        self.sent_t = -math.inf
        self.last: Drag | None = None
        self.pushes = 0
        self.releases = 0
        self.limited = 0  # pushes cut by the limits

    def update(self, drag: Drag | None, t: float) -> str | None:
        """Push, renew or release for the drag now (None: no drag) at sim time `t` (s); returns
        what was sent ("push", "release") or None."""
        from launch.clients.leader import push_message

        if drag is None:
            return "release" if self.release() else None
        due = not self.pushing or t - self.sent_t >= RENEW_S
        if not due and self.last is not None and t - self.sent_t >= MIN_GAP_S:
            change = max(
                float(np.linalg.norm(drag.force - self.last.force)),
                float(np.linalg.norm(drag.torque - self.last.torque)),
            )
            due = change > CHANGE_N
        if not due:
            return None
        f, tq, at = drag.force.tolist(), drag.torque.tolist(), drag.at.tolist()
        msg = push_message(f, tq, at, "world", HOLD_S, RAMP_S, self.limits)
        self.publish(msg)
        self.pushing, self.sent_t, self.last = True, t, drag
        self.pushes += 1
        self.limited += drag.scale < 1.0
        return "push"

    def release(self) -> bool:
        """Let go of the load if a push is on; True if a release was sent."""
        from launch.clients.leader import release_message

        if not self.pushing:
            return False
        self.publish(release_message(RELEASE_RAMP_S))
        self.pushing, self.last, self.sent_t = False, None, -math.inf
        self.releases += 1
        return True


class SyntheticDrag(NamedTuple):
    """A drag as if by the mouse, for tests and demos: the load's CoM pulled towards where it
    was plus `offset` (m, world), from `start` s of sim time after the viewer's first world
    state, for `duration` s."""

    offset: np.ndarray
    start: float
    duration: float


def apply_synthetic(pert: Any, world: World, drag: SyntheticDrag, t: float, anchor: list[Any]) -> None:
    """Write the synthetic drag into `pert` as the viewer's mouse handling would; `t` is sim
    time since the viewer's first world state (s)."""
    import mujoco

    b = world.load_body
    if drag.start <= t < drag.start + drag.duration:
        if not anchor:
            anchor.append(world.data.xipos[b].copy())
            log.info(f"swarm view: synthetic drag of {drag.offset.tolist()} m from t={world.data.time:.2f} s")
        pert.select = b
        pert.active = int(mujoco.mjtPertBit.mjPERT_TRANSLATE)
        pert.localpos[:] = world.model.body_ipos[b]  # at the CoM: a pull, no lever
        pert.refpos[:] = anchor[0] + drag.offset
    elif anchor and int(pert.active):
        pert.active = 0
        pert.select = 0
        log.info(f"swarm view: synthetic drag ended at t={world.data.time:.2f} s")
