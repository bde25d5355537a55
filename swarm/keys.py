"""Zenoh key expressions: the one place the key layout is spelled out. `world` names the run,
so several worlds can share a network.

    swarm/<world>/robot/<i>/sensors   server → agent i (its own readings only)
    swarm/<world>/robot/<i>/cmd       agent i → server
    swarm/<world>/robot/<i>/telemetry agent i → server (its own estimates, for the record only)
    swarm/<world>/leader/wrench       leader → server
    swarm/<world>/world/state         server → monitors (ground truth; never an agent)
    swarm/<world>/world/description   server → monitors, on query (the resolved config a viewer
                                      rebuilds the world from; never an agent)
    swarm/<world>/operator            operator → server (e.g. reset a stopped robot)
"""

from __future__ import annotations

DEFAULT_WORLD = "default"
ROOT = "swarm"


def world_prefix(world: str) -> str:
    return f"{ROOT}/{world}"


def everything(world: str) -> str:
    """Every key of a world."""
    return f"{world_prefix(world)}/**"


def sensors(world: str, robot: int) -> str:
    return f"{world_prefix(world)}/robot/{robot}/sensors"


def cmd(world: str, robot: int) -> str:
    return f"{world_prefix(world)}/robot/{robot}/cmd"


def telemetry(world: str, robot: int) -> str:
    """Agent i's report about itself (its estimates, its switches): only the server reads it."""
    return f"{world_prefix(world)}/robot/{robot}/telemetry"


def leader_wrench(world: str) -> str:
    return f"{world_prefix(world)}/leader/wrench"


def world_state(world: str) -> str:
    """Ground truth, for monitoring and recording only: no agent may subscribe to it."""
    return f"{world_prefix(world)}/world/state"


def world_description(world: str) -> str:
    """The server's queryable: the world's resolved configuration, for a viewer to rebuild the
    MuJoCo world it mirrors (launch/viz/view.py); monitors only."""
    return f"{world_prefix(world)}/world/description"


def operator(world: str) -> str:
    """Operator commands to the server (reset a stopped robot); the operator credential only."""
    return f"{world_prefix(world)}/operator"


def robot_of(key: str) -> int:
    """The robot index in `swarm/<world>/robot/<i>/...`; raises ValueError otherwise."""
    parts = key.split("/")
    if len(parts) < 5 or parts[0] != ROOT or parts[2] != "robot":
        raise ValueError(f"not a robot key: {key!r}")
    return int(parts[3])
