"""The plant's HIL side without I/O: sensor models, the datagram per step (checked with pymavlink),
rates, actuator decoding, bad input, lockstep matching, the release rule, and the CLI's checks."""
from __future__ import annotations

import math
import os
import random
import struct

os.environ.setdefault("MAVLINK20", "1")

import pytest
from pymavlink.dialects.v20 import common as mavlink

from quav_config import ConfigError
from quav_sitl_plant import cli
from quav_sitl_plant.dynamics import Plant, quat_from_euler
from quav_sitl_plant.hil import (MAV_FRAME_BODY_FRD, MAV_FRAME_LOCAL_NED, PLANT_COMPID, HilLink)
from quav_sitl_plant.rotors import omega_from_command
from quav_sitl_plant.sensors import (ACCEL_BITS, BARO_BITS, GYRO_BITS, MAG_BITS, SensorSuite,
                                     isa_altitude_m, isa_pressure_hpa, isa_temperature_c,
                                     load_sensor_config, ned_to_geodetic, sensor_config,
                                     specific_force_body)
from quav_sitl_plant.vehicle import load_vehicle
from quav_sitl_plant.wrench import ExternalWrench
from quav_wire import Encoder
from quav_wire.codec import encode_frame
from quav_wire.geodesy import EARTH_RADIUS_M

G = 9.81
ARMED, AUTO, LOCKSTEP = 128, 4, 1
HOME = (47.397742, 8.545594, 488.0)


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


def f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def decode_all(data: bytes) -> dict[str, list]:
    """Every message of a datagram, decoded by pymavlink, by type."""
    mav = mavlink.MAVLink(None)
    mav.robust_parsing = False
    out: dict[str, list] = {}
    for m in mav.parse_buffer(data) or []:
        out.setdefault(m.get_type(), []).append(m)
    return out


def held_link(vehicle, **kw) -> tuple[Plant, HilLink]:
    plant = Plant(vehicle, 0.001, position=(0.0, 0.0, -2.0), held=True, **kw)
    return plant, HilLink(plant, SensorSuite())


def flying_link(vehicle, sensors=None, wrench=None) -> tuple[Plant, HilLink]:
    plant = Plant(vehicle, 0.001, position=(1.0, -2.0, -5.0), velocity=(0.5, -0.3, 0.2),
                  quaternion=quat_from_euler(0.1, -0.2, 0.7), body_rates=(0.05, -0.1, 0.2),
                  rotor_speeds=(230.0, 220.0, 228.0, 224.0), wrench=wrench)
    return plant, HilLink(plant, sensors or SensorSuite())


AP = Encoder(1, 1)


def actuator(t_us: int, u, mode=ARMED | AUTO, flags=LOCKSTEP, enc=AP) -> bytes:
    u = list(u) if not isinstance(u, (int, float)) else [u] * 4
    return enc.hil_actuator_controls(t_us, u + [0.0] * (16 - len(u)), mode, flags)


# ---------------------------------------------------------------- sensor models

def test_isa_and_geodetic_models():
    assert isa_pressure_hpa(0.0) == pytest.approx(1013.25)
    assert isa_pressure_hpa(1000.0) == pytest.approx(898.75, abs=0.05)     # ISA table
    assert isa_temperature_c(1000.0) == pytest.approx(8.5)
    for h in (-100.0, 0.0, 488.0, 3000.0):
        assert isa_altitude_m(isa_pressure_hpa(h)) == pytest.approx(h, abs=1e-6)
    lat, lon, alt = ned_to_geodetic(HOME, 111.19, 0.0, -2.0)
    assert lat - HOME[0] == pytest.approx(0.001, rel=1e-3)                   # 1 mdeg ≈ 111.19 m
    assert lon == HOME[1] and alt == 490.0
    _, lon, _ = ned_to_geodetic(HOME, 0.0, 100.0, 0.0)
    assert (lon - HOME[1]) * math.pi / 180 * EARTH_RADIUS_M * math.cos(math.radians(HOME[0])) == pytest.approx(100.0)


