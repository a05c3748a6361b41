"""MAV_CMD_INJECT_FAILURE (PX4's FAILURE_UNIT x FAILURE_TYPE) as the plant's faults.

PX4's units and types carry no magnitude, and there is no unit for wind, wrenches or payloads: those
are reached through the scenario timeline and Zenoh only. Where a type needs a magnitude this table
fixes one (the README lists them). The vehicle has one of each sensor (instance 0 = all = 1) and four
motors (instance 0 = all four). Every fault a command injects is named ``mavlink.<unit>.<instance>``
(one per rotor for "all motors"), so FAILURE_TYPE_OK clears exactly what earlier commands on that unit
injected.

    unit \\ type   OFF         STUCK         GARBAGE          WRONG                DELAYED
    gyro          sensor_off  sensor_stuck  random +-10      bias (0.1, 0, 0) rad/s   20 samples
    accel         sensor_off  sensor_stuck  random +-100     bias (1, 0, 0) m/s^2     20 samples
    mag           sensor_off  sensor_stuck  random +-2       bias (0.2, 0, 0) G       20 samples
    baro          sensor_off  sensor_stuck  random +-100     bias -5 hPa (+42 m)      20 samples
    gps           sensor_off  sensor_stuck  random +-1000 m  jump 20 m north          20 samples
    vio (=odometry) sensor_off sensor_stuck random +-100    bias (1, 0, 0) m         20 samples
    motor         rotor_off   rotor_stuck   -                rotor_loss 0.5           -
    battery       capacity -99 %  -         -                one cell failed          -

SLOW (motor): motor_lag of 0.1 s; SLOW (battery): the charge drains 100x faster than the load draws it.
OFF (battery): battery_capacity_loss 0.99 (the pack as good as empty: the vehicle's battery failsafe
answers); WRONG (battery): battery_cell_fail of one cell (its voltage reads low). Everything else (SLOW
and INTERMITTENT for sensors, servo, RC, MAVLink signal, optical flow, distance sensor, airspeed,
avoidance) is refused as unsupported.
"""
from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

from .catalogue import Fault, FaultError, parse_fault

SENSOR_UNITS = {
    mavlink.FAILURE_UNIT_SENSOR_GYRO: "gyro", mavlink.FAILURE_UNIT_SENSOR_ACCEL: "accel",
    mavlink.FAILURE_UNIT_SENSOR_MAG: "mag", mavlink.FAILURE_UNIT_SENSOR_BARO: "baro",
    mavlink.FAILURE_UNIT_SENSOR_GPS: "gps", mavlink.FAILURE_UNIT_SENSOR_VIO: "odometry",
}
MOTOR = mavlink.FAILURE_UNIT_SYSTEM_MOTOR
BATTERY = mavlink.FAILURE_UNIT_SYSTEM_BATTERY
BATTERY_OFF_LOSS = 0.99
BATTERY_SLOW_FACTOR = 100.0
GARBAGE_SCALE = {"gyro": 10.0, "accel": 100.0, "mag": 2.0, "baro": 100.0, "gps": 1000.0, "odometry": 100.0}
WRONG_BIAS = {"gyro": [0.1, 0.0, 0.0], "accel": [1.0, 0.0, 0.0], "mag": [0.2, 0.0, 0.0],
              "baro": [-5.0, 0.0, 0.0], "odometry": [1.0, 0.0, 0.0]}
DELAY_SAMPLES = 20
MOTOR_WRONG_LOSS = 0.5
MOTOR_SLOW_TAU_S = 0.1

_T = mavlink
TYPE_NAMES = {v: k[len("FAILURE_TYPE_"):] for k, v in vars(mavlink).items()
              if k.startswith("FAILURE_TYPE_") and not k.endswith("ENUM_END")}
UNIT_NAMES = {v: k[len("FAILURE_UNIT_"):] for k, v in vars(mavlink).items()
              if k.startswith("FAILURE_UNIT_") and not k.endswith("ENUM_END")}


class Unsupported(FaultError):
    """A unit/type pair this plant does not simulate (MAV_RESULT_UNSUPPORTED)."""


def fault_id(unit: str, instance: int) -> str:
    return f"mavlink.{unit}.{instance}"


