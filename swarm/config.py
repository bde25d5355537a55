"""Scenario configuration: TOML files under launch/scenarios/, layered on typed defaults.

Every key has a default, so a scenario file and `--set KEY=VALUE` overrides can only name known
keys, and each value is parsed to the default's type. Problems raise `ConfigError` (one line).
"""

from __future__ import annotations

import copy
import math
import sys
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from swarm.robot_description import NEUTRAL_Q

SCENARIO_DIR = Path(__file__).resolve().parent.parent / "launch" / "scenarios"


class ConfigError(ValueError):
    """A bad scenario file, key or value."""


DEFAULTS: dict[str, dict[str, Any]] = {
    "scenario": {"name": "", "kind": "hold", "duration": 4.0, "world": "default"},
    # layout: "ring" (around a square plate) or "rows" (two rows along a beam's long sides)
    "robots": {"count": 4, "layout": "ring", "grasp_q": [float(x) for x in NEUTRAL_Q],
               "spacing": 0.7},
    # mobile: each Panda on an omnidirectional base (planar x, y, yaw; velocity driven)
    "robot": {"mobile": False, "base_mass": 40.0, "base_max_speed": 0.5, "base_max_yaw_rate": 0.8},
    # mass 0 means share_per_robot × count; com is in the load frame (m)
    "load": {"mass": 0.0, "share_per_robot": 2.0, "com": [0.0, 0.0, 0.0]},
    # grasp_close_s < 0: the hands hold the load from the start; else the welds close then.
    # support: a block under the load, lowered from support_lower_s at support_speed (m/s).
    "world": {"weld_solref": [0.004, 1.0], "weld_solimp": [0.99, 0.999, 0.001, 0.5, 2.0],
              "grasp_close_s": -1.0, "support": False, "support_lower_s": 1.0,
              "support_speed": 0.05, "support_drop_m": 0.15},
    "sensors": {"noise": True, "q": 1e-5, "dq": 1e-3, "tau": 0.05, "tau_bias": 0.1,
                "force": 0.1, "force_bias": 0.5, "torque": 0.005, "torque_bias": 0.02, "base_vel": 1e-3, "heading": 1e-3},
    "server": {"mode": "lockstep", "command_timeout_s": 0.5, "state_rate_hz": 100.0,
               "ready_timeout_s": 60.0},
    "leader": {"max_force": 200.0, "max_torque": 50.0, "max_duration": 600.0, "min_ramp": 0.0,
               "script": []},
    "agent": {
        "controller": "decoupled", "share_mass": -1.0, "share_com": [0.0, 0.0, 0.0],
        "mass_bias": 0.0, "preset": "default",
        # inertial estimation: "none" (the configured share), "excite" (§5.1, one robot) or
        # "share" (a team member takes over its own share after its grasp closes)
        "estimation": "none", "excite_s": 5.0, "excite_after_s": 0.3,
        # decoupled law (SI defaults; the reasons are in README, "Controller gains")
        "contexts": ["110001"], "alpha": 1.0, "deadband_force": 0.3, "deadband_torque": 0.03, "dx_pos": 100.0, "dx_rot": 5.0,
        "ke_pos": 800.0, "ke_rot": 2.0, "gamma": 2.5, "ke_window_s": 0.2, "m_max": 3.0,
        "null_stiffness": "cartesian", "kn_pos": 3000.0, "kn_rot": 60.0, "dn_pos": 100.0,
        "dn_rot": 8.0, "kv": [240.0, 120.0, 120.0, 120.0, 120.0, 120.0, 120.0], "bv": 0.2,
        "k_posture": 10.0, "d_self": 4.0,
        # context switching (§5.1)
        "t_th": 1.5, "w_th_force": 5.0, "w_th_torque": 0.5, "refractory_s": 1.5,
        "switch_blend_s": 0.05, "switch_filter_hz": 1.5,
        # "auto": as `estimation` says; "known": the true share, taken when the grasp closes;
        # "estimate": the agent's own estimate (estimation = "share")
        "share": "auto", "mobile": False,  # mobile: copied from robot.mobile by the launcher
        # mobile base drive (§5.2): the base follows the TCP's offset from its start in the
        # horizontal task dimensions (1/s), with limited acceleration
        "base_gain": 1.5, "base_yaw_gain": 1.0, "base_accel": 1.0, "base_yaw_accel": 1.0,
        # guiding-wrench estimate
        "wrench_source": "ft", "wrench_filter_hz": 16.0, "observer_gain": 50.0, "tare_s": 0.2,
        # baselines and the hold law
        "free_damping": 0.5, "k_pos": 2000.0, "k_rot": 100.0, "d_pos": 150.0, "d_rot": 6.0,
        "d_posture": 1.0,
    },
    "checks": {"drift_max_m": 0.005,
               # fig2
               "remain_rejected_max": 0.1, "remain_followed_min": 0.8, "ratio_min": 10.0,
               "cross_drift_max_m": 0.005, "cross_drift_max_rad": 0.02,
               # fig3
               "roll_min_deg": 80.0, "offaxis_max_m": 0.01, "offaxis_ratio_max": 0.2,
               # fig4
               "roll_rejected_max_deg": 2.0, "torque_step_max_nm": 1.0, "key_turn_min_deg": 80.0,
               # estimate
               "mass_error_max": 0.05, "com_error_max": 0.10, "converge_max_s": 5.0},
}
MODES = ("lockstep", "realtime")
KINDS = ("hold", "fig2", "fig3", "fig4", "estimate", "mismatch", "share", "fig5", "carry")  # each has its metrics in launch/experiments/
LAYOUTS = ("ring", "rows")
CONTROLLERS = ("decoupled", "free", "amplify", "hold")
PRESETS = ("default", "paper")
WRENCH_SOURCES = ("ft", "joint")
SCRIPT_KEYS = {"t", "force", "torque", "at", "frame", "duration", "ramp", "action", "wobble",
               "wobble_period", "until_angle_deg", "label", "per_robot"}


