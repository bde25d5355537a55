"""Zenoh key expressions. `world` names the run, so several worlds can share a network."""

from __future__ import annotations

DEFAULT_WORLD = "default"


def sensors(world: str, robot: int) -> str:
    return f"swarm/{world}/robot/{robot}/sensors"


def cmd(world: str, robot: int) -> str:
    return f"swarm/{world}/robot/{robot}/cmd"


def leader_wrench(world: str) -> str:
    return f"swarm/{world}/leader/wrench"


def world_state(world: str) -> str:
    """Ground truth, for monitoring and recording only: no agent may subscribe to it."""
    return f"swarm/{world}/world/state"


def robot_of(key: str) -> int:
    """The robot index in `swarm/<world>/robot/<i>/...`; raises ValueError otherwise."""
    parts = key.split("/")
    if len(parts) < 5 or parts[0] != "swarm" or parts[2] != "robot":
        raise ValueError(f"not a robot key: {key!r}")
    return int(parts[3])
