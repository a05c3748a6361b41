"""INJECT_FAILURE's unit x type -> the plant's faults (quav_sitl_plant/faults/mavlink_map.py)."""
import pytest
from pymavlink.dialects.v20 import common as m

from quav_sitl_plant.faults import FaultError
from quav_sitl_plant.faults.mavlink_map import Unsupported, translate


@pytest.mark.parametrize("unit,type_,instance,expect", [
    (m.FAILURE_UNIT_SENSOR_GYRO, m.FAILURE_TYPE_OFF, 0, [("sensor_off", "gyro")]),
    (m.FAILURE_UNIT_SENSOR_GPS, m.FAILURE_TYPE_WRONG, 1, [("gps_jump", "gps")]),
    (m.FAILURE_UNIT_SENSOR_BARO, m.FAILURE_TYPE_GARBAGE, 0, [("sensor_garbage", "baro")]),
    (m.FAILURE_UNIT_SENSOR_VIO, m.FAILURE_TYPE_DELAYED, 0, [("sensor_delay", "odometry")]),
    (m.FAILURE_UNIT_SYSTEM_MOTOR, m.FAILURE_TYPE_OFF, 3, [("rotor_off", "rotor3")]),
    (m.FAILURE_UNIT_SYSTEM_MOTOR, m.FAILURE_TYPE_WRONG, 0, [("rotor_loss", f"rotor{i}") for i in (1, 2, 3, 4)]),
    (m.FAILURE_UNIT_SYSTEM_MOTOR, m.FAILURE_TYPE_SLOW, 2, [("motor_lag", "rotor2")]),
    (m.FAILURE_UNIT_SYSTEM_BATTERY, m.FAILURE_TYPE_OFF, 0, [("battery_capacity_loss", "battery")]),
    (m.FAILURE_UNIT_SYSTEM_BATTERY, m.FAILURE_TYPE_WRONG, 1, [("battery_cell_fail", "battery")]),
    (m.FAILURE_UNIT_SYSTEM_BATTERY, m.FAILURE_TYPE_SLOW, 0, [("battery_drain", "battery")]),
])
def test_a_supported_failure_becomes_named_faults(unit, type_, instance, expect):
    faults, clear = translate(unit, type_, instance)
    assert [(f.kind, f.target) for f in faults] == expect
    assert [f.id for f in faults] == clear and all(i.startswith("mavlink.") for i in clear)


def test_ok_clears_what_the_unit_was_given():
    injected, _ = translate(m.FAILURE_UNIT_SYSTEM_MOTOR, m.FAILURE_TYPE_OFF, 0)
    faults, clear = translate(m.FAILURE_UNIT_SYSTEM_MOTOR, m.FAILURE_TYPE_OK, 0)
    assert faults == [] and clear == [f.id for f in injected]


@pytest.mark.parametrize("unit,type_,instance,exc,words", [
    (m.FAILURE_UNIT_SYSTEM_SERVO, m.FAILURE_TYPE_OFF, 0, Unsupported, "SYSTEM_SERVO is not simulated"),
    (m.FAILURE_UNIT_SYSTEM_BATTERY, m.FAILURE_TYPE_STUCK, 0, Unsupported, "STUCK of battery"),
    (m.FAILURE_UNIT_SYSTEM_BATTERY, m.FAILURE_TYPE_OFF, 2, FaultError, "one battery"),
    (m.FAILURE_UNIT_SENSOR_GYRO, m.FAILURE_TYPE_INTERMITTENT, 0, Unsupported, "INTERMITTENT of gyro"),
    (m.FAILURE_UNIT_SYSTEM_MOTOR, m.FAILURE_TYPE_GARBAGE, 1, Unsupported, "GARBAGE of motor"),
    (m.FAILURE_UNIT_SYSTEM_MOTOR, m.FAILURE_TYPE_OFF, 5, FaultError, "motors 1-4"),
    (m.FAILURE_UNIT_SENSOR_MAG, m.FAILURE_TYPE_OFF, 2, FaultError, "one mag"),
    (57, m.FAILURE_TYPE_OFF, 0, FaultError, "unknown failure unit 57"),
    (m.FAILURE_UNIT_SENSOR_MAG, 99, 0, FaultError, "unknown failure type 99"),
    (m.FAILURE_UNIT_SENSOR_MAG, float("nan"), 0, FaultError, "whole number"),
    (m.FAILURE_UNIT_SENSOR_MAG, 1.5, 0, FaultError, "whole number"),
])
def test_what_cannot_be_done_is_refused_naming_it(unit, type_, instance, exc, words):
    with pytest.raises(exc) as e:
        translate(unit, type_, instance)
    assert words in str(e.value)
