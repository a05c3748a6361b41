"""The extra telemetry streams (link/streams.py) and the plant's battery as the vehicle reports it, through GcsLink."""
import math
import os

os.environ.setdefault("MAVLINK20", "1")

import pytest
from pymavlink.dialects.v20 import common as mavlink

from quav_autopilot.estimation.state import VehicleState
from quav_autopilot.link.gcs import GcsLink
from quav_autopilot.link.snapshot import BatteryReading, ControlOutputs, ImuOffsets
from quav_autopilot.vehicle import Vehicle
from quav_autopilot.runtime.supervisor import Supervisor, SupervisorConfig
from quav_wire.codec import BatteryStatus

HOME = (47.397742, 8.545594, 488.0)


def link_with_state(p=(1.0, 2.0, -3.0), v=(0.3, 0.4, -0.5), yaw=0.5):
    sup = Supervisor(SupervisorConfig(), lambda *a: None)
    link = GcsLink(Vehicle(sup, home_lla=HOME))
    q = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
    link.orders.publish_state(VehicleState(t=1.0, p=p, v=v, q=q, omega=(0.01, 0.02, 0.03)))
    return link


def one(link, name, now=1.0):
    msgid = getattr(mavlink, f"MAVLINK_MSG_ID_{name}")
    return link.message(msgid, now)


def test_position_streams_agree_with_each_other():
    link = link_with_state()
    gpi, gps = one(link, "GLOBAL_POSITION_INT"), one(link, "GPS_RAW_INT")
    assert (gps.lat, gps.lon, gps.alt) == (gpi.lat, gpi.lon, gpi.alt) and gps.fix_type == 3
    assert gps.vel == 50 and gps.cog == round(math.degrees(math.atan2(0.4, 0.3)) * 100)
    hud = one(link, "VFR_HUD")
    assert hud.groundspeed == pytest.approx(0.5) and hud.climb == pytest.approx(0.5)
    assert hud.alt == pytest.approx(HOME[2] + 3.0) and hud.heading == round(math.degrees(0.5))
    alt = one(link, "ALTITUDE")
    assert alt.altitude_relative == pytest.approx(3.0) and alt.altitude_amsl == pytest.approx(491.0)
    aq = one(link, "ATTITUDE_QUATERNION")
    assert (aq.q1, aq.q4) == pytest.approx((math.cos(0.25), math.sin(0.25)), rel=1e-6)
    assert one(link, "SYSTEM_TIME", 2.5).time_boot_ms == 2500
    ts = one(link, "TIMESYNC", 2.5)
    assert ts.tc1 == 0 and ts.ts1 == 2_500_000_000


def test_controller_streams_need_its_outputs():
    link = link_with_state()
    assert one(link, "NAV_CONTROLLER_OUTPUT") is None
    assert [one(link, "SERVO_OUTPUT_RAW").servo1_raw] == [0]
    link.orders.publish_control(ControlOutputs((0.25, 0.5, 0.0, 1.0), 6.0, 12.0, (0.1, -0.2, 0.5), (1.0, 5.0, -7.0),
                                               valid=True))
    s = one(link, "SERVO_OUTPUT_RAW")
    assert (s.servo1_raw, s.servo2_raw, s.servo3_raw, s.servo4_raw) == (1250, 1500, 1000, 2000)
    nav = one(link, "NAV_CONTROLLER_OUTPUT")
    assert nav.wp_dist == 5 and nav.alt_error == pytest.approx(4.0)
    assert nav.nav_roll == pytest.approx(math.degrees(0.1)) and nav.target_bearing == 90
    assert one(link, "VFR_HUD").throttle == 50


