"""Every fault kind the plant can simulate, with its target and its parameters, in one table.

A fault is data: a kind, a target, an onset, an optional duration and parameters. The same table checks a
scenario's ``[[faults]]`` entry, a live request over Zenoh and the plant-side translation of a MAVLink
INJECT_FAILURE, so all three ways in mean the same thing and are refused for the same reasons, each naming
what is wrong.

Kinds (targets; parameters with units):

rotors (target ``rotor1`` .. ``rotor4``)
    rotor_loss        loss in [0, 1]: thrust and drag torque of the rotor x (1 - loss)
    rotor_off         the motor stops (its speed decays through the motor lag, if any)
    rotor_stuck       speed_frac in [0, 1] of omega_max (absent: the speed it had at the onset)
    rotor_max_speed   frac in (0, 1]: the motor reaches at most frac x omega_max
    motor_lag         tau_s in [0, 1] s: first-order motor lag (replaces the vehicle file's)
external wrench (target ``body``)
    wrench_step       force_world [N] NED, torque_body [N m] FRD
    wrench_ramp       force_world, torque_body, ramp_s > 0: from zero to the value over ramp_s, then held
    wrench_sine       force_world, torque_body (amplitudes), freq_hz > 0, phase_deg
    wind              mean_ned [m/s], gust_sigma [m/s] (Dryden, MIL-F-8785C), altitude_m: acts through
                      the vehicle file's drag model on the airspeed (see wind.py)
    payload           mass_kg (> 0 picks up, < 0 drops), com_body [m]: where the added mass sits
sensors (target ``accel``, ``gyro``, ``mag``, ``baro``, ``gps``, ``odometry``; a GPS fix is its position
and velocity: bias and drift act on the position, the others on both; odometry: on its position)
    sensor_off, sensor_stuck
    sensor_noise      sigma: extra white noise, in the unit's own units, on every axis
    sensor_bias       bias [3]: a step of bias (baro: the first entry, in hPa)
    sensor_drift      rate [3] per second: a bias growing from the onset
    sensor_garbage    values "nan" or "random" (uniform in +-scale)
    sensor_delay      samples >= 1: the unit reports what it measured that many samples ago (nothing is
                      kept while no fault acts: the first samples after the onset repeat the onset's)
GPS only (target ``gps``)
    gps_fix_loss      no fix (fix_type 0, no satellites, eph and epv unknown: UINT16_MAX)
    gps_jump          offset_ned [m]: the reported position jumps
    gps_degrade       fix_type 0..6 and satellites, as reported
battery (target ``battery``; the pack of quav_sitl_plant/battery.py)
    battery_capacity_loss  loss in [0, 0.99]: the usable capacity x (1 - loss), the charge used kept
    battery_cell_fail      cells >= 1: that many cells fail at 0 V (the pack's voltage and resistance
                           scale with the live ones; its monitor reads empty)
    battery_drain          factor in [1, 1e5]: the charge leaves that many times faster than the load
                           draws it (an internal leak; the current sensor still sees the load)
HIL link (target ``sensor``: plant -> autopilot, ``actuator``: autopilot -> plant)
    link_delay        samples >= 1
    link_drop         p in [0, 1]
    link_duplicate    p in [0, 1]
    link_reorder      p in [0, 1]: a frame swaps places with the next one

Time: ``onset_s`` counts from the plant's release (the paper's t = 0; for a plant never held, its initial
time) unless ``from_release = false``; ``duration_s`` absent means until cleared. A fault acts on the first
plant step that begins at or after its onset, and stops on the first step at or after onset + duration.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Mapping

from quav_config import ConfigError, Field, parse

ROTORS = ("rotor1", "rotor2", "rotor3", "rotor4")
SENSORS = ("accel", "gyro", "mag", "baro", "gps", "odometry")
LINK_DIRECTIONS = ("sensor", "actuator")
BODY = ("body",)
BATTERY = ("battery",)
MAX_DELAY_SAMPLES = 1000
MAX_FORCE_N = 1e3
MAX_TORQUE_NM = 1e2

_ZERO3 = (0.0, 0.0, 0.0)
_FORCE = Field("floats", _ZERO3, length=3, lo=-MAX_FORCE_N, hi=MAX_FORCE_N, doc="N, world NED")
_TORQUE = Field("floats", _ZERO3, length=3, lo=-MAX_TORQUE_NM, hi=MAX_TORQUE_NM, doc="N m, body FRD")
_P = Field("float", lo=0.0, hi=1.0, doc="probability per frame")
_SAMPLES = Field("int", lo=1, hi=MAX_DELAY_SAMPLES, doc="samples")


@dataclass(frozen=True)
class Kind:
    """One fault kind: its group, the targets it may name and the schema of its parameters."""

    name: str
    group: str
    targets: tuple[str, ...]
    params: Mapping[str, Field]


def _kinds(*ks: Kind) -> Mapping[str, Kind]:
    return MappingProxyType({k.name: k for k in ks})


KINDS: Mapping[str, Kind] = _kinds(
    Kind("rotor_loss", "rotor", ROTORS, {"loss": Field("float", lo=0.0, hi=1.0, doc="fraction lost")}),
    Kind("rotor_off", "rotor", ROTORS, {}),
    Kind("rotor_stuck", "rotor", ROTORS, {"speed_frac": Field("float", None, lo=0.0, hi=1.0,
                                                              doc="of omega_max; absent: as at the onset")}),
    Kind("rotor_max_speed", "rotor", ROTORS, {"frac": Field("float", lo=0.01, hi=1.0, doc="of omega_max")}),
    Kind("motor_lag", "rotor", ROTORS, {"tau_s": Field("float", lo=0.0, hi=1.0, doc="s")}),
    Kind("wrench_step", "wrench", BODY, {"force_world": _FORCE, "torque_body": _TORQUE}),
    Kind("wrench_ramp", "wrench", BODY, {"force_world": _FORCE, "torque_body": _TORQUE,
                                         "ramp_s": Field("float", lo=1e-3, hi=1e5, doc="s")}),
    Kind("wrench_sine", "wrench", BODY, {"force_world": _FORCE, "torque_body": _TORQUE,
                                         "freq_hz": Field("float", lo=1e-4, hi=100.0, doc="Hz"),
                                         "phase_deg": Field("float", 0.0, lo=-360.0, hi=360.0, doc="deg")}),
    Kind("wind", "wrench", BODY, {"mean_ned": Field("floats", _ZERO3, length=3, lo=-50.0, hi=50.0, doc="m/s"),
                                  "gust_sigma": Field("float", 0.0, lo=0.0, hi=20.0, doc="m/s, horizontal"),
                                  "altitude_m": Field("float", 5.0, lo=0.5, hi=300.0,
                                                      doc="m above ground, sets the gust scales")}),
    Kind("payload", "wrench", BODY, {"mass_kg": Field("float", lo=-10.0, hi=10.0, doc="kg added (< 0: dropped)"),
                                     "com_body": Field("floats", _ZERO3, length=3, lo=-1.0, hi=1.0,
                                                       doc="m, body FRD, where the mass sits")}),
    Kind("sensor_off", "sensor", SENSORS, {}),
    Kind("sensor_stuck", "sensor", SENSORS, {}),
    Kind("sensor_noise", "sensor", SENSORS, {"sigma": Field("float", lo=0.0, hi=1e4, doc="unit's units")}),
    Kind("sensor_bias", "sensor", SENSORS, {"bias": Field("floats", length=3, lo=-1e4, hi=1e4)}),
    Kind("sensor_drift", "sensor", SENSORS, {"rate": Field("floats", length=3, lo=-1e3, hi=1e3, doc="per s")}),
    Kind("sensor_garbage", "sensor", SENSORS, {"values": Field("str", "nan", choices=("nan", "random")),
                                               "scale": Field("float", 1e3, lo=0.0, hi=1e9)}),
    Kind("sensor_delay", "sensor", SENSORS, {"samples": _SAMPLES}),
    Kind("gps_fix_loss", "gps", ("gps",), {}),
    Kind("gps_jump", "gps", ("gps",), {"offset_ned": Field("floats", length=3, lo=-1e5, hi=1e5, doc="m")}),
    Kind("gps_degrade", "gps", ("gps",), {"fix_type": Field("int", 3, lo=0, hi=6),
                                          "satellites": Field("int", 10, lo=0, hi=255)}),
    Kind("battery_capacity_loss", "battery", BATTERY, {"loss": Field("float", lo=0.0, hi=0.99,
                                                                      doc="fraction of capacity lost")}),
    Kind("battery_cell_fail", "battery", BATTERY, {"cells": Field("int", 1, lo=1, hi=16, doc="cells failed")}),
    Kind("battery_drain", "battery", BATTERY, {"factor": Field("float", lo=1.0, hi=1e5,
                                                               doc="times the load's drain")}),
    Kind("link_delay", "link", LINK_DIRECTIONS, {"samples": _SAMPLES}),
    Kind("link_drop", "link", LINK_DIRECTIONS, {"p": _P}),
    Kind("link_duplicate", "link", LINK_DIRECTIONS, {"p": _P}),
    Kind("link_reorder", "link", LINK_DIRECTIONS, {"p": _P}),
)

_TOP = {"id", "kind", "target", "onset_s", "duration_s", "from_release", "params"}


class FaultError(ConfigError):
    """A fault request that cannot be applied: the message names the field and what is wrong."""


@dataclass(frozen=True)
class Fault:
    """A checked fault (see the module doc). params holds every parameter, defaults filled in."""

    kind: str
    target: str
    onset_s: float = 0.0
    duration_s: float | None = None
    from_release: bool = True
    params: Mapping[str, Any] = field(default_factory=dict)
    id: str = ""

    @property
    def group(self) -> str:
        return KINDS[self.kind].group

    @property
    def rotor(self) -> int:
        """0-based rotor index of a rotor fault."""
        return ROTORS.index(self.target)

    def ends_at(self) -> float | None:
        return None if self.duration_s is None else self.onset_s + self.duration_s

    def as_dict(self) -> dict:
        """The request that makes this fault again (for logs and replies)."""
        d = {"id": self.id, "kind": self.kind, "target": self.target, "onset_s": self.onset_s,
             "from_release": self.from_release, "params": {k: (list(v) if isinstance(v, tuple) else v)
                                                           for k, v in self.params.items() if v is not None}}
        if self.duration_s is not None:
            d["duration_s"] = self.duration_s
        return d


def parse_fault(data: Mapping[str, Any], source: str = "fault", *, default_target: bool = True) -> Fault:
    """Check one fault request (a scenario's [[faults]] table, or a decoded live request).

    The kind must be known, the target one the kind allows (a kind with a single target may leave it
    out), the parameters exactly the kind's, each in range, the times finite; else FaultError."""
    if not isinstance(data, Mapping):
        raise FaultError(source, "", f"a fault is a table, got {data!r}")
    for key in data:
        if key not in _TOP:
            raise FaultError(source, str(key), f"unknown field (known: {', '.join(sorted(_TOP))})")
    kind_name = data.get("kind")
    if not isinstance(kind_name, str) or kind_name not in KINDS:
        raise FaultError(source, "kind", f"unknown fault kind {kind_name!r} (known: {', '.join(KINDS)})")
    kind = KINDS[kind_name]
    target = data.get("target")
    if target is None and default_target and len(kind.targets) == 1:
        target = kind.targets[0]
    if target not in kind.targets:
        raise FaultError(source, "target", f"{kind_name} acts on one of {', '.join(kind.targets)}, "
                                           f"not {target!r}")
    onset = _time(data.get("onset_s", 0.0), source, "onset_s", lo=0.0)
    duration = data.get("duration_s")
    if duration is not None:
        duration = _time(duration, source, "duration_s", lo=0.0)
        if duration == 0.0:
            raise FaultError(source, "duration_s", "must be > 0 (leave it out for a fault until cleared)")
    from_release = data.get("from_release", True)
    if not isinstance(from_release, bool):
        raise FaultError(source, "from_release", f"expected true or false, got {from_release!r}")
    try:
        params = parse(data.get("params", {}), kind.params, source, "params.")
    except FaultError:
        raise
    except ConfigError as exc:
        raise FaultError(exc.source, exc.field, exc.problem) from None
    fid = data.get("id", "")
    if not isinstance(fid, str) or len(fid) > 64:
        raise FaultError(source, "id", f"expected a name of at most 64 characters, got {fid!r}")
    return Fault(kind_name, target, onset, duration, from_release, MappingProxyType(params), fid)


def _time(value: Any, source: str, name: str, lo: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise FaultError(source, name, f"expected a finite number of seconds, got {value!r}")
    if value < lo or value > 1e6:
        raise FaultError(source, name, f"{value!r} s is outside [{lo}, 1e6]")
    return float(value)