def test_sensors_at_rest_held(vehicle):
    plant, link = held_link(vehicle)
    m = decode_all(link.sample())
    hs = m["HIL_SENSOR"][0]
    assert (hs.xacc, hs.yacc) == (0.0, 0.0) and hs.zacc == pytest.approx(-G, abs=1e-6)
    assert (hs.xgyro, hs.ygyro, hs.zgyro) == (0.0, 0.0, 0.0)
    field = sensor_config()["mag"]["field_ned"]
    assert (hs.xmag, hs.ymag, hs.zmag) == pytest.approx(field, abs=1e-7)     # level, yaw 0
    assert hs.abs_pressure == pytest.approx(isa_pressure_hpa(490.0), abs=1e-3)
    assert hs.pressure_alt == pytest.approx(490.0, abs=0.01)
    assert hs.temperature == pytest.approx(15.0 - 0.0065 * 490.0, abs=1e-4)
    assert hs.diff_pressure == 0.0 and hs.id == 0
    gps = m["HIL_GPS"][0]
    assert (gps.lat, gps.lon, gps.alt) == (round(HOME[0] * 1e7), round(HOME[1] * 1e7), 490000)
    assert (gps.fix_type, gps.satellites_visible, gps.eph, gps.epv) == (3, 10, 100, 100)
    assert (gps.vel, gps.vn, gps.ve, gps.vd, gps.cog) == (0, 0, 0, 0, 65535)
    hq = m["HIL_STATE_QUATERNION"][0]
    assert (hq.xacc, hq.yacc, hq.zacc) == (0, 0, round(-G / 9.80665 * 1000))


def test_sensors_rotate_with_the_attitude(vehicle):
    plant = Plant(vehicle, 0.001, position=(0.0, 0.0, -2.0), quaternion=quat_from_euler(0.0, 0.0, math.pi / 2),
                  held=True)
    link = HilLink(plant, SensorSuite(sensor_config({"mag": {"field_ned": [0.2, 0.0, 0.4]}})))
    hs = decode_all(link.sample())["HIL_SENSOR"][0]
    # yaw +90°: north points along body -y
    assert (hs.xmag, hs.ymag, hs.zmag) == pytest.approx((0.0, -0.2, 0.4), abs=1e-7)
    plant = Plant(vehicle, 0.001, position=(0.0, 0.0, -2.0), quaternion=quat_from_euler(0.3, 0.0, 0.0),
                  held=True)
    hs = decode_all(HilLink(plant).sample())["HIL_SENSOR"][0]
    # rolled right: gravity's reaction appears on body -y... (0, -g sin(phi), -g cos(phi))
    assert (hs.xacc, hs.yacc, hs.zacc) == pytest.approx((0.0, -G * math.sin(0.3), -G * math.cos(0.3)), abs=1e-5)


@pytest.mark.parametrize("case", ["flying", "wrench", "held", "ground"])
def test_fast_specific_force_equals_the_plants(vehicle, case):
    w = ExternalWrench(force_world=(0.3, -0.2, 2.0), torque_euler=(0.05, 0.05, 0.05))
    if case in ("flying", "wrench"):
        plant, _ = flying_link(vehicle, wrench=w if case == "wrench" else None)
        plant.step((240.0, 221.0, 229.0, 223.0))
    elif case == "held":
        plant = Plant(vehicle, 0.001, position=(0, 0, -2), quaternion=quat_from_euler(0.2, 0.1, 1.0), held=True)
    else:
        plant = Plant(vehicle, 0.001, position=(0, 0, 0), quaternion=quat_from_euler(0.0, 0.0, 1.0))
    assert plant.wrench_active == (case == "wrench")
    fast = specific_force_body(plant.state, plant.rotor_speeds, plant.held or plant.on_ground,
                               plant.external_force_world if plant.wrench_active else None,
                               vehicle.c_t, vehicle.mass, vehicle.g)
    assert fast == pytest.approx(plant.specific_force_body, abs=1e-12)


# ---------------------------------------------------------------- the datagram

