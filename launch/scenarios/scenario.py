"""Scenarios: TOML files under launch/scenarios/, resolved once into a typed `Scenario`.

A scenario file has a table per section of `swarm.config.SwarmConfig` (`[agent]`, `[load]`, ...),
plus what only the launcher uses: `[[leader.script]]` (the leader's pushes), `[checks]` (the
experiment's thresholds, `Checks`) and `[[variants]]` (runs of the same scenario with their own
overrides, e.g. a baseline). Every key has a default, so a file and `--set KEY=VALUE` can only
name known keys, and each value is parsed to its field's type. Problems raise `ConfigError`.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from swarm.config import DEFAULT_RAMP_S, DEFAULT_WOBBLE_PERIOD_S, SECTIONS, SwarmConfig, set_key
from swarm.config_tables import (
    ConfigError,
    coerce,
    defaults_table,
    from_table,
    one_of,
    table_fields,
    to_table,
)

SCENARIO_DIR = Path(__file__).resolve().parent
# each kind has its metrics and checks in launch/experiments/<kind>.py
KINDS = tuple("hold fig2 fig3 fig4 estimate mismatch share fig5 carry leave_join bump course".split())
SCRIPT_KEYS = {"t", "label", "per_robot"} | set(  # t: s of sim time; the rest, the push itself
    "force torque at frame duration ramp action wobble wobble_period until_angle_deg".split()
)


@dataclass(frozen=True)
class Checks:
    """The `[checks]` table: pass/fail thresholds of the experiments (launch/experiments/)."""

    drift_max_m: float = 0.005  # m: hold, largest load drift
    # fig2
    remain_rejected_max: float = 0.1  # fraction of a rejected push's motion that remains
    remain_followed_min: float = 0.8  # fraction of a followed push's motion that remains
    ratio_min: float = 10.0  # followed / rejected remaining motion
    cross_drift_max_m: float = 0.005  # m: motion along dimensions not pushed
    cross_drift_max_rad: float = 0.02  # rad
    # fig3
    roll_min_deg: float = 80.0  # deg: the roll the leader achieves
    offaxis_max_m: float = 0.01  # m: off-axis motion of the decoupled arm
    offaxis_ratio_max: float = 0.2  # decoupled / free off-axis motion
    # fig4
    roll_rejected_max_deg: float = 2.0  # deg: a roll push in d0
    torque_step_max_nm: float = 1.0  # N·m: largest commanded torque step
    key_turn_min_deg: float = 80.0  # deg: the key's turn in d1
    # estimate
    mass_error_max: float = 0.05  # relative
    com_error_max: float = 0.10  # relative
    converge_max_s: float = 5.0  # s
    # leave_join: the path is still followed
    travel_min_m: float = 0.2  # m: the load's travel along the leader's force
    lateral_drift_max_m: float = 0.05  # m: across it
    heading_error_max_deg: float = 10.0  # deg: the load's velocity against the leader's force
    # course (issue 28)
    path_error_max_m: float = 0.05  # m: the load's reference point off the course
    time_ratio_max: float = 1.5  # the time to the goal over the course's length at cruise speed
    # bump
    bump_drift_max_m: float = 0.01  # m: the load's drift once the leader has let go
    # every run: robots latched into a safe stop that the scenario expects (e.g. a fault test)
    expected_stops: int = 0
    # real time: the largest fraction of robot-ticks that held a torque (no command young enough;
    # issue 26's target for one and two robots). Lockstep never holds: every command is awaited
    held_max_frac: float = 0.001


@dataclass(frozen=True)
class Variant:
    """One run of a scenario with its own `--set` overrides; `report_only`: measured, not judged."""

    name: str
    sets: tuple[str, ...] = ()
    report_only: bool = False


TABLES: dict[str, type] = dict(SECTIONS, checks=Checks)


@dataclass(frozen=True)
class Scenario:
    """A resolved scenario: the processes' shared configuration, and what the launcher needs."""

    config: SwarmConfig
    checks: Checks
    script: tuple[dict[str, Any], ...] = ()
    variants: tuple[Variant, ...] = ()

    @property
    def name(self) -> str:
        return self.config.scenario.name

    @property
    def kind(self) -> str:
        return self.config.scenario.kind

    @property
    def duration(self) -> float:
        return self.config.scenario.duration

    @property
    def robots(self) -> int:
        return self.config.robots.count

    def tables(self) -> dict[str, dict[str, Any]]:
        """Every section as a flat table (what a scenario file says, resolved)."""
        out = self.config.to_tables()
        out["checks"] = to_table(self.checks)
        return out

    def with_sets(self, sets: tuple[str, ...] | list[str]) -> Scenario:
        tables = self.tables()
        for s in sets:
            _set(tables, s)
        return _build(tables, self.script, (), "--set")

    def variant(self, v: Variant) -> Scenario:
        """This scenario with a variant's overrides on top (and no variants of its own)."""
        return self.with_sets(v.sets)

    def without_script(self) -> Scenario:
        return dataclasses.replace(self, script=())


def scenario_path(name: str) -> Path:
    p = Path(name)
    if p.suffix == ".toml" and p.is_file():
        return p
    p = SCENARIO_DIR / f"{name}.toml"
    if not p.is_file():
        raise ConfigError(f"unknown scenario {name!r} (known: {', '.join(scenario_names())})")
    return p