def scenario_path(name: str) -> Path:
    p = Path(name)
    if p.suffix == ".toml" and p.is_file():
        return p
    p = SCENARIO_DIR / f"{name}.toml"
    if not p.is_file():
        known = ", ".join(sorted(q.stem for q in SCENARIO_DIR.glob("*.toml")))
        raise ConfigError(f"unknown scenario {name!r} (known: {known})")
    return p


def _coerce(key: str, default: Any, value: Any) -> Any:
    """`value` (from TOML or a --set string) converted to the type of `default`."""
    if isinstance(value, str) and not isinstance(default, str):
        text = value.strip()
        if isinstance(default, bool):
            if text.lower() not in ("true", "false", "1", "0", "yes", "no", "on", "off"):
                raise ConfigError(f"{key}: expected true or false, got {value!r}")
            return text.lower() in ("true", "1", "yes", "on")
        if isinstance(default, list):
            value = [v for v in text.split(",") if v.strip()] if text else []
        else:
            value = text
    try:
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise TypeError
            return value
        if isinstance(default, int):
            if isinstance(value, bool) or isinstance(value, float) and not value.is_integer():
                raise TypeError
            return int(value)
        if isinstance(default, float):
            if isinstance(value, bool):
                raise TypeError
            v = float(value)
            if not math.isfinite(v):
                raise ConfigError(f"{key}: must be finite, got {value!r}")
            return v
        if isinstance(default, str):
            if not isinstance(value, str):
                raise TypeError
            return value
        if isinstance(default, list):
            if not isinstance(value, list):
                raise TypeError
            if default and isinstance(default[0], float) or key.endswith(("com", "_q", "solref", "solimp")):
                out = [float(v) for v in value]
                if not all(math.isfinite(v) for v in out):
                    raise ConfigError(f"{key}: must be finite, got {value!r}")
                return out
            return list(value)
    except ConfigError:
        raise
    except (TypeError, ValueError):
        raise ConfigError(f"{key}: cannot use {value!r} as {type(default).__name__}") from None
    raise ConfigError(f"{key}: unsupported type")