def test_datagram_matches_the_truth_within_float32(vehicle):
    plant, link = flying_link(vehicle, wrench=ExternalWrench(force_world=(0.0, 0.0, 2.0)))
    for _ in range(5):                                         # 5 steps: t = 5 ms, HSQ due again
        link.sample()
        plant.step((240.0, 221.0, 229.0, 223.0))
    data = link.sample()
    m = decode_all(data)
    assert sorted(m) == ["HIL_SENSOR", "HIL_STATE_QUATERNION", "ODOMETRY"]   # GPS only every 100 ms
    assert all(len(v) == 1 for v in m.values())
    x = plant.state
    t_us = 5000
    sf = plant.specific_force_body
    hs = m["HIL_SENSOR"][0]
    assert hs.get_srcSystem() == 1 and hs.get_srcComponent() == PLANT_COMPID
    assert hs.time_usec == t_us and hs.fields_updated == ACCEL_BITS | GYRO_BITS
    assert (hs.xacc, hs.yacc, hs.zacc) == tuple(f32(v) for v in sf)
    assert (hs.xgyro, hs.ygyro, hs.zgyro) == tuple(f32(v) for v in x[10:13])
    od = m["ODOMETRY"][0]
    assert od.time_usec == t_us
    assert (od.frame_id, od.child_frame_id) == (MAV_FRAME_LOCAL_NED, MAV_FRAME_LOCAL_NED)
    assert (od.x, od.y, od.z) == tuple(f32(v) for v in x[0:3])
    assert list(od.q) == [f32(v) for v in x[6:10]]
    assert (od.vx, od.vy, od.vz) == tuple(f32(v) for v in x[3:6])
    assert (od.rollspeed, od.pitchspeed, od.yawspeed) == tuple(f32(v) for v in x[10:13])
    assert math.isnan(od.pose_covariance[0]) and math.isnan(od.velocity_covariance[0])
    assert (od.estimator_type, od.quality, od.reset_counter) == (mavlink.MAV_ESTIMATOR_TYPE_MOCAP, 100, 0)
    hq = m["HIL_STATE_QUATERNION"][0]
    assert hq.time_usec == t_us
    assert list(hq.attitude_quaternion) == [f32(v) for v in x[6:10]]
    assert (hq.rollspeed, hq.pitchspeed, hq.yawspeed) == tuple(f32(v) for v in x[10:13])
    lat, lon, alt = ned_to_geodetic(HOME, *x[0:3])
    assert (hq.lat, hq.lon, hq.alt) == (round(lat * 1e7), round(lon * 1e7), round(alt * 1000))
    assert (hq.vx, hq.vy, hq.vz) == tuple(round(v * 100) for v in x[3:6])
    assert hq.true_airspeed == hq.ind_airspeed == round(math.dist(x[3:6], (0, 0, 0)) * 100)
    assert (hq.xacc, hq.yacc, hq.zacc) == tuple(round(v / 9.80665 * 1000) for v in sf)


def test_gps_message_fields(vehicle):
    plant, link = flying_link(vehicle)
    gps = decode_all(link.sample())["HIL_GPS"][0]
    x = plant.state
    lat, lon, alt = ned_to_geodetic(HOME, *x[0:3])
    assert gps.time_usec == 0 and gps.fix_type == 3
    assert (gps.lat, gps.lon, gps.alt) == (round(lat * 1e7), round(lon * 1e7), round(alt * 1000))
    assert (gps.vn, gps.ve, gps.vd) == (50, -30, 20)
    assert gps.vel == round(math.hypot(0.5, -0.3) * 100)
    assert gps.cog == round(math.degrees(math.atan2(-0.3, 0.5)) % 360 * 100)