def scenario_names() -> list[str]:
    return sorted(q.stem for q in SCENARIO_DIR.glob("*.toml"))


def scenario_summaries(width: int = 84) -> dict[str, str]:
    """Each scenario's first sentence, from the comment that opens its file."""
    out = {}
    for name in scenario_names():
        head = []
        for line in (SCENARIO_DIR / f"{name}.toml").read_text().splitlines():
            if not line.startswith("#"):
                break
            head.append(line.lstrip("# ").strip())
        text = " ".join(head)
        first = re.split(r"(?<!Fig)(?<!eq)(?<!e\.g)(?<!i\.e)\. ", text)[0].rstrip(".")
        out[name] = first if len(first) <= width else first[: width - 1].rstrip() + "…"
    return out


def load_scenario(
    name: str,
    robots: int | None = None,
    duration: float | None = None,
    sets: tuple[str, ...] | list[str] = (),
) -> Scenario:
    """Scenario `name` (or a .toml path) with CLI options and overrides applied."""
    path = scenario_path(name)
    try:
        table = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        why = str(exc)
        raise ConfigError(f"{path} is not valid TOML: {why[:1].lower()}{why[1:]}") from None
    variants = _variants(table.pop("variants", []), path.name)
    leader = table.get("leader")
    script = leader.pop("script", []) if isinstance(leader, dict) else []
    tables = {s: defaults_table(cls) for s, cls in TABLES.items()}
    _merge(tables, table, path.name)
    tables["scenario"]["name"] = tables["scenario"]["name"] or path.stem
    for s in sets:
        _set(tables, s)
    if robots is not None:
        tables["robots"]["count"] = robots
    if duration is not None:
        tables["scenario"]["duration"] = duration
    scn = _build(tables, _script(script, path.name), variants, path.name)
    for v in variants:  # every variant must resolve too
        scn.variant(v)
    return scn


def _build(
    tables: dict[str, dict[str, Any]],
    script: tuple[dict[str, Any], ...],
    variants: tuple[Variant, ...],
    source: str,
) -> Scenario:
    checks = from_table(Checks, tables.get("checks", {}), "checks", source)
    config = SwarmConfig.from_tables({k: v for k, v in tables.items() if k != "checks"}, source)
    one_of("scenario.kind", config.scenario.kind, KINDS)
    return Scenario(config, checks, script, variants)


def _set(tables: dict[str, dict[str, Any]], assignment: str) -> None:
    if assignment.split("=", 1)[0].strip() == "leader.script":
        raise ConfigError("leader.script cannot be set from the command line; edit the scenario")
    set_key(tables, assignment, TABLES)


def _merge(tables: dict[str, dict[str, Any]], table: dict[str, Any], source: str) -> None:
    for section, values in table.items():
        if section not in TABLES:
            raise ConfigError(f"{source}: unknown section [{section}]")
        if not isinstance(values, dict):
            raise ConfigError(f"{source}: [{section}] must be a table")
        spec = table_fields(TABLES[section])
        for key, value in values.items():
            if key not in spec:
                raise ConfigError(f"{source}: unknown key {section}.{key}")
            v = coerce(f"{section}.{key}", spec[key][0], value)
            tables[section][key] = list(v) if isinstance(v, tuple) else v


def _script(events: Any, source: str) -> tuple[dict[str, Any], ...]:
    """`[[leader.script]]`: the leader's pushes, each a table with `t` (s of sim time)."""
    if not isinstance(events, list):
        raise ConfigError(f"{source}: leader.script must be an array of tables")
    out = []
    for i, ev in enumerate(events):
        if not isinstance(ev, dict) or not set(ev) <= SCRIPT_KEYS or "t" not in ev:
            raise ConfigError(
                f"leader.script[{i}]: expected a table with t and some of "
                f"{', '.join(sorted(SCRIPT_KEYS - {'t'}))}"
            )
        out.append(copy.deepcopy(ev))
    return tuple(out)


def _variants(variants: Any, source: str) -> tuple[Variant, ...]:
    if not isinstance(variants, list):
        raise ConfigError(f"{source}: variants must be an array of tables")
    out = []
    for i, v in enumerate(variants):
        if not isinstance(v, dict) or set(v) - {"name", "set", "report_only"} or "name" not in v:
            raise ConfigError(
                f"{source}: variants[{i}] needs a name, and optionally a set list and report_only"
            )
        sets = v.get("set", [])
        if not isinstance(sets, list) or not all(isinstance(s, str) for s in sets):
            raise ConfigError(f"{source}: variants[{i}].set must be a list of KEY=VALUE strings")
        out.append(Variant(str(v["name"]), tuple(sets), bool(v.get("report_only", False))))
    return tuple(out)


def event_ramp(ev: dict[str, Any]) -> float:
    return float(ev.get("ramp", DEFAULT_RAMP_S))


def event_duration(ev: dict[str, Any]) -> float:
    return float(ev.get("duration", math.inf))


def event_wobble_period(ev: dict[str, Any]) -> float:
    return float(ev.get("wobble_period", DEFAULT_WOBBLE_PERIOD_S))
