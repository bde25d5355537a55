"""How a section of the configuration (swarm/config.py) is checked and stored: `ConfigError` (one
line naming the key), the checks a section's `__post_init__` makes, and a dataclass as its flat
table and back (`to_table`, `from_table`), each value coerced to its field's type."""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Mapping
from typing import Any, TypeVar


class ConfigError(ValueError):
    """A bad scenario file, key or value (one line)."""


T = TypeVar("T")


def require(ok: bool, message: str) -> None:
    if not ok:
        raise ConfigError(message)


def one_of(key: str, value: str, choices: tuple[str, ...]) -> None:
    require(value in choices, f"{key} must be one of {', '.join(choices)}, got {value!r}")


def positive(section: str, obj: object, *names: str) -> None:
    for name in names:
        v = getattr(obj, name)
        require(v > 0, f"{section}.{name} must be positive, got {v}")


def non_negative(section: str, obj: object, *names: str) -> None:
    for name in names:
        v = getattr(obj, name)
        require(v >= 0, f"{section}.{name} must not be negative, got {v}")


def check_length(key: str, values: tuple[float, ...], n: int) -> None:
    require(len(values) == n, f"{key}: expected {n} numbers, got {len(values)}")


FieldSpec = tuple[Any, Any, tuple[str, ...]]  # (type, default, attribute path)
_FIELD_CACHE: dict[type, dict[str, FieldSpec]] = {}


def table_fields(cls: type) -> dict[str, FieldSpec]:
    """Flat key → (type, default, attribute path) of a dataclass, nested ones flattened."""
    if cls in _FIELD_CACHE:
        return _FIELD_CACHE[cls]
    hints = typing.get_type_hints(cls)
    out: dict[str, FieldSpec] = {}
    for f in dataclasses.fields(cls):
        typ = hints[f.name]
        if dataclasses.is_dataclass(typ):
            for key, (t, d, path) in table_fields(typing.cast(type, typ)).items():
                assert key not in out, f"{cls.__name__}: key {key} twice"
                out[key] = (t, d, (f.name, *path))
        else:
            key = f.metadata.get("key", f.name)
            assert key not in out, f"{cls.__name__}: key {key} twice"
            out[key] = (typ, f.default, (f.name,))
    _FIELD_CACHE[cls] = out
    return out


def defaults_table(cls: type) -> dict[str, Any]:
    """The flat table of `cls`'s defaults (lists for tuples, as in TOML and JSON)."""
    return {k: plain(d) for k, (_, d, _) in table_fields(cls).items()}


def keys_of(cls: type) -> tuple[str, ...]:
    return tuple(table_fields(cls))


def plain(v: Any) -> Any:
    return list(v) if isinstance(v, tuple) else v


def to_table(obj: Any) -> dict[str, Any]:
    """A dataclass as its flat table (JSON- and TOML-ready)."""
    out = {}
    for key, (_, _, path) in table_fields(type(obj)).items():
        v = obj
        for name in path:
            v = getattr(v, name)
        out[key] = plain(v)
    return out


def from_table(cls: type[T], table: Any, section: str, source: str = "config") -> T:
    """`cls` from its flat table: unknown keys refused, values coerced to the field types,
    missing keys at their defaults, then validated."""
    if not isinstance(table, Mapping):
        raise ConfigError(f"{source}: [{section}] must be a table")
    spec = table_fields(cls)
    values: dict[tuple[str, ...], Any] = {}
    for key, value in table.items():
        if key not in spec:
            raise ConfigError(f"{source}: unknown key {section}.{key}")
        typ, _, path = spec[key]
        values[path] = coerce(f"{section}.{key}", typ, value)
    try:
        return _build(cls, values, ())
    except (TypeError, ValueError) as exc:  # a validation in __post_init__
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"{source}: [{section}]: {exc}") from None


def _build(cls: type[T], values: dict[tuple[str, ...], Any], prefix: tuple[str, ...]) -> T:
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for f in dataclasses.fields(typing.cast(Any, cls)):
        path = (*prefix, f.name)
        if dataclasses.is_dataclass(hints[f.name]):
            kwargs[f.name] = _build(hints[f.name], values, path)
        elif path in values:
            kwargs[f.name] = values[path]
    return cls(**kwargs)


_TRUE, _FALSE = ("true", "1", "yes", "on"), ("false", "0", "no", "off")


def coerce(key: str, typ: Any, value: Any) -> Any:
    """`value` (from TOML, JSON or a --set string) converted to the field type `typ`."""
    sequence = typing.get_origin(typ) is tuple
    if isinstance(value, str) and typ is not str:
        text = value.strip()
        if typ is bool:
            if text.lower() not in _TRUE + _FALSE:
                raise ConfigError(f"{key}: expected true or false, got {value!r}")
            return text.lower() in _TRUE
        value = [v for v in text.split(",") if v.strip()] if sequence else text
    try:
        if typ is bool:
            if not isinstance(value, bool):
                raise TypeError
            return value
        if typ is int:
            if isinstance(value, bool) or isinstance(value, float) and not value.is_integer():
                raise TypeError
            return int(value)
        if typ is float:
            if isinstance(value, bool):
                raise TypeError
            v = float(value)
            require(math.isfinite(v), f"{key}: must be finite, got {value!r}")
            return v
        if typ is str:
            if not isinstance(value, str):
                raise TypeError
            return value
        if sequence:
            if not isinstance(value, (list, tuple)):
                raise TypeError
            item = typing.get_args(typ)[0]
            if item is float:  # nested lists (TOML's [[x, y], …]) are read flat
                flat = [x for v in value for x in (v if isinstance(v, (list, tuple)) else [v])]
                out = tuple(float(v) for v in flat)
                require(all(math.isfinite(v) for v in out), f"{key}: must be finite, got {value!r}")
                return out
            return tuple(v.strip() if isinstance(v, str) else v for v in value)
    except ConfigError:
        raise
    except (TypeError, ValueError):
        name = "list" if sequence else getattr(typ, "__name__", str(typ))
        raise ConfigError(f"{key}: cannot use {value!r} as {name}") from None
    raise ConfigError(f"{key}: unsupported type")
