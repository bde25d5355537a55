"""A scenario's checks: what `swarm run` prints and records, each with the bound it tests."""

from __future__ import annotations

from typing import NamedTuple


class Check(NamedTuple):
    """One check of a run: `value` against `limit`, by `bound` ("≤", "≥", "=", or a range
    "in [lo, hi]", whose upper end is `limit`)."""

    name: str
    value: float
    limit: float
    passed: bool
    bound: str

    def describe(self) -> str:
        """The value and the bound it must meet, as the check line says them."""
        return describe(self.value, self.limit, self.bound)

    def renamed(self, name: str) -> Check:
        return self._replace(name=name)


def describe(value: float, limit: float, bound: str) -> str:
    """`3.6e-06 (must be ≤ 0.005)`; a range names both ends."""
    if bound.startswith("in "):
        return f"{value:.6g} (must be {bound})"
    if bound == "=":
        return f"{value:.6g} (must be {limit:.6g})"
    return f"{value:.6g} (must be {bound} {limit:.6g})"


def at_most(name: str, value: float, limit: float, rel: float = 0.0) -> Check:
    """`value` ≤ `limit`, up to a relative `rel` (for a value a limiter bounds exactly, whose
    float rounding may exceed it by an ulp or two)."""
    return Check(name, value, limit, bool(value <= limit * (1.0 + rel)), "≤")


def at_least(name: str, value: float, limit: float) -> Check:
    return Check(name, value, limit, bool(value >= limit), "≥")


def exactly(name: str, value: float, limit: float) -> Check:
    return Check(name, value, limit, bool(value == limit), "=")


def within(name: str, value: float, lo: float, hi: float) -> Check:
    """lo ≤ value ≤ hi; recorded with `hi` as its limit."""
    return Check(name, value, hi, bool(lo <= value <= hi), f"in [{lo:.6g}, {hi:.6g}]")
