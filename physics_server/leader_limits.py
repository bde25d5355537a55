"""The leader's pushes held to the world's leader limits on their worst case, on arrival
(`check_leader_limits`; the applied wrench is guarded again in physics_server/leader.py)."""

from __future__ import annotations

import numpy as np

from physics_server.world import World
from swarm import messages, wire
from swarm.config import LeaderLimits


def _load_geometry(world: World) -> tuple[np.ndarray, np.ndarray]:
    """The load's box half-sizes and its CoM, both in the load frame, as the model has them now."""
    return np.asarray(world.layout.load_half_size, float), world.model.body_ipos[world.load_body].copy()


def check_leader_limits(
    msg: messages.LeaderPush, limits: LeaderLimits, world: World | None = None, now: float = 0.0
) -> None:
    """Raise ProtocolError("range") if a leader push could exceed the configured limits at any tick.

    The worst case over the push: the force is at most |force| + |wobble| (each wobble component
    is an amplitude times a sine), and its moment about the CoM at most |torque| + |point − CoM|
    × that force; a rotation of the load changes neither length, as the point and the CoM are
    both fixed in the load frame. With `world`, the point must lie within the load's box plus
    `point_margin_m` and the lever is taken from the load's CoM (without it, from the load
    frame's origin); `start` may be at most `max_lead_s` after `now` (s of sim time)."""
    f, t = float(np.linalg.norm(msg.force)), float(np.linalg.norm(msg.torque))
    wobble = float(np.linalg.norm(msg.wobble))
    force = f + wobble
    if force > limits.max_force:
        what = f"up to {force:.1f} N (force {f:.1f} N + wobble {wobble:.1f} N)" if wobble else f"{f:.1f} N"
        raise wire.ProtocolError("range", f"leader force {what} exceeds the limit of {limits.max_force} N")
    if np.linalg.norm(msg.point) > 10.0:
        raise wire.ProtocolError("range", "leader point is more than 10 m from the load")
    com = np.zeros(3)
    if world is not None:
        half, com = _load_geometry(world)
        if (np.abs(msg.point) > half + limits.point_margin_m).any():
            p, h = (", ".join(f"{v:.3f}" for v in a) for a in (msg.point, half))
            raise wire.ProtocolError(
                "range",
                f"leader point ({p}) m is outside the load (half-sizes {h} m + {limits.point_margin_m} m)",
            )
    lever = float(np.linalg.norm(msg.point - com))
    moment = t + lever * force
    if moment > limits.max_torque:
        what = f"{t:.1f} N·m"
        if lever * force > 0:
            what = f"up to {moment:.1f} N·m about the CoM ({t:.1f} N·m + {lever:.3f} m × {force:.1f} N)"
        raise wire.ProtocolError(
            "range", f"leader torque {what} exceeds the limit of {limits.max_torque} N·m"
        )
    if msg.duration != float("inf") and msg.duration > limits.max_duration:
        raise wire.ProtocolError(
            "range", f"leader duration {msg.duration} s exceeds the limit of {limits.max_duration} s"
        )
    if msg.ramp < limits.min_ramp:
        raise wire.ProtocolError(
            "range", f"leader ramp {msg.ramp} s is below the minimum of {limits.min_ramp} s"
        )
    if msg.start - now > limits.max_lead_s:
        raise wire.ProtocolError(
            "range",
            f"leader start {msg.start} s is more than {limits.max_lead_s} s after the sim time {now:.3f} s",
        )