def test_odometry_body_frame_option(vehicle):
    sensors = SensorSuite(sensor_config({"odometry": {"velocity_frame": "body_frd"}}))
    plant, link = flying_link(vehicle, sensors)
    od = decode_all(link.sample())["ODOMETRY"][0]
    assert od.child_frame_id == MAV_FRAME_BODY_FRD
    w, x, y, z = plant.quaternion
    R = ((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
         (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
         (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))
    vb = [sum(R[i][j] * plant.velocity[i] for i in range(3)) for j in range(3)]
    assert (od.vx, od.vy, od.vz) == pytest.approx(vb, abs=1e-6)


def test_fields_updated_and_message_rates(vehicle):
    plant, link = held_link(vehicle)
    flags, times, n = [], [], {"HIL_GPS": 0, "HIL_STATE_QUATERNION": 0, "ODOMETRY": 0}
    for _ in range(1000):                                      # 1 s at 1 kHz
        m = decode_all(link.sample())
        hs = m["HIL_SENSOR"][0]
        flags.append(hs.fields_updated)
        times.append(hs.time_usec)
        for k in n:
            n[k] += len(m.get(k, []))
        link.advance()
    assert times == [k * 1000 for k in range(1000)]            # sim time, strictly increasing
    assert all(f & 0x3F == 0x3F for f in flags)                # ACCEL|GYRO every sample
    mag = [k for k, f in enumerate(flags) if f & MAG_BITS == MAG_BITS]
    baro = [k for k, f in enumerate(flags) if f & BARO_BITS == BARO_BITS]
    assert mag == list(range(0, 1000, 10))                     # 100 Hz
    assert baro == list(range(0, 1000, 20))                    # 50 Hz
    assert all(f & ~(ACCEL_BITS | GYRO_BITS | MAG_BITS | BARO_BITS) == 0 for f in flags)
    assert n == {"HIL_GPS": 10, "HIL_STATE_QUATERNION": 200, "ODOMETRY": 1000}


def test_baro_and_mag_hold_their_values_between_updates(vehicle):
    plant = Plant(vehicle, 0.001, position=(0.0, 0.0, -2.0), velocity=(0.0, 0.0, -1.0))
    link = HilLink(plant)
    seen = []
    for _ in range(25):
        seen.append(decode_all(link.sample())["HIL_SENSOR"][0])
        plant.step((300.0,) * 4)
    assert len({s.abs_pressure for s in seen[:20]}) == 1
    assert seen[20].abs_pressure < seen[0].abs_pressure        # climbed: lower pressure


# ---------------------------------------------------------------- faults, noise, config

def test_faults_off_and_stuck(vehicle):
    cfg = sensor_config({"imu": {"gyro_fault": "off"}, "mag": {"fault": "stuck"},
                         "gps": {"fault": "off"}, "odometry": {"fault": "off"}})
    plant = Plant(vehicle, 0.001, position=(0.0, 0.0, -2.0), body_rates=(0.1, 0.0, 0.0))
    link = HilLink(plant, SensorSuite(cfg))
    first = decode_all(link.sample())
    assert "HIL_GPS" not in first and "ODOMETRY" not in first
    hs0 = first["HIL_SENSOR"][0]
    assert hs0.fields_updated & GYRO_BITS == 0 and hs0.fields_updated & ACCEL_BITS == ACCEL_BITS
    seen = [hs0]
    for _ in range(20):                                        # t = 1..20 ms, rolling
        plant.step((250.0, 200.0, 250.0, 200.0))
        seen.append(decode_all(link.sample())["HIL_SENSOR"][0])
    for k in (10, 20):                                         # mag due, but stuck
        assert seen[k].fields_updated & MAG_BITS == MAG_BITS
        assert (seen[k].xmag, seen[k].ymag, seen[k].zmag) == (hs0.xmag, hs0.ymag, hs0.zmag)
    assert all(s.fields_updated & GYRO_BITS == 0 for s in seen)
    link.sensors.set_fault("mag", "none")
    for _ in range(10):
        plant.step((250.0, 200.0, 250.0, 200.0))
        hs = decode_all(link.sample())["HIL_SENSOR"][0]
    assert hs.fields_updated & MAG_BITS == MAG_BITS            # t = 30 ms
    assert (hs.xmag, hs.ymag, hs.zmag) != (hs0.xmag, hs0.ymag, hs0.zmag)   # it has rolled since
    with pytest.raises(ValueError):
        link.sensors.set_fault("lidar", "off")


def test_a_live_sensor_off_on_odometry_stops_odometry_from_its_step_until_it_ends(vehicle):
    from quav_sitl_plant.faults import FaultSchedule, parse_fault
    from quav_sitl_plant.faults.apply import PlantFaults
    plant = Plant(vehicle, 0.001, position=(0.0, 0.0, -2.0))
    link = HilLink(plant, SensorSuite())
    fault = parse_fault({"kind": "sensor_off", "target": "odometry", "onset_s": 0.005, "duration_s": 0.003,
                         "from_release": False})
    link.attach_faults(PlantFaults(FaultSchedule([fault], dt=plant.dt), vehicle))
    odometry = []
    for _ in range(12):
        odometry.append("ODOMETRY" in decode_all(link.sample()))
        link.advance()
    # the fault acts on the steps that begin at 5, 6 and 7 ms: the samples sent after them lack ODOMETRY
    assert odometry == [True] * 6 + [False] * 3 + [True] * 3


def test_odometry_faults_act_on_the_position_it_reports_and_not_on_the_ground_truth(vehicle):
    from quav_sitl_plant.faults import FaultSchedule, parse_fault
    from quav_sitl_plant.faults.apply import PlantFaults
    plant = Plant(vehicle, 0.001, position=(0.0, 0.0, -2.0))
    link = HilLink(plant, SensorSuite(sensor_config({"ground_truth": {"rate_hz": 1000.0}})))
    faults = [parse_fault({"kind": "sensor_bias", "target": "odometry", "onset_s": 0.003, "duration_s": 0.003,
                           "from_release": False, "params": {"bias": [1.0, -0.5, 0.25]}}),
              parse_fault({"kind": "sensor_delay", "target": "odometry", "onset_s": 0.008, "duration_s": 0.004,
                           "from_release": False, "params": {"samples": 2}})]
    link.attach_faults(PlantFaults(FaultSchedule(faults, dt=plant.dt), vehicle))
    rows = []
    for _ in range(14):
        m = decode_all(link.sample())
        odo = m["ODOMETRY"][0]
        rows.append(((odo.x, odo.y, odo.z), plant.position, "HIL_STATE_QUATERNION" in m))
        link.advance()
    truth = [r[1] for r in rows]
    for k, (odo, _, gt) in enumerate(rows):
        expect = truth[k]
        if 4 <= k <= 6:       # the bias acts on the samples after the steps that begin at 3, 4 and 5 ms
            expect = (truth[k][0] + 1.0, truth[k][1] - 0.5, truth[k][2] + 0.25)
        elif 9 <= k <= 12:    # the delay: the oldest of the last 3 samples since its onset (the queue fills first)
            expect = truth[max(9, k - 2)]
        assert odo == pytest.approx(expect, abs=1e-6), k
        assert gt                                   # the ground truth keeps coming, untouched
    assert truth[12] != pytest.approx(truth[10], abs=1e-6)     # the vehicle moves: the delay is visible


def test_noise_is_seeded_and_per_sensor(vehicle):
    def run(cfg):
        plant, link = held_link(vehicle)
        link.sensors = SensorSuite(sensor_config(cfg))
        out = []
        for _ in range(30):
            hs = decode_all(link.sample())["HIL_SENSOR"][0]
            out.append((hs.xacc, hs.yacc, hs.zacc, hs.xgyro, hs.abs_pressure))
            link.advance()
        return out

    base = {"seed": 7, "imu": {"accel_noise": 0.05, "accel_bias": [0.1, 0.0, 0.0]}, "baro": {"noise_hpa": 0.01}}
    a, b = run(base), run(base)
    assert a == b                                              # same seed: same stream
    assert run({**base, "seed": 8}) != a
    assert sum(s[0] for s in a) / 30 == pytest.approx(0.1, abs=0.05)
    # turning on gyro noise leaves the accelerometer's stream untouched
    c = run({**base, "imu": {**base["imu"], "gyro_noise": 0.01}})
    assert [s[:3] for s in c] == [s[:3] for s in a] and [s[3] for s in c] != [s[3] for s in a]


def test_defaults_are_noise_free_and_config_errors_name_the_field(tmp_path):
    cfg = sensor_config()
    assert cfg["seed"] == 0 and cfg["imu"]["accel_noise"] == 0.0 and cfg["gps"]["fault"] == "none"
    with pytest.raises(ConfigError, match="imu.acel_noise"):
        sensor_config({"imu": {"acel_noise": 0.1}}, "x.toml")
    with pytest.raises(ConfigError, match="gps.fault"):
        sensor_config({"gps": {"fault": "broken"}}, "x.toml")
    f = tmp_path / "sensors.toml"
    f.write_text("seed = 3\n[sensors]\n")
    with pytest.raises(ConfigError, match="sensors"):
        load_sensor_config(f)
    f.write_text("[sensors]\nseed = 3\n[sensors.mag]\nrate_hz = 25\n")
    c = load_sensor_config(f, seed=11)
    assert c["seed"] == 11 and c["mag"]["rate_hz"] == 25.0 and c.source == str(f)


# ---------------------------------------------------------------- incoming

def test_actuator_controls_set_the_rotor_command(vehicle):
    plant, link = held_link(vehicle)
    u = (0.2, 0.25, 0.3, 0.35)
    assert link.feed(actuator(0, u), ("127.0.0.1", 5000), 0)
    assert link.omega_cmd == tuple(omega_from_command(f32(x), vehicle.omega_max) for x in u)
    assert link.armed and link.auto_enabled and link.autopilot_lockstep
    assert link.peer == ("127.0.0.1", 5000)
    # disarmed: the rotors are commanded to zero, the wire command is kept
    assert link.feed(actuator(1000, u, mode=AUTO), None, 1000)
    assert not link.armed and link.omega_cmd == (0.0,) * 4
    link.advance()
    assert plant.rotor_command == (0.0,) * 4


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, -0.01, 1.01, 1e9])
def test_bad_controls_are_counted_and_the_previous_command_kept(vehicle, bad):
    plant, link = held_link(vehicle)
    assert link.feed(actuator(0, 0.25), None, 0)
    before = link.omega_cmd
    assert link.feed(actuator(1000, [0.25, bad, 0.25, 0.25], mode=0), None, 1000)   # still the reply
    assert link.counters.bad_controls == 1
    assert link.omega_cmd == before and link.armed                       # its mode ignored too
    link.advance()
    assert plant.rotor_command == before


