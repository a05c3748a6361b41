"""`quav-gcs fault`: PX4's failure injection (MAV_CMD_INJECT_FAILURE) by name, and what each becomes.

Units and types are PX4's FAILURE_UNIT / FAILURE_TYPE, named as MAVSDK's Failure plugin names them
(``gyro``, ``motor``, ``off``, ``wrong``, ...). The vehicle forwards the command to the plant, which
simulates it (quav_sitl_plant/faults/mavlink_map.py has the table; `mapping` reads it from there, so
what `fault list` shows is what the plant does). The vehicle refuses while SYS_FAILURE_EN is 0.
"""
from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

MAV_CMD_INJECT_FAILURE = mavlink.MAV_CMD_INJECT_FAILURE

#: name -> FAILURE_UNIT (MAVSDK's names without the Sensor/System prefix)
UNITS = {
    "gyro": mavlink.FAILURE_UNIT_SENSOR_GYRO, "accel": mavlink.FAILURE_UNIT_SENSOR_ACCEL,
    "mag": mavlink.FAILURE_UNIT_SENSOR_MAG, "baro": mavlink.FAILURE_UNIT_SENSOR_BARO,
    "gps": mavlink.FAILURE_UNIT_SENSOR_GPS, "optical_flow": mavlink.FAILURE_UNIT_SENSOR_OPTICAL_FLOW,
    "vio": mavlink.FAILURE_UNIT_SENSOR_VIO, "distance_sensor": mavlink.FAILURE_UNIT_SENSOR_DISTANCE_SENSOR,
    "airspeed": mavlink.FAILURE_UNIT_SENSOR_AIRSPEED, "battery": mavlink.FAILURE_UNIT_SYSTEM_BATTERY,
    "motor": mavlink.FAILURE_UNIT_SYSTEM_MOTOR, "servo": mavlink.FAILURE_UNIT_SYSTEM_SERVO,
    "avoidance": mavlink.FAILURE_UNIT_SYSTEM_AVOIDANCE, "rc_signal": mavlink.FAILURE_UNIT_SYSTEM_RC_SIGNAL,
    "mavlink_signal": mavlink.FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL,
}
#: name -> FAILURE_TYPE
TYPES = {
    "ok": mavlink.FAILURE_TYPE_OK, "off": mavlink.FAILURE_TYPE_OFF, "stuck": mavlink.FAILURE_TYPE_STUCK,
    "garbage": mavlink.FAILURE_TYPE_GARBAGE, "wrong": mavlink.FAILURE_TYPE_WRONG,
    "slow": mavlink.FAILURE_TYPE_SLOW, "delayed": mavlink.FAILURE_TYPE_DELAYED,
    "intermittent": mavlink.FAILURE_TYPE_INTERMITTENT,
}


def unit_code(name: str) -> int:
    """FAILURE_UNIT of a name; ValueError listing the known names."""
    try:
        return UNITS[name.lower()]
    except KeyError:
        raise ValueError(f"unknown failure unit {name!r}; one of {', '.join(UNITS)}") from None


def type_code(name: str) -> int:
    try:
        return TYPES[name.lower()]
    except KeyError:
        raise ValueError(f"unknown failure type {name!r}; one of {', '.join(TYPES)}") from None


def params(unit: str, type_: str, instance: int = 0) -> tuple[float, float, float]:
    """INJECT_FAILURE's param1..3 (instance 0: all, or the only one)."""
    if not 0 <= instance <= 255:
        raise ValueError(f"instance must be 0..255, got {instance}")
    return float(unit_code(unit)), float(type_code(type_)), float(instance)


def mapping() -> list[dict]:
    """Every unit x type (OK aside) and what the plant makes of it (instance 1; a motor unit shows motor 1):
    {"unit", "type", "becomes": [{"kind", "target", "params"}] or None, "why": reason when not simulated}."""
    from quav_sitl_plant.faults import FaultError
    from quav_sitl_plant.faults.mavlink_map import translate

    rows = []
    for uname, u in UNITS.items():
        for tname, t in TYPES.items():
            if tname == "ok":
                continue
            try:
                faults, _ = translate(u, t, 1)
            except FaultError as exc:
                rows.append({"unit": uname, "type": tname, "becomes": None, "why": exc.problem})
                continue
            rows.append({"unit": uname, "type": tname, "becomes": [
                {"kind": f.kind, "target": f.target, "params": {k: (list(v) if isinstance(v, tuple) else v)
                                                                for k, v in f.params.items() if v is not None}}
                for f in faults]})
    return rows


def format_mapping(rows: list[dict], everything: bool = False) -> str:
    """The simulated pairs as a table (with `everything`, the refused ones too, with why)."""
    lines = [f"{'unit':<8} {'type':<9} becomes (in the plant)"]
    for r in rows:
        if r["becomes"] is None:
            if everything:
                lines.append(f"{r['unit']:<8} {r['type']:<9} - ({r['why']})")
            continue
        f = r["becomes"][0]
        p = ", ".join(f"{k} {v}" for k, v in f["params"].items())
        lines.append(f"{r['unit']:<8} {r['type']:<9} {f['kind']} on {f['target']}" + (f" ({p})" if p else ""))
    lines.append("instance: 0 = all (motors 1-4) or the only sensor, N = motor N; 'ok' clears what the unit was "
                 "given; everything else is refused (UNSUPPORTED)")
    return "\n".join(lines)


def inject(v, unit: str, type_: str, instance: int, timeout_s: float) -> list[str]:
    """Send INJECT_FAILURE and wait for the vehicle's final answer (the plant's verdict): the texts that
    came with it; `commands.Refused` with the vehicle's reason unless ACCEPTED."""
    from .commands import command
    p = params(unit, type_, instance)
    what = f"fault {unit} {type_}" + (f" (instance {instance})" if instance else "")
    return command(v, MAV_CMD_INJECT_FAILURE, p, what, timeout_s)
