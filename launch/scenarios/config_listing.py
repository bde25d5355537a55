"""`swarm config SCENARIO`: a scenario's resolved configuration, every `--set` key with its value,
its default and what it means (the comment beside its field in swarm/config.py,
swarm/config_agent.py or launch/scenarios/scenario.py, which starts with its unit where it has one)."""

from __future__ import annotations

import dataclasses
import functools
import inspect
import re
import typing
from typing import Any, NamedTuple

from launch.scenarios.scenario import TABLES, Scenario
from swarm.config_tables import defaults_table, table_fields, to_table

_FIELD_LINE = re.compile(r"^\s+(\w+):[^#]*?(?:#\s*(.*))?$")


class Key(NamedTuple):
    key: str  # section.key, as --set takes it
    value: Any
    default: Any
    doc: str


@functools.cache
def _comments(cls: type) -> dict[str, str]:
    """Field name → the comment on the line that declares it (read once per class)."""
    out = {}
    for line in inspect.getsource(cls).splitlines():
        m = _FIELD_LINE.match(line)
        if m and m.group(2):
            out[m.group(1)] = m.group(2).strip()
    return out


def _doc(cls: type, path: tuple[str, ...]) -> str:
    """The comment of the field at `path` (attribute names through nested dataclasses)."""
    for name in path[:-1]:
        cls = typing.get_type_hints(cls)[name]
    return _comments(cls).get(path[-1], "")


def listing(scn: Scenario) -> list[Key]:
    """Every key of every section, in order."""
    tables = scn.config.to_tables() | {"checks": to_table(scn.checks)}
    out = []
    for section, cls in TABLES.items():
        assert dataclasses.is_dataclass(cls)
        defaults = defaults_table(cls)
        for key, (_, _, path) in table_fields(cls).items():
            out.append(Key(f"{section}.{key}", tables[section][key], defaults[key], _doc(cls, path)))
    return out


def _show(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, list):
        return "[" + ", ".join(_show(x) for x in v) + "]"
    return str(v)


def lines(scn: Scenario) -> list[str]:
    """One line per key: `key = value` (`*` where it differs from the default, then the
    default), and its meaning."""
    rows = listing(scn)
    width = max(len(r.key) + 3 + len(_show(r.value)) for r in rows)
    out = []
    for r in rows:
        changed = r.value != r.default
        left = f"{r.key} = {_show(r.value)}"
        mark = f"* (default {_show(r.default)})" if changed else ""
        doc = f"  # {r.doc}" if r.doc else ""
        out.append(f"{left:<{width}}  {mark}{doc}".rstrip())
    return out