def test_the_plants_battery_status_is_reported_as_it_came_with_the_failsafes_charge_state():
    # what the plant sent (three live cells of four: one failed at 0 V), the failsafe at CRITICAL
    rec = BatteryStatus(0, 1, 1, 32767, (3700, 3710, 3690, 0) + (65535,) * 6, 321, 1234, 5678, 6,
                        fault_bitmask=4)
    b = BatteryReading.from_status(rec, charge_state=3)
    assert b.voltage_v == pytest.approx(11.1) and b.cells == 4 and b.remaining == pytest.approx(0.06)
    link = link_with_state()
    link.orders.publish_battery(b)
    st = one(link, "BATTERY_STATUS")
    assert list(st.voltages) == [3700, 3710, 3690, 0] + [65535] * 6
    assert (st.current_battery, st.current_consumed, st.energy_consumed) == (321, 1234, 5678)
    assert (st.battery_remaining, st.charge_state, st.fault_bitmask) == (6, 3, 4)
    sys_status = one(link, "SYS_STATUS")
    assert (sys_status.voltage_battery, sys_status.current_battery, sys_status.battery_remaining) == (11100, 321, 6)
    bit = mavlink.MAV_SYS_STATUS_SENSOR_BATTERY
    assert sys_status.onboard_control_sensors_present & bit and not sys_status.onboard_control_sensors_health & bit
    link.orders.publish_battery(b._replace(charge_state=2))                  # LOW: still healthy
    assert one(link, "SYS_STATUS").onboard_control_sensors_health & bit


def test_highres_imu_is_off_by_default_and_reports_the_calibrated_sample():
    link = link_with_state()
    assert link.interval_us("HIGHRES_IMU") is None              # off unless requested, as on PX4
    assert one(link, "HIGHRES_IMU") is None                     # no IMU sample yet
    from types import SimpleNamespace
    link.orders.publish_imu(SimpleNamespace(time_usec=1_234_000, xacc=0.1, yacc=0.2, zacc=-9.7, xgyro=0.01, ygyro=0.02,
                                       zgyro=0.03, xmag=0.2, ymag=0.0, zmag=0.4, abs_pressure=1013.0,
                                       diff_pressure=0.0, pressure_alt=12.0, temperature=25.0, fields_updated=0xFFFF))
    link.orders.publish_imu_offsets(ImuOffsets((0.05, 0.0, 0.1), (0.0, 0.0, 0.01)))   # raw minus the calibration
    m = mavlink.MAVLink(None).decode(bytearray(link.encode(one(link, "HIGHRES_IMU"))))
    assert m.time_usec == 1_234_000 and (m.xacc, m.zacc, m.zgyro) == pytest.approx((0.05, -9.8, 0.02))
    assert (m.abs_pressure, m.pressure_alt, m.temperature) == pytest.approx((1013.0, 12.0, 25.0))
    assert m.fields_updated == 0x1FFF                           # only the defined bits


def test_every_stream_rate_is_settable():
    link = link_with_state()
    for name in ("VFR_HUD", "GPS_RAW_INT", "ATTITUDE_QUATERNION", "NAV_CONTROLLER_OUTPUT", "SERVO_OUTPUT_RAW",
                 "BATTERY_STATUS", "ALTITUDE", "SYSTEM_TIME", "TIMESYNC", "HIGHRES_IMU"):
        assert link.set_interval(name, 100_000) and link.interval_us(name) == 100_000
        assert link.set_interval(name, -1) and link.interval_us(name) is None


def test_gps_global_origin_on_request_and_ping_answers():
    link = link_with_state()
    g = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    vparse = mavlink.MAVLink(None)

    def send(msg):
        (m,) = vparse.parse_buffer(bytearray(msg.pack(g)))
        return link.handle(m, 3.0)

    out = send(g.command_long_encode(1, 1, 512, 0, 49, 0, 0, 0, 0, 0, 0))
    origin = [m for m in out if m.get_type() == "GPS_GLOBAL_ORIGIN"]
    assert [m.command for m in out if m.get_type() == "COMMAND_ACK"] == [512]
    # home is at NED (0, 0, 0) here: the origin is home
    assert len(origin) == 1 and (origin[0].latitude, origin[0].longitude, origin[0].altitude) == \
        (round(HOME[0] * 1e7), round(HOME[1] * 1e7), round(HOME[2] * 1000))
    (pong,) = send(g.ping_encode(123456, 7, 0, 0))
    assert (pong.get_type(), pong.time_usec, pong.seq, pong.target_system, pong.target_component) == \
        ("PING", 123456, 7, 255, 190)
    assert send(g.ping_encode(123456, 7, 1, 1)) == []          # an answer to someone's ping: nothing
    assert link.link_stats["unknown"] == 0
