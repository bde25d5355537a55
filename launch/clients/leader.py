"""The leader's client: one push or release, validated, sent to a running world's server."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

from launch.clients import server as server_client
from swarm import keys, protocol
from swarm.config import LeaderLimits
from swarm.errors import UsageError


def _finite(name: str, values: Sequence[float]) -> None:
    if not all(math.isfinite(v) for v in values):
        raise UsageError(f"--{name} must be finite, got {' '.join(map(str, values))}")


def _ramp(ramp: float) -> None:
    if not math.isfinite(ramp) or ramp < 0:
        raise UsageError(f"--ramp must be a non-negative number, got {ramp}")


def push_message(
    force: Sequence[float],
    torque: Sequence[float],
    at: Sequence[float],
    frame: str,
    duration: float,
    ramp: float,
    limits: LeaderLimits,
    queued: bool = False,
) -> bytes:
    """A push checked against `limits` (the server checks again against its own); `queued`:
    it begins when what is scheduled has ended, instead of replacing the current push."""
    for name, v in (("force", force), ("torque", torque), ("at", at)):
        _finite(name, v)
    if math.isnan(duration) or duration <= 0:
        raise UsageError(f"--duration must be positive, got {duration}")
    _ramp(ramp)
    f = math.sqrt(sum(v * v for v in force))
    t = math.sqrt(sum(v * v for v in torque))
    if f > limits.max_force:
        raise UsageError(f"force {f:.1f} N exceeds --max-force {limits.max_force:g} N")
    if t > limits.max_torque:
        raise UsageError(f"torque {t:.1f} N·m exceeds --max-torque {limits.max_torque:g} N·m")
    if duration != math.inf and duration > limits.max_duration:
        raise UsageError(f"duration {duration:g} s exceeds --max-duration {limits.max_duration:g} s")
    return protocol.encode_leader("push", force, torque, at, frame, duration, ramp, queued=queued)


def release_message(ramp: float) -> bytes:
    _ramp(ramp)
    return protocol.encode_leader("release", ramp=ramp)


def send(
    msg: bytes,
    world: str,
    connect: str | None = None,
    zenoh_config: Path | None = None,
    wait_s: float = server_client.DEFAULT_WAIT_S,
) -> str:
    """Put `msg` on the world's leader topic once a server listens; returns where it went."""
    return server_client.send(
        keys.leader_wrench(world),
        msg,
        world,
        connect,
        zenoh_config,
        wait_s,
        who="swarm leader",
        role="leader",
    )
