"""Parameter values over the configuration tables: read, checked set, save and load.

The store keeps the two raw configuration tables the vehicle started with (controller and autopilot)
and writes every parameter's value back into copies of them, so a set is validated by the very schema
that checks the configuration files (a value the files would refuse, a set refuses too, naming the
field). No I/O except `save`/`load`; nothing here knows MAVLink.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

from quav_config import ConfigError

from .definitions import ParamDef, load_definitions

__all__ = ["ParamStore", "SetResult", "ParamFileError", "read_param_file"]


class ParamFileError(ValueError):
    """A parameter file that cannot be used, with the file and line named."""


def read_param_file(path: str | Path) -> list[tuple[int, str, float]]:
    """(line number, NAME, value) of a parameter file: NAME VALUE lines (MAVProxy's `param save`, ours)
    or QGC's five columns (sysid compid name value type); # starts a comment. Names are not checked
    here; a line that is not NAME NUMBER raises ParamFileError naming the file and the line."""
    try:
        text = Path(path).read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ParamFileError(f"{path}: cannot read: {exc}") from None
    out = []
    for n, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        cols = line.replace(",", " ").split()
        if len(cols) == 5 and cols[0].isdigit() and cols[1].isdigit():
            cols = cols[2:4]
        if len(cols) != 2:
            raise ParamFileError(f"{path}:{n}: expected NAME VALUE, got {line!r}")
        name, text_value = cols
        try:
            value = float(text_value)
        except ValueError:
            raise ParamFileError(f"{path}:{n}: {name}: not a number: {text_value!r}") from None
        if not math.isfinite(value):
            raise ParamFileError(f"{path}:{n}: {name}: not a finite number")
        out.append((n, name, value))
    return out


@dataclass(frozen=True)
class SetResult:
    ok: bool
    value: float | int          # the value in force after the call (the old one when refused)
    reason: str = ""            # why it was refused


def _get(table: Mapping, path: tuple[str, ...]) -> Any:
    node: Any = table
    for key in path:
        node = node[key]
    return node


def _put(table: dict, path: tuple[str, ...], value: Any) -> None:
    node = table
    for key in path[:-1]:
        node = node.setdefault(key, {})
    node[path[-1]] = value


class ParamStore:
    """Values of the parameters in `defs` over the starting tables `raws` ({"controller": ..,
    "autopilot": ..}). `validate` maps a config name to a function that builds (and so checks) that
    configuration from a raw table, raising ConfigError."""

    def __init__(self, raws: Mapping[str, Mapping], validate: Mapping[str, Callable[[dict], Any]],
                 defs: list[ParamDef] | None = None) -> None:
        self.defs = load_definitions() if defs is None else list(defs)
        self.by_name = {d.name: d for d in self.defs}
        self._index = {d.name: i for i, d in enumerate(self.defs)}
        self._base = {k: copy.deepcopy(dict(v)) for k, v in raws.items()}
        self._validate = dict(validate)
        self.values: dict[str, float | int] = {d.name: self._read(d, self._base[d.config]) for d in self.defs}
        self.initial = dict(self.values)     # as the vehicle started (PREFLIGHT_STORAGE reset)
        self.changes = 0

    # ------------------------------------------------------------------ reading

    def __len__(self) -> int:
        return len(self.defs)

    def index(self, name: str) -> int:
        return self._index[name]

    def _read(self, d: ParamDef, raw: Mapping) -> float | int:
        v = _get(raw, d.path)
        if d.index is not None:
            if d.index < len(v):
                v = v[d.index]
            elif d.default is not None:
                v = d.default
            else:
                raise ConfigError("params.toml", d.name, f"{d.field} has no element {d.index} and no default")
        elif isinstance(v, (list, tuple)):
            return len(v)                      # a vector's length (EST_ORDER)
        if d.choices:
            return d.choices.index(v)
        if isinstance(v, bool):
            return int(v)
        return int(round(v * d.scale)) if d.type == "int" else float(v) * d.scale

    def raw(self, config: str, values: Mapping[str, float | int] | None = None) -> dict:
        """The configuration table `config` with every parameter's value written in."""
        values = self.values if values is None else values
        raw = copy.deepcopy(self._base[config])
        vectors: dict[tuple[str, ...], dict[int, float]] = {}
        lengths: dict[tuple[str, ...], int] = {}
        for d in self.defs:
            if d.config != config:
                continue
            v = values[d.name]
            if d.index is not None:
                vectors.setdefault(d.path, {})[d.index] = v / d.scale
                continue
            field = _get(raw, d.path)
            if isinstance(field, (list, tuple)):
                lengths[d.path] = int(v)
            elif d.choices:
                _put(raw, d.path, d.choices[int(v)])
            elif isinstance(field, bool):
                _put(raw, d.path, bool(v))
            elif isinstance(field, int) and not isinstance(field, bool):
                _put(raw, d.path, int(v))
            else:
                _put(raw, d.path, v / d.scale)
        for path, elements in vectors.items():
            old = list(_get(raw, path))
            n = lengths.get(path, len(old))
            new = [elements.get(i, old[i] if i < len(old) else None) for i in range(n)]
            if any(x is None for x in new):
                raise ConfigError("params.toml", ".".join(path), f"no value for every element up to {n}")
            _put(raw, path, [float(x) for x in new])
        return raw

    # ------------------------------------------------------------------ setting

    def check(self, name: str, value: float, armed: bool) -> SetResult:
        """Would `name = value` be accepted now? (Nothing changes.)"""
        d = self.by_name.get(name)
        if d is None:
            return SetResult(False, math.nan, f"unknown parameter {name!r}")
        old = self.values[name]
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
            return SetResult(False, old, f"{name}: value must be a finite number, got {value!r}")
        if d.type == "int":
            if value != int(value):
                return SetResult(False, old, f"{name}: an integer parameter, got {value!r}")
            value = int(value)
        if (d.lo is not None and value < d.lo) or (d.hi is not None and value > d.hi):
            return SetResult(False, old, f"{name}: {value:g} outside {d.lo:g} .. {d.hi:g}")
        if armed and not d.live and value != old:
            return SetResult(False, old, f"{name}: can only be changed while disarmed")
        trial = dict(self.values)
        trial[name] = value
        try:
            self._validate[d.config](self.raw(d.config, trial))
        except ConfigError as exc:
            return SetResult(False, old, f"{name}: {exc}")
        return SetResult(True, value)

    def set(self, name: str, value: float, armed: bool = False) -> SetResult:
        """Set a parameter if `check` accepts it; the result carries the value in force."""
        r = self.check(name, value, armed)
        if r.ok:
            if self.values[name] != r.value:
                self.changes += 1
            self.values[name] = r.value
        return r

    # ------------------------------------------------------------------ files

    def save(self, path: str | Path) -> int:
        """Write every parameter as "NAME<TAB>VALUE" lines (MAVProxy's `param save` format; QGC's
        five-column .params files load too). Returns the number written."""
        lines = ["# QUAV SITL parameters: NAME VALUE (one per line; # starts a comment)"]
        for d in self.defs:
            v = self.values[d.name]
            lines.append(f"{d.name}\t{v:d}" if d.type == "int" else f"{d.name}\t{v!r}")
        Path(path).write_text("\n".join(lines) + "\n")
        return len(self.defs)

    def load(self, path: str | Path, armed: bool = False) -> list[str]:
        """Set the parameters a file names, all or nothing: any unknown name, bad number or refused
        value raises ParamFileError (file and line named) and leaves every value unchanged. Returns
        the names whose values changed."""
        wanted: dict[str, tuple[float, int]] = {}
        for n, name, value in read_param_file(path):
            if name not in self.by_name:
                raise ParamFileError(f"{path}:{n}: unknown parameter {name!r}")
            wanted[name] = (value, n)
        trial = ParamStore.__new__(ParamStore)
        trial.__dict__.update(self.__dict__)
        trial.values = dict(self.values)
        for name, (value, n) in wanted.items():
            r = trial.set(name, value, armed)
            if not r.ok:
                raise ParamFileError(f"{path}:{n}: {r.reason}")
        changed = [k for k in trial.values if trial.values[k] != self.values[k]]
        self.values = trial.values
        self.changes += len(changed)
        return changed