def test_lockstep_matching(vehicle):
    plant, link = held_link(vehicle)
    assert not link.feed(actuator(0, 0.2), None, 5000)                   # stale: answers sample 0
    assert link.counters.stale_reply == 1 and link.counters.applied == 0
    assert link.feed(actuator(5000, 0.2), None, 5000)
    assert link.feed(actuator(9000, 0.2), None, 5000)                    # ahead: accepted, noted
    assert link.counters.time_ahead == 1
    assert link.feed(actuator(0, 0.2, flags=0), None, 5000)             # no LOCKSTEP flag: by order
    assert link.autopilot_lockstep is False
    assert link.feed(actuator(0, 0.3), None, None)                       # free-running: always
    hb = AP.heartbeat(2, 12, 0, 0, 3)
    assert not link.feed(hb, ("127.0.0.1", 6000), 5000)                  # a kick, not a reply
    assert link.peer == ("127.0.0.1", 6000) and link.counters.heartbeat == 1


def test_bad_input_is_dropped_and_counted_never_raises(vehicle):
    plant, link = held_link(vehicle)
    good = actuator(0, 0.2)
    assert link.feed(good, ("127.0.0.1", 1), 0)
    n0 = link.valid_messages
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    wrong_sys = actuator(0, 0.9, enc=Encoder(7, 1))
    own = link.sample()                                                  # our own datagram echoed
    foreign = encode_frame(76, bytes(33), sysid=1, compid=1, crc_extra=152)   # COMMAND_LONG
    cases = [b"", b"\x00" * 40, b"hello world", bytes(bad_crc), good[:-3], wrong_sys, foreign, own]
    for data in cases:
        assert not link.feed(data, ("127.0.0.1", 1), 0)                  # from the paired peer: parsed
    d = link.counts()["dropped"]
    assert d["bad_crc"] == 1 and d["truncated"] >= 1 and d["wrong_sysid"] == 1
    assert d["empty_datagram"] >= 4 and d["ignored_msgid"] >= 1         # COMMAND_LONG
    assert d["foreign_compid"] >= 4                                      # our own 4 msgs (compid 200)
    assert d["garbage_bytes"] > 0
    assert link.valid_messages == n0 and link.peer == ("127.0.0.1", 1)   # garbage never moves the peer
    assert link.omega_cmd == (omega_from_command(f32(0.2), vehicle.omega_max),) * 4
    rng = random.Random(1)
    for _ in range(2000):                                                # fuzz: never raises
        blob = bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 120)))
        if rng.random() < 0.5:
            blob = b"\xfd" + blob
        link.feed(blob, None, 0)
        link.feed(blob, None, None)
    assert link.feed(actuator(0, 0.4), None, 0)


