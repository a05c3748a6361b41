"""Physical parameters of the simulated vehicle (the plant's truth, independent of any controller).

The shipped vehicle is the paper's (``quav_sitl_plant/data/vehicle.toml``, Table IV). It holds two
inertia sets: ``"table"`` (Iyy = 7.5e-3 kg m^2, as printed) and ``"as-simulated"`` (Iyy = 7.5e-2 kg m^2,
what the paper's published results used); the file's ``inertia_set`` picks the default.

    >>> v = load_vehicle()                                   # the paper's vehicle, file's inertia set
    >>> v = load_vehicle(inertia="table")                     # Table IV as printed
    >>> v = load_vehicle(overrides={"mass": 0.975})           # scenario S2 plant (+50 % mass)
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

from quav_config import ConfigError, Field, apply_overrides, load_toml, parse

from .battery import BatteryParams

__all__ = ["VehicleParams", "load_vehicle", "vehicle_from_table", "DEFAULT_VEHICLE_FILE", "INERTIA_SETS"]

#: the two inertia sets every vehicle file must provide (further named sets are allowed)
INERTIA_SETS = ("table", "as-simulated")

_BIG = 1e9

#: schema of the top level of a vehicle file (inertia sets are checked with _INERTIA_SCHEMA)
VEHICLE_SCHEMA = {
    "mass": Field("float", lo=0.0, hi=_BIG, doc="kg, total mass"),
    "g": Field("float", 9.81, lo=0.0, hi=100.0, doc="m/s^2, gravity (NED +z)"),
    "c_t": Field("float", lo=0.0, hi=_BIG, doc="N s^2, rotor thrust coefficient: T_i = c_t w_i^2"),
    "c_q": Field("float", lo=0.0, hi=_BIG, doc="N m s^2, rotor drag-torque coefficient: Q_i = c_q w_i^2"),
    "arm": Field("float", lo=0.0, hi=_BIG, doc="m, rotor distance from the centre of mass"),
    "omega_min": Field("float", 0.0, lo=0.0, hi=_BIG, doc="rad/s, lowest rotor speed"),
    "omega_max": Field("float", 1000.0, lo=0.0, hi=_BIG, doc="rad/s, highest rotor speed; wire u=1"),
    "motor_tau": Field("float", 0.0, lo=0.0, hi=100.0, doc="s, first-order motor lag (0 = none)"),
    "inertia_set": Field("str", "as-simulated", doc="name of the [inertia.<name>] set to use"),
    "drag": {
        "linear": Field("floats", (0.0, 0.0, 0.0), length=3, lo=0.0, hi=1e3,
                        doc="N/(m/s), body x, y, z: drag on the airspeed (acts only with a wind fault)"),
        "quadratic": Field("floats", (0.0, 0.0, 0.0), length=3, lo=0.0, hi=1e3,
                           doc="N/(m/s)^2, body x, y, z: times |airspeed| * airspeed"),
    },
    "inertia": Field("table", doc="named inertia sets, each {ixx, iyy, izz} in kg m^2"),
    "battery": {
        "cells": Field("int", 4, lo=1, hi=10, doc="cells in series (BATTERY_STATUS.voltages has 10)"),
        "capacity_mah": Field("float", 5000.0, lo=1.0, hi=1e6, doc="mAh"),
        "v_full": Field("float", 4.2, lo=0.1, hi=10.0, doc="V per cell, charged"),
        "v_empty": Field("float", 3.5, lo=0.0, hi=10.0, doc="V per cell, empty"),
        "resistance_ohm": Field("float", 0.02, lo=1e-6, hi=10.0, doc="ohm, pack internal resistance"),
        "efficiency": Field("float", 0.7, lo=0.01, hi=1.0, doc="shaft power / electrical power"),
        "idle_w": Field("float", 2.0, lo=0.0, hi=1e4, doc="W, avionics"),
        "report_hz": Field("float", 10.0, lo=0.1, hi=1000.0, doc="Hz, BATTERY_STATUS over the HIL link"),
        "limits_speed": Field("bool", False, doc="the rotors' top speed follows the pack's voltage"),
    },
}

_INERTIA_SCHEMA = {
    "ixx": Field("float", lo=0.0, hi=_BIG, doc="kg m^2"),
    "iyy": Field("float", lo=0.0, hi=_BIG, doc="kg m^2"),
    "izz": Field("float", lo=0.0, hi=_BIG, doc="kg m^2"),
}

#: fields that must be strictly positive (the schema's bounds are inclusive)
_POSITIVE = ("mass", "ixx", "iyy", "izz", "c_t", "arm")

DEFAULT_VEHICLE_FILE = "vehicle.toml"


def _check_params(values: Mapping[str, Any], source: str) -> None:
    """Cross-field and strict-positivity checks shared by the loader and the dataclass."""
    for name in ("mass", "ixx", "iyy", "izz", "c_t", "c_q", "arm", "g", "omega_min", "omega_max",
                 "motor_tau"):
        value = values[name]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(source, name, f"expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(source, name, f"must be finite, got {value!r}")
        if value < 0.0:
            raise ConfigError(source, name, f"must not be negative, got {value!r}")
    for name in _POSITIVE:
        if not values[name] > 0.0:
            raise ConfigError(source, name, f"must be positive, got {values[name]!r}")
    if not values["omega_max"] > values["omega_min"]:
        raise ConfigError(source, "omega_max",
                          f"must exceed omega_min ({values['omega_min']!r}), got {values['omega_max']!r}")


@dataclass(frozen=True, slots=True)
class VehicleParams:
    """Rigid-body and rotor parameters of a "+" quad-rotor (SI units).

    mass [kg]; ixx, iyy, izz [kg m^2] (principal, body FRD axes); c_t [N s^2] and c_q [N m s^2]
    per rotor (T_i = c_t w_i^2 along -z_b, drag torque c_q w_i^2); arm [m]; g [m/s^2];
    omega_min, omega_max [rad/s] rotor speed limits (omega_max is also the wire command's full
    scale, w = u * omega_max); motor_tau [s] first-order motor lag (0 = none); drag_linear
    [N/(m/s)] and drag_quadratic [N/(m/s)^2], body axes, the drag model a wind fault acts through
    (faults/wind.py: the paper's model has none, so the plant applies it only with wind);
    inertia_set: the name of the inertia set the values came from (for logs; "custom" if built
    by hand); battery: the pack (battery.py, the file's ``[battery]``). Invalid values raise
    ConfigError (a ValueError).
    """

    mass: float
    ixx: float
    iyy: float
    izz: float
    c_t: float
    c_q: float
    arm: float
    g: float = 9.81
    omega_min: float = 0.0
    omega_max: float = 1000.0
    motor_tau: float = 0.0
    drag_linear: tuple[float, float, float] = (0.0, 0.0, 0.0)
    drag_quadratic: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia_set: str = "custom"
    battery: BatteryParams = BatteryParams()

    def __post_init__(self) -> None:
        _check_params({f.name: getattr(self, f.name) for f in fields(self)}, "VehicleParams")
        for name in ("drag_linear", "drag_quadratic"):
            value = tuple(getattr(self, name))
            if len(value) != 3 or not all(isinstance(c, (int, float)) and math.isfinite(c) and c >= 0.0
                                          for c in value):
                raise ConfigError("VehicleParams", name, f"expected 3 finite numbers >= 0, got {value!r}")
            object.__setattr__(self, name, tuple(float(c) for c in value))

    @property
    def hover_thrust(self) -> float:
        """Total thrust [N] that balances the weight: m g."""
        return self.mass * self.g

    @property
    def hover_omega(self) -> float:
        """Rotor speed [rad/s] of level hover with four equal rotors: sqrt(m g / (4 c_t))."""
        return math.sqrt(self.mass * self.g / (4.0 * self.c_t))

    @property
    def inertia(self) -> tuple[float, float, float]:
        """(ixx, iyy, izz) [kg m^2]."""
        return (self.ixx, self.iyy, self.izz)

    def replaced(self, **changes: Any) -> "VehicleParams":
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    def as_dict(self) -> dict[str, Any]:
        """Plain dict of every field (for logging the effective configuration)."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["battery"] = self.battery.as_dict()
        return out


def vehicle_from_table(data: Mapping[str, Any], source: str = "", *, inertia: str | None = None,
                       overrides: Mapping[str, Any] | None = None) -> VehicleParams:
    """Build VehicleParams from a raw TOML table (see vehicle.toml for the layout).

    inertia: name of the inertia set ("table", "as-simulated", or another [inertia.<name>]);
    None = the file's ``inertia_set``.
    overrides: dotted field names → values, applied before checking: top-level fields
    ("mass": 0.975, "motor_tau": 0.02), file paths ("inertia.table.iyy": ...), or the final
    names "ixx", "iyy", "izz", which change the selected inertia set. Errors name ``source``
    (with "(override)" appended when the bad field came from an override) and the field.
    """
    overrides = dict(overrides or {})
    if not isinstance(data, Mapping):
        raise ConfigError(source, "", f"expected a table, got {data!r}")
    # the inertia set: explicit argument > "inertia_set" override > the file > the schema default
    set_by_caller = inertia is not None or "inertia_set" in overrides
    chosen = inertia
    if chosen is None:
        chosen = overrides.get("inertia_set", data.get("inertia_set", VEHICLE_SCHEMA["inertia_set"].default))
    overrides["inertia_set"] = chosen
    flat = {k: overrides.pop(k) for k in ("ixx", "iyy", "izz") if k in overrides}
    if flat and not isinstance(chosen, str):
        raise ConfigError(source, "inertia_set", f"expected a string, got {chosen!r}")
    for k, val in flat.items():
        overrides[f"inertia.{chosen}.{k}"] = val
    overridden = set(overrides)
    if not set_by_caller:
        overridden.discard("inertia_set")
    raw = apply_overrides(data, overrides)

    def fail(exc: ConfigError) -> ConfigError:
        where = f"{source} (override)" if exc.field in overridden else source
        return ConfigError(where, exc.field, exc.problem)

    try:
        top = parse(raw, VEHICLE_SCHEMA, source)
    except ConfigError as exc:
        raise fail(exc) from None
    sets = top["inertia"]
    for required in INERTIA_SETS:
        if required not in sets:
            raise ConfigError(source, f"inertia.{required}", "missing")
    if chosen not in sets:
        raise fail(ConfigError(source, "inertia_set", f"{chosen!r} is not one of {', '.join(sorted(sets))}"))
    parsed_sets = {}
    for name, table in sets.items():
        try:
            parsed_sets[name] = parse(table, _INERTIA_SCHEMA, source, f"inertia.{name}.")
        except ConfigError as exc:
            raise fail(exc) from None
    values = {k: top[k] for k in ("mass", "g", "c_t", "c_q", "arm", "omega_min", "omega_max", "motor_tau")}
    values.update(parsed_sets[chosen])
    values["drag_linear"], values["drag_quadratic"] = top["drag"]["linear"], top["drag"]["quadratic"]
    bat = top["battery"]
    if not bat["v_full"] > bat["v_empty"]:
        raise fail(ConfigError(source, "battery.v_full", f"must exceed battery.v_empty ({bat['v_empty']!r})"))
    values["battery"] = BatteryParams(**bat)
    try:
        _check_params(values, source)
    except ConfigError as exc:
        field = f"inertia.{chosen}.{exc.field}" if exc.field in _INERTIA_SCHEMA else exc.field
        raise fail(ConfigError(source, field, exc.problem)) from None
    return VehicleParams(inertia_set=chosen, **values)


def load_vehicle(path: str | Path | None = None, *, inertia: str | None = None,
                 overrides: Mapping[str, Any] | None = None) -> VehicleParams:
    """Load a vehicle file (default: the packaged paper vehicle) → VehicleParams.

    See :func:`vehicle_from_table` for ``inertia`` and ``overrides``. A missing, unreadable or
    invalid file raises ConfigError naming the file and the field.
    """
    if path is None:
        ref = resources.files("quav_sitl_plant") / "data" / DEFAULT_VEHICLE_FILE
        source = f"quav_sitl_plant/data/{DEFAULT_VEHICLE_FILE}"
        data = load_toml(ref)
    else:
        source = str(path)
        data = load_toml(path)
    return vehicle_from_table(data, source, inertia=inertia, overrides=overrides)