def _merge(cfg: dict, table: dict, source: str) -> None:
    for section, values in table.items():
        if section not in DEFAULTS:
            raise ConfigError(f"{source}: unknown section [{section}]")
        if not isinstance(values, dict):
            raise ConfigError(f"{source}: [{section}] must be a table")
        for key, value in values.items():
            if key not in DEFAULTS[section]:
                raise ConfigError(f"{source}: unknown key {section}.{key}")
            cfg[section][key] = _coerce(f"{section}.{key}", DEFAULTS[section][key], value)


def set_key(cfg: dict, assignment: str) -> None:
    """Apply one `section.key=value` override."""
    if "=" not in assignment:
        raise ConfigError(f"--set expects KEY=VALUE, got {assignment!r}")
    dotted, value = assignment.split("=", 1)
    parts = dotted.strip().split(".")
    if len(parts) != 2 or parts[0] not in DEFAULTS or parts[1] not in DEFAULTS[parts[0]]:
        raise ConfigError(f"unknown key {dotted.strip()!r}")
    section, key = parts
    if key == "script":
        raise ConfigError("leader.script cannot be set from the command line; edit the scenario")
    cfg[section][key] = _coerce(dotted, DEFAULTS[section][key], value)


def load_scenario(name: str, robots: int | None = None, duration: float | None = None,
                  sets: list[str] = ()) -> dict:
    """The resolved configuration of scenario `name` with CLI options and overrides applied."""
    path = scenario_path(name)
    try:
        table = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path.name}: invalid TOML ({exc})") from None
    cfg = copy.deepcopy(DEFAULTS)
    variants = table.pop("variants", [])
    _merge(cfg, table, path.name)
    cfg["variants"] = _variants(variants, path.name)
    cfg["scenario"]["name"] = cfg["scenario"]["name"] or path.stem
    for s in sets:
        set_key(cfg, s)
    if robots is not None:
        cfg["robots"]["count"] = robots
    if duration is not None:
        cfg["scenario"]["duration"] = duration
    validate(cfg)
    return cfg


def _variants(variants, source: str) -> list[dict]:
    """`[[variants]]`: runs of the same scenario with their own overrides, e.g. a baseline."""
    if not isinstance(variants, list):
        raise ConfigError(f"{source}: variants must be an array of tables")
    out = []
    for i, v in enumerate(variants):
        if not isinstance(v, dict) or set(v) - {"name", "set", "report_only"} or "name" not in v:
            raise ConfigError(f"{source}: variants[{i}] needs a name, and optionally a set list "
                              "and report_only")
        sets = v.get("set", [])
        if not isinstance(sets, list) or not all(isinstance(s, str) for s in sets):
            raise ConfigError(f"{source}: variants[{i}].set must be a list of KEY=VALUE strings")
        out.append({"name": str(v["name"]), "set": sets,
                    "report_only": bool(v.get("report_only", False))})
    return out


def variant_config(cfg: dict, variant: dict) -> dict:
    """The configuration of one variant: the scenario with the variant's overrides on top."""
    out = copy.deepcopy({k: v for k, v in cfg.items() if k != "variants"})
    for s in variant["set"]:
        set_key(out, s)
    out["variants"] = []
    validate(out)
    return out