def test_the_first_valid_peer_pairs_the_link_and_no_stranger_reaches_an_actuator_path(vehicle):
    """Trust: the first valid autopilot datagram pairs the address and compid; later ones from another
    address (or compid) are dropped and counted, whatever the lockstep flag (fails on the old code, where
    any valid frame with the autopilot's sysid moved the peer and flags = 0 answered the sample)."""
    plant, link = held_link(vehicle)
    me, stranger = ("127.0.0.1", 5000), ("127.0.0.1", 5001)
    assert link.feed(actuator(0, 0.2, mode=0), me, 0)
    before = link.omega_wire
    attacks = [AP.heartbeat(2, 12, 0, 0, 3), actuator(1000, 1.0), actuator(1000, 1.0, flags=0)]
    for data in attacks:
        assert not link.feed(data, stranger, 1000)                       # lockstep, awaiting sample 1
        assert not link.feed(data, stranger, None)                       # free-running
    d = link.counts()["dropped"]
    assert d["foreign_source"] == 6 and link.peer == me
    assert link.omega_wire == before and not link.armed and link.counters.applied == 1
    other_comp = Encoder(1, 2)                                           # same sysid, other component
    for src in (me, None):                                               # None: TCP / Zenoh, no address
        assert not link.feed(actuator(1000, 1.0, flags=0, enc=other_comp), src, None)
    assert link.counts()["dropped"]["foreign_compid"] == 2 and not link.armed
    assert link.feed(actuator(1000, 0.3), me, 1000) and link.armed       # the paired autopilot still flies


