"""The operator's client: one command (reset a stopped robot, open or close its grasp),
validated, sent to a running world's server on the operator topic. Under access control only the
operator credential (DIR/zenoh/operator.json5) may put there (docs/access-control.md)."""

from __future__ import annotations

from pathlib import Path

from launch.clients import server as server_client
from swarm import keys, messages, protocol
from swarm.config import MAX_ROBOTS
from swarm.errors import UsageError


def operator_message(action: str, robot: int) -> bytes:
    """An operator's `action` (messages.OPERATOR_ACTIONS) for robot `robot`: "reset" its safe
    stop, "release" its grasp (it leaves the team), "grasp" the load again (it joins); the id
    must be 0 … MAX_ROBOTS − 1."""
    if not 0 <= robot < MAX_ROBOTS:
        raise UsageError(f"robot must be between 0 and {MAX_ROBOTS - 1}, got {robot}")
    if action not in messages.OPERATOR_ACTIONS:
        raise UsageError(f"unknown operator action {action!r} ({', '.join(messages.OPERATOR_ACTIONS)})")
    return protocol.encode_operator(action, robot)


def send(
    msg: bytes,
    world: str,
    connect: str | None = None,
    zenoh_config: Path | None = None,
    wait_s: float = server_client.DEFAULT_WAIT_S,
) -> str:
    """Put `msg` on the world's operator topic once a server listens; returns where it went."""
    return server_client.send(
        keys.operator(world), msg, world, connect, zenoh_config, wait_s, who="swarm robot", role="operator"
    )