def validate(cfg: dict) -> None:
    n = cfg["robots"]["count"]
    if not 1 <= n <= 16:
        raise ConfigError(f"robots: must be between 1 and 16, got {n}")
    for v in cfg.get("variants", []):
        probe = copy.deepcopy({k: val for k, val in cfg.items() if k != "variants"})
        for s in v["set"]:
            set_key(probe, s)
        check_agent(probe["agent"])
    if cfg["scenario"]["duration"] <= 0:
        raise ConfigError("scenario.duration must be positive")
    if cfg["scenario"]["kind"] not in KINDS:
        raise ConfigError(f"scenario.kind must be one of {', '.join(KINDS)}, got {cfg['scenario']['kind']!r}")
    if cfg["server"]["mode"] not in MODES:
        raise ConfigError(f"server.mode must be one of {', '.join(MODES)}")
    if cfg["robots"]["layout"] not in LAYOUTS:
        raise ConfigError(f"robots.layout must be one of {', '.join(LAYOUTS)}")
    check_agent(cfg["agent"])
    for key, length in (("load.com", 3), ("robots.grasp_q", 7),
                        ("world.weld_solref", 2), ("world.weld_solimp", 5)):
        section, k = key.split(".")
        if len(cfg[section][k]) != length:
            raise ConfigError(f"{key}: expected {length} numbers, got {len(cfg[section][k])}")
    if cfg["load"]["mass"] < 0 or load_mass(cfg) <= 0:
        raise ConfigError("load.mass must be positive (or 0 for share_per_robot × robots)")
    r = cfg["robot"]
    if r["base_mass"] <= 0 or r["base_max_speed"] <= 0 or r["base_max_yaw_rate"] <= 0:
        raise ConfigError("robot.base_mass, base_max_speed and base_max_yaw_rate must be positive")
    if cfg["robots"]["spacing"] < 0.5:
        raise ConfigError(f"robots.spacing must be at least 0.5 m (bases collide), got {cfg['robots']['spacing']}")
    if cfg["server"]["command_timeout_s"] <= 0:
        raise ConfigError("server.command_timeout_s must be positive")
    for i, ev in enumerate(cfg["leader"]["script"]):
        if not isinstance(ev, dict) or not set(ev) <= SCRIPT_KEYS or "t" not in ev:
            raise ConfigError(f"leader.script[{i}]: expected a table with t and some of "
                              f"{', '.join(sorted(SCRIPT_KEYS - {'t'}))}")


def load_mass(cfg: dict) -> float:
    m = cfg["load"]["mass"]
    return m if m > 0 else cfg["load"]["share_per_robot"] * cfg["robots"]["count"]


def agent_config(values: dict) -> dict:
    """An agent's own table (from the launcher's file) checked against the [agent] defaults."""
    if not isinstance(values, dict):
        raise ConfigError("agent config must be a table")
    cfg = copy.deepcopy(DEFAULTS)
    _merge(cfg, {"agent": values}, "agent config")
    check_agent(cfg["agent"])
    return cfg["agent"]


def check_agent(a: dict) -> None:
    """Values of the [agent] table that types alone do not check."""
    for key, choices in (("controller", CONTROLLERS), ("preset", PRESETS),
                         ("estimation", ("none", "excite", "share")),
                         ("share", ("auto", "known", "estimate")),
                         ("wrench_source", WRENCH_SOURCES), ("null_stiffness", ("cartesian", "joint"))):
        if a[key] not in choices:
            raise ConfigError(f"agent.{key} must be one of {', '.join(choices)}, got {a[key]!r}")
    if len(a["share_com"]) != 3:
        raise ConfigError(f"agent.share_com: expected 3 numbers, got {len(a['share_com'])}")
    if len(a["kv"]) != 7:
        raise ConfigError(f"agent.kv: expected 7 numbers, got {len(a['kv'])}")
    if not a["contexts"]:
        raise ConfigError("agent.contexts: give at least one context, e.g. 110001")
    for c in a["contexts"]:
        if not isinstance(c, str) or len(c) != 6 or set(c) - {"0", "1"}:
            raise ConfigError(f"agent.contexts: {c!r} is not six 0/1 digits (x y z roll pitch yaw)")
    for key in ("dx_pos", "dx_rot", "t_th", "wrench_filter_hz", "switch_blend_s", "ke_window_s"):
        if a[key] <= 0:
            raise ConfigError(f"agent.{key} must be positive, got {a[key]}")