def test_a_peer_given_up_front_is_the_only_one_ever_heard(vehicle):
    plant = Plant(vehicle, 0.001, position=(0.0, 0.0, -2.0), held=True)
    me = ("127.0.0.1", 5000)
    link = HilLink(plant, SensorSuite(), peer=me)
    assert not link.feed(actuator(0, 0.9), ("127.0.0.1", 4999), 0)      # first, but not the one named
    assert link.counters.foreign_source == 1 and link.peer == me and link.valid_messages == 0
    assert link.feed(actuator(0, 0.2), me, 0)


def test_stream_mode_reassembles_split_frames(vehicle):
    plant = Plant(vehicle, 0.001, position=(0, 0, -2), held=True)
    link = HilLink(plant, stream=True)
    data = actuator(0, 0.3)
    assert not link.feed(data[:7], None, 0)
    assert link.feed(data[7:], None, 0)


# ---------------------------------------------------------------- release rule

def test_release_needs_armed_and_auto(vehicle):
    w = ExternalWrench(force_world=(0.0, 0.0, 2.0))
    plant = Plant(vehicle, 0.001, position=(0.0, 0.0, -2.0), held=True, wrench=w)
    link = HilLink(plant)
    hover = vehicle.hover_omega / vehicle.omega_max
    for k, mode in enumerate([0, ARMED, AUTO, ARMED]):
        assert link.feed(actuator(k * 1000, hover, mode=mode), None, k * 1000)
        assert not link.advance()
        assert plant.held and plant.position == (0.0, 0.0, -2.0) and not plant.wrench_active
    assert plant.rotor_command == (f32(hover) * vehicle.omega_max,) * 4   # armed: rotors follow
    assert link.feed(actuator(4000, hover, mode=ARMED | AUTO), None, 4000)
    assert link.advance()
    assert not plant.held and plant.release_time == pytest.approx(0.004)
    assert link.released_at_us == 4000
    assert plant.wrench_active                                         # the wrench counts from release
    for k in range(5, 200):
        link.feed(actuator(k * 1000, hover), None, k * 1000)
        link.advance()
    assert plant.position[2] > -2.0                                    # pushed down by f_e = 2 N


