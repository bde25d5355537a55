"""A scenario's checks: (name, value, limit, passed) rows, as `swarm run` prints and records."""

from __future__ import annotations


def at_most(name: str, value: float, limit: float) -> tuple:
    return (name, value, limit, value <= limit)


def at_least(name: str, value: float, limit: float) -> tuple:
    return (name, value, limit, value >= limit)