def translate(unit_code: float, type_code: float, instance: float) -> tuple[list[Fault], list[str]]:
    """(faults to inject, ids of faults to clear first) for one INJECT_FAILURE; FaultError (or its
    Unsupported) with a message naming the unit, type or instance that cannot be done."""
    unit_i, type_i, inst = _int(unit_code, "unit"), _int(type_code, "type"), _int(instance, "instance")
    if type_i not in TYPE_NAMES:
        raise FaultError("INJECT_FAILURE", "param2", f"unknown failure type {type_i}")
    if unit_i in SENSOR_UNITS:
        unit = SENSOR_UNITS[unit_i]
        if inst not in (0, 1):
            raise FaultError("INJECT_FAILURE", "param3", f"the vehicle has one {unit} (instance 0 or 1), not {inst}")
        targets = [(unit, unit, 1)]
    elif unit_i == MOTOR:
        if not 0 <= inst <= 4:
            raise FaultError("INJECT_FAILURE", "param3", f"the vehicle has motors 1-4 (0: all), not {inst}")
        targets = [(f"rotor{i}", "motor", i) for i in ((1, 2, 3, 4) if inst == 0 else (inst,))]
    elif unit_i == BATTERY:
        if inst not in (0, 1):
            raise FaultError("INJECT_FAILURE", "param3", f"the vehicle has one battery (instance 0 or 1), not {inst}")
        targets = [("battery", "battery", 1)]
    elif unit_i in UNIT_NAMES:
        raise Unsupported("INJECT_FAILURE", "param1", f"unit {UNIT_NAMES[unit_i]} is not simulated by this plant")
    else:
        raise FaultError("INJECT_FAILURE", "param1", f"unknown failure unit {unit_i}")
    clear = [fault_id(name, i) for _, name, i in targets]
    if type_i == mavlink.FAILURE_TYPE_OK:
        return [], clear
    faults = [parse_fault({"id": fault_id(name, i), "target": target, **_kind(name, type_i)}, "INJECT_FAILURE")
              for target, name, i in targets]
    return faults, clear


def _kind(unit: str, type_i: int) -> dict:
    t = type_i
    if unit == "motor":
        table = {_T.FAILURE_TYPE_OFF: {"kind": "rotor_off"}, _T.FAILURE_TYPE_STUCK: {"kind": "rotor_stuck"},
                 _T.FAILURE_TYPE_WRONG: {"kind": "rotor_loss", "params": {"loss": MOTOR_WRONG_LOSS}},
                 _T.FAILURE_TYPE_SLOW: {"kind": "motor_lag", "params": {"tau_s": MOTOR_SLOW_TAU_S}}}
    elif unit == "battery":
        table = {_T.FAILURE_TYPE_OFF: {"kind": "battery_capacity_loss", "params": {"loss": BATTERY_OFF_LOSS}},
                 _T.FAILURE_TYPE_WRONG: {"kind": "battery_cell_fail", "params": {"cells": 1}},
                 _T.FAILURE_TYPE_SLOW: {"kind": "battery_drain", "params": {"factor": BATTERY_SLOW_FACTOR}}}
    else:
        wrong = ({"kind": "gps_jump", "params": {"offset_ned": [20.0, 0.0, 0.0]}} if unit == "gps" else
                 {"kind": "sensor_bias", "params": {"bias": WRONG_BIAS[unit]}})
        table = {_T.FAILURE_TYPE_OFF: {"kind": "sensor_off"}, _T.FAILURE_TYPE_STUCK: {"kind": "sensor_stuck"},
                 _T.FAILURE_TYPE_GARBAGE: {"kind": "sensor_garbage",
                                           "params": {"values": "random", "scale": GARBAGE_SCALE[unit]}},
                 _T.FAILURE_TYPE_WRONG: wrong,
                 _T.FAILURE_TYPE_DELAYED: {"kind": "sensor_delay", "params": {"samples": DELAY_SAMPLES}}}
    if t not in table:
        raise Unsupported("INJECT_FAILURE", "param2", f"failure type {TYPE_NAMES[t]} of {unit} is not simulated")
    return table[t]


def _int(x: float, what: str) -> int:
    if not (isinstance(x, (int, float)) and x == x and abs(x) < 1e6 and float(x).is_integer()):
        raise FaultError("INJECT_FAILURE", what, f"expected a whole number, got {x!r}")
    return int(x)