def test_ground_start_and_hover_hold(vehicle):
    plant = Plant(vehicle, 0.001, position=(0.0, 0.0, 0.0))
    link = HilLink(plant)
    assert plant.on_ground and not plant.held
    hs = decode_all(link.sample())["HIL_SENSOR"][0]
    assert hs.zacc == pytest.approx(-G)
    hover = vehicle.hover_omega / vehicle.omega_max
    for k in range(300):
        link.feed(actuator(k * 1000, min(1.0, hover * 1.05), mode=ARMED), None, k * 1000)
        link.advance()
    assert not plant.on_ground and plant.position[2] < 0.0           # took off (no auto needed)


# ---------------------------------------------------------------- CLI checks (no process)

@pytest.mark.parametrize("argv, needle", [
    (["--rate", "3000"], "--rate"),
    (["--log-rate", "2000"], "--log-rate"),
    (["--scenario", "S9"], "no such scenario"),
    (["--inertia", "guess"], "--inertia"),
    (["--port", "5000", "--transport", "zenoh"], "--port"),
    (["--zenoh-endpoint", "tcp/10.0.0.1:7447", "--transport", "zenoh"], "loopback"),
    (["--autopilot-port", "5000", "--transport", "tcp"], "--autopilot-port"),
])
def test_cli_rejects_bad_arguments(argv, needle, capsys):
    assert cli.main(argv) == 2
    assert needle in capsys.readouterr().err


def test_cli_names_the_bad_file_and_field(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text("[gps]\nrate_hz = 5000\n")
    assert cli.main(["--config", str(f), "--rate", "1000"]) == 2
    err = capsys.readouterr().err
    assert str(f) in err and "gps.rate_hz" in err
    f.write_text("[baro]\nnoise = 1\n")
    assert cli.main(["--config", str(f)]) == 2
    assert "baro.noise" in capsys.readouterr().err
    bad = tmp_path / "sc.toml"
    bad.write_text('name = "x"\nstart = "orbit"\n')
    assert cli.main(["--scenario", str(bad)]) == 2
    assert "start" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        cli.main(["--speed", "fast"])
    assert e.value.code == 2


def test_cli_builds_the_run_config(tmp_path):
    args = cli.build_parser().parse_args(["--scenario", "S2", "--instance", "2", "--no-lockstep",
                                          "--speed", "0", "--seed", "5", "--inertia", "table"])
    cfg = cli.config_from_args(args, ["--scenario", "S2"])
    assert cfg.sysid == 3 and not cfg.lockstep and cfg.speed == 0.0
    assert cfg.vehicle.mass == 0.975 and cfg.vehicle.inertia_set == "table"
    assert cfg.sensors["seed"] == 5 and cfg.scenario.start == "paper"
    assert cfg.autopilot_port is None
    args = cli.build_parser().parse_args(["--autopilot-port", "14580"])
    assert cli.config_from_args(args, []).autopilot_port == 14580


def test_step_stats_quantiles_with_bounded_memory():
    from quav_sitl_plant.runner import StepStats

    st = StepStats()
    values = [10.0 + 0.5 * (k % 100) for k in range(10000)] + [2500.0, 250000.0]
    for v in values:
        st.add(v)
    s = st.summary()
    assert s["n"] == len(values) and s["max"] == 250000.0
    assert s["mean"] == pytest.approx(sum(values) / len(values), abs=0.01)
    assert s["p50"] == pytest.approx(35.0, abs=0.6) and s["p99"] == pytest.approx(59.5, abs=0.6)
    assert st.quantile(1.0) == 250000.0 and len(st.bins) == 19900
    assert StepStats().summary() == {"n": 0}
