"""The battery pack in the plant (quav_sitl_plant/battery.py), its fault kinds, and its BATTERY_STATUS over
the HIL link (quav_sitl_plant/hil.py)."""
import dataclasses

import pytest

from quav_sitl_plant.battery import BatteryParams, Pack
from quav_sitl_plant.dynamics import Plant
from quav_sitl_plant.faults import FaultSchedule, parse_fault
from quav_sitl_plant.faults.apply import PlantFaults
from quav_sitl_plant.hil import HilLink
from quav_sitl_plant.vehicle import load_vehicle
from quav_wire import MSG_ID_BATTERY_STATUS, FrameParser

SHAFT_W = 4 * 7.5e-7 * 250.0 ** 3          # four rotors at 250 rad/s: ~47 W


def test_the_pack_drains_with_the_shaft_power_and_sags_under_its_current():
    b = Pack(BatteryParams())
    for _ in range(600):                    # 10 minutes in 1 s steps
        b.update(1.0, SHAFT_W)
    power = SHAFT_W / 0.7 + 2.0
    assert b.voltage_v * b.current_a == pytest.approx(power, rel=1e-9)
    assert b.used_mah == pytest.approx(b.current_a * 600 / 3.6, rel=0.02)
    assert b.energy_j == pytest.approx(power * 600, rel=1e-3)
    assert 0.8 < b.remaining < 0.9 and b.remaining == pytest.approx(b.charge, abs=1e-9)
    # the terminal voltage is the open-circuit one (at the start of the interval) less R I
    ocv = b.ocv
    b.update(1.0, SHAFT_W)
    assert b.voltage_v == pytest.approx(ocv - 0.02 * b.current_a, rel=1e-12) and b.voltage_v < b.ocv
    heavier = Pack(BatteryParams())
    heavier.update(1.0, 3 * SHAFT_W)
    light = Pack(BatteryParams())
    light.update(1.0, SHAFT_W)
    assert heavier.voltage_v < light.voltage_v and heavier.used_mah > 2.5 * light.used_mah


def test_capacity_loss_cell_failure_and_faster_drain_each_do_what_they_say():
    healthy, lossy, leaky, broken = (Pack(BatteryParams()) for _ in range(4))
    for b in (healthy, lossy, leaky, broken):
        b.update(60.0, SHAFT_W)             # one minute used
    lossy.set_faults(capacity_factor=0.1)
    assert lossy.used_mah == healthy.used_mah                                   # the charge used is kept
    assert 1.0 - lossy.remaining == pytest.approx(10 * (1.0 - healthy.remaining), rel=1e-9)
    leaky.set_faults(drain_factor=50.0)
    healthy.update(1.0, SHAFT_W)
    before = leaky.used_mah
    leaky.update(1.0, SHAFT_W)
    assert leaky.used_mah - before == pytest.approx(50.0 * leaky.current_a / 3.6, rel=1e-9)
    assert leaky.current_a == pytest.approx(healthy.current_a, rel=1e-3)        # the sensor sees the load
    broken.set_faults(failed_cells=1)
    broken.update(1.0, SHAFT_W)
    assert broken.cell_voltages[3] == 0.0 and broken.voltage_v < 0.76 * healthy.voltage_v
    assert broken.charge > 0.9 and broken.remaining == 0.0      # 3 cells read as an empty 4S pack
    broken.set_faults(failed_cells=4)
    broken.update(1.0, SHAFT_W)
    assert (broken.voltage_v, broken.current_a, broken.remaining) == (0.0, 0.0, 0.0)


def _kind(kind, **params):
    return parse_fault({"kind": kind, "onset_s": 0.5, "duration_s": 1.0, "from_release": False, "params": params})


def test_battery_fault_kinds_take_effect_at_their_onset_and_combine():
    assert _kind("battery_cell_fail").target == "battery"
    sch = FaultSchedule([_kind("battery_capacity_loss", loss=0.5), _kind("battery_drain", factor=10.0),
                         _kind("battery_drain", factor=3.0), _kind("battery_cell_fail", cells=2)])
    assert sch.battery.capacity_factor == 1.0 and sch.battery.drain_factor == 1.0
    sch.advance(0.4, None)
    assert sch.battery.failed_cells == 0
    sch.advance(0.5, None)
    b = sch.battery
    assert (b.capacity_factor, b.drain_factor, b.failed_cells) == (0.5, 30.0, 2)
    sch.advance(1.5, None)
    assert (sch.battery.capacity_factor, sch.battery.drain_factor, sch.battery.failed_cells) == (1.0, 1.0, 0)


def _reports(link, steps):
    out = []
    parser = FrameParser()
    for _ in range(steps):
        for f in parser.feed(link.sample()):
            if f.msgid == MSG_ID_BATTERY_STATUS:
                out.append((link.time_us, f.msg))
        link.advance()
    return out


def test_the_plant_reports_its_pack_at_10_hz_and_a_fault_reaches_it_through_the_hil_link():
    v = load_vehicle()
    plant = Plant(v, 0.001, position=(0.0, 0.0, -2.0), held=True)
    link = HilLink(plant)
    w = v.hover_omega / v.omega_max
    link.feed(link.encoder.hil_actuator_controls(0, (w,) * 4, 128, 0))      # armed: the rotors at hover
    sch = FaultSchedule([parse_fault({"kind": "battery_cell_fail", "onset_s": 0.25, "from_release": False})])
    link.attach_faults(PlantFaults(sch, v))
    reps = _reports(link, 501)
    assert [t for t, _ in reps] == [0, 100_000, 200_000, 300_000, 400_000, 500_000]
    t, m = reps[2]
    pack_v = sum(m.voltages[:4]) / 1000.0
    assert m.voltages[4:] == (65535,) * 6 and 16.0 < pack_v < 16.8 and m.fault_bitmask == 0
    # P = V I: the hover shaft power over the efficiency, plus the avionics
    assert pack_v * m.current_battery / 100.0 == pytest.approx(plant.shaft_power / 0.7 + 2.0, rel=0.01)
    assert m.battery_remaining == 100 and m.current_consumed == 0
    t, m = reps[3]                                  # the first report after the cell failed
    assert m.voltages[3] == 0 and m.fault_bitmask & 4 and m.battery_remaining == 0
    assert sum(m.voltages[:3]) / 1000.0 < 0.76 * pack_v


def test_a_vehicle_file_may_make_the_rotors_top_speed_follow_the_packs_voltage():
    base = load_vehicle()
    for limits in (False, True):
        v = base.replaced(battery=dataclasses.replace(base.battery, limits_speed=limits))
        plant = Plant(v, 0.001, position=(0.0, 0.0, -2.0), held=True)
        link = HilLink(plant)
        link.feed(link.encoder.hil_actuator_controls(0, (1.0,) * 4, 128, 0))     # armed, full command
        sch = FaultSchedule([parse_fault({"kind": "battery_cell_fail", "onset_s": 0.05, "from_release": False})])
        link.attach_faults(PlantFaults(sch, v))
        _reports(link, 301)
        top = max(plant.rotor_speeds)
        if limits:      # three cells of four, sagging under the full-speed current
            assert top == pytest.approx(v.omega_max * link.pack.voltage_v / 16.8, rel=1e-9) and top < 0.75 * v.omega_max
        else:
            assert top == v.omega_max
