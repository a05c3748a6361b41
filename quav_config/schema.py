"""Typed schemas for TOML configuration, with errors that name the file and the field."""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

_REQUIRED = object()


class ConfigError(ValueError):
    """A configuration file (or override) is missing a field, has an unknown one, or a bad value."""

    def __init__(self, source: str, field: str, problem: str):
        self.source = source
        self.field = field
        self.problem = problem
        where = f"{source}: " if source else ""
        super().__init__(f"{where}field '{field}': {problem}" if field else f"{where}{problem}")


@dataclass(frozen=True)
class Field:
    """One entry of a schema.

    kind: "float", "int", "bool", "str", "floats" (list of floats), "strs" (list of strings) or
    "table" (free-form).
    length: exact list length for "floats" (None = any length, at least one).
    lo/hi: inclusive bounds for numbers (each element for "floats").
    choices: allowed values for "str".
    doc: unit and meaning, shown by tools that list parameters.
    """

    kind: str
    default: Any = _REQUIRED
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] | None = None
    length: int | None = None
    doc: str = ""

    @property
    def required(self) -> bool:
        return self.default is _REQUIRED


Schema = Mapping[str, "Field | Schema"]


def load_toml(path: str | Path | resources.abc.Traversable) -> dict:
    """Read a TOML file; a missing or malformed file is a ConfigError naming it."""
    name = str(path)
    try:
        text = path.read_text() if hasattr(path, "read_text") else Path(path).read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(name, "", f"cannot read file ({exc})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(name, "", f"not valid TOML ({exc})") from None


def _check_number(value: Any, spec: Field, source: str, field: str, integer: bool) -> float | int:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(source, field, f"expected a number, got {value!r}")
    if integer and not (isinstance(value, int) or float(value).is_integer()):
        raise ConfigError(source, field, f"expected a whole number, got {value!r}")
    if not math.isfinite(value):
        raise ConfigError(source, field, f"must be finite, got {value!r}")
    if spec.lo is not None and value < spec.lo:
        raise ConfigError(source, field, f"{value!r} is below the minimum {spec.lo!r}")
    if spec.hi is not None and value > spec.hi:
        raise ConfigError(source, field, f"{value!r} is above the maximum {spec.hi!r}")
    return int(value) if integer else float(value)


def check_value(value: Any, spec: Field, source: str, field: str) -> Any:
    """Check one value against its Field; returns it normalised (floats as float, lists as tuples)."""
    kind = spec.kind
    if kind == "float":
        return _check_number(value, spec, source, field, integer=False)
    if kind == "int":
        return _check_number(value, spec, source, field, integer=True)
    if kind == "bool":
        if not isinstance(value, bool):
            raise ConfigError(source, field, f"expected true or false, got {value!r}")
        return value
    if kind == "str":
        if not isinstance(value, str):
            raise ConfigError(source, field, f"expected a string, got {value!r}")
        if spec.choices is not None and value not in spec.choices:
            raise ConfigError(source, field, f"{value!r} is not one of {', '.join(spec.choices)}")
        return value
    if kind == "floats":
        if not isinstance(value, (list, tuple)) or not value:
            raise ConfigError(source, field, f"expected a list of numbers, got {value!r}")
        if spec.length is not None and len(value) != spec.length:
            raise ConfigError(source, field, f"expected {spec.length} numbers, got {len(value)}")
        return tuple(
            _check_number(v, spec, source, f"{field}[{i}]", integer=False) for i, v in enumerate(value)
        )
    if kind == "strs":
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
            raise ConfigError(source, field, f"expected a list of strings, got {value!r}")
        return tuple(value)
    if kind == "table":
        if not isinstance(value, dict):
            raise ConfigError(source, field, f"expected a table, got {value!r}")
        return value
    raise AssertionError(f"unknown field kind {kind!r}")


def parse(data: Mapping[str, Any], schema: Schema, source: str = "", prefix: str = "") -> dict:
    """Check `data` against `schema` and fill defaults.

    Unknown keys, missing required keys, wrong types, non-finite and out-of-range values raise
    ConfigError naming `source` (usually the file) and the dotted field name.
    """
    if not isinstance(data, Mapping):
        raise ConfigError(source, prefix.rstrip("."), f"expected a table, got {data!r}")
    out: dict[str, Any] = {}
    for key in data:
        if key not in schema:
            known = ", ".join(sorted(schema))
            raise ConfigError(source, prefix + key, f"unknown field (known: {known})")
    for key, spec in schema.items():
        name = prefix + key
        if isinstance(spec, Field):
            if key in data:
                out[key] = check_value(data[key], spec, source, name)
            elif spec.required:
                raise ConfigError(source, name, "missing")
            else:
                out[key] = spec.default
        else:
            out[key] = parse(data.get(key, {}), spec, source, name + ".")
    return out


def merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict:
    """Deep-merge two raw tables (over wins); neither input is modified."""
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


def apply_overrides(data: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict:
    """Apply dotted-name overrides ({"outer.k1": [1, 2, 3]}) to a raw table before parsing."""
    out = merge(data, {})
    for dotted, value in overrides.items():
        node = out
        parts = dotted.split(".")
        for part in parts[:-1]:
            child = node.get(part)
            child = dict(child) if isinstance(child, Mapping) else {}
            node[part] = child
            node = child
        node[parts[-1]] = value
    return out
