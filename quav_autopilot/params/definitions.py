"""The vehicle's parameter definitions, read from data/params.toml (configuration as data).

Every parameter is a view of one field of the controller or autopilot configuration: its value comes
from the configuration the vehicle starts with, and a set writes the field back (see store.py).
"""
from __future__ import annotations

from dataclasses import dataclass
from importlib import resources

from quav_config import ConfigError, load_toml

__all__ = ["ParamDef", "load_definitions", "MAX_NAME"]

MAX_NAME = 16          # PARAM_VALUE.param_id is char[16]
_TYPES = ("float", "int")
_WHEN = ("live", "disarmed")
_CONFIGS = ("controller", "autopilot")


@dataclass(frozen=True)
class ParamDef:
    name: str
    doc: str
    config: str                     # "controller" | "autopilot"
    path: tuple[str, ...]           # dotted field path
    index: int | None               # element of a vector field, or None
    type: str                       # "float" | "int"
    when: str                       # "live" | "disarmed"
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] = ()   # int -> string field
    scale: float = 1.0              # parameter = field * scale (HOME_LAT in 1e-7 deg)
    default: float | None = None    # for a vector element beyond the field's length (EST_C1..3)

    @property
    def field(self) -> str:
        return ".".join(self.path) + ("" if self.index is None else f"[{self.index}]")

    @property
    def live(self) -> bool:
        return self.when == "live"


def _parse_field(text: str, source: str, where: str) -> tuple[tuple[str, ...], int | None]:
    index = None
    if text.endswith("]") and "[" in text:
        text, _, idx = text[:-1].partition("[")
        if not idx.isdigit():
            raise ConfigError(source, where, f"bad element index [{idx}]")
        index = int(idx)
    path = tuple(text.split("."))
    if not all(path):
        raise ConfigError(source, where, f"bad field path {text!r}")
    return path, index


def _def(entry: dict, source: str, where: str) -> ParamDef:
    known = {"name", "doc", "config", "field", "type", "when", "min", "max", "choices", "scale", "default"}
    extra = set(entry) - known
    if extra:
        raise ConfigError(source, where, f"unknown keys {sorted(extra)}")
    name = entry.get("name", "")
    if not (isinstance(name, str) and 0 < len(name) <= MAX_NAME and name == name.upper()
            and all(c.isalnum() or c == "_" for c in name)):
        raise ConfigError(source, where, f"name must be 1-{MAX_NAME} upper-case letters, digits or _, got {name!r}")
    for key, allowed in (("config", _CONFIGS), ("type", _TYPES), ("when", _WHEN)):
        if entry.get(key) not in allowed:
            raise ConfigError(source, f"{where}.{key}", f"must be one of {allowed}, got {entry.get(key)!r}")
    path, index = _parse_field(entry.get("field", ""), source, f"{where}.field")
    choices = tuple(entry.get("choices", ()))
    lo, hi = entry.get("min"), entry.get("max")
    if choices:
        if entry["type"] != "int":
            raise ConfigError(source, f"{where}.choices", "choices need type int")
        lo, hi = 0, len(choices) - 1
    if lo is not None and hi is not None and lo > hi:
        raise ConfigError(source, where, f"min {lo} above max {hi}")
    return ParamDef(name=name, doc=entry.get("doc", ""), config=entry["config"], path=path, index=index,
                    type=entry["type"], when=entry["when"], lo=lo, hi=hi, choices=choices,
                    scale=float(entry.get("scale", 1.0)), default=entry.get("default"))


def load_definitions(table: dict | None = None, source: str = "params.toml") -> list[ParamDef]:
    """The parameter list, groups expanded, in file order; names unique."""
    if table is None:
        table = load_toml(resources.files("quav_autopilot.data").joinpath("params.toml"))
    out: list[ParamDef] = []
    for g, group in enumerate(table.get("group", [])):
        where = f"group[{g}]"
        for key, field_name in group.get("keys", {}).items():
            for i, axis in enumerate(group.get("axes", [])):
                entry = {"name": f"{group['prefix']}_{key}_{axis}",
                         "doc": f"{group.get('doc', '')}: {field_name} {axis}", "config": group.get("config"),
                         "field": f"{group['section']}.{field_name}[{i}]", "type": "float",
                         "when": group.get("when"), "min": group.get("min"), "max": group.get("max")}
                out.append(_def({k: v for k, v in entry.items() if v is not None}, source, where))
    for p, entry in enumerate(table.get("param", [])):
        out.append(_def(entry, source, f"param[{p}]"))
    seen: set[str] = set()
    for d in out:
        if d.name in seen:
            raise ConfigError(source, d.name, "defined twice")
        seen.add(d.name)
    return out
