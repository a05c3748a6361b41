"""Telemetry: every message the vehicle streams or sends on request, each a pure function of one
`Snapshot` (link/snapshot.py), and the table of stream rates.

A builder is `build(mav, now, snap, link) -> message | list | None` (None while its inputs are missing:
the messages that need the state estimate are skipped while there is none or it is not finite). `link`
gives the link's own facts: `cfg` (GcsConfig: sensors, capabilities, version), `sysid`, `bad_packets`,
`drop_rate()` and `mission_count()` (items of the uploaded plan).

Default rates: HEARTBEAT 1 Hz, SYS_STATUS 1 Hz, ATTITUDE 50 Hz, LOCAL_POSITION_NED 50 Hz,
GLOBAL_POSITION_INT 10 Hz, EXTENDED_SYS_STATE 5 Hz, MISSION_CURRENT 1 Hz, HOME_POSITION 0.5 Hz, VFR_HUD
4 Hz, GPS_RAW_INT 5 Hz, ATTITUDE_QUATERNION 10 Hz, NAV_CONTROLLER_OUTPUT 2 Hz, SERVO_OUTPUT_RAW 5 Hz,
BATTERY_STATUS 1 Hz, ALTITUDE 5 Hz, SYSTEM_TIME 1 Hz, TIMESYNC 0.2 Hz, DEBUG_VECT 5 Hz (POS_ERR, F_HAT,
TAU_HAT, PROGRESS together), HIGHRES_IMU off (the calibrated IMU, on request, as on PX4's normal link).
AUTOPILOT_VERSION and GPS_GLOBAL_ORIGIN only on request. Streams run on fixed grids of integer
microseconds (`RateGroup`), so they never drift.

GLOBAL_POSITION_INT, GPS_RAW_INT and GPS_GLOBAL_ORIGIN map NED about home by quav_wire.geodesy, as
missions do (`ned_to_lla`); HOME_POSITION carries home's geodetic position as given. GPS_RAW_INT reports the estimate as a 3D fix (the state comes from mocap in SITL:
accuracies are the configured ones, not measured). SYSTEM_TIME carries time_unix_usec 0 (unknown: the
vehicle runs on simulated time and never reads the wall clock).
"""
from __future__ import annotations

import math

from quav_wire.geodesy import alt_amsl, down_from_amsl, global_from_ned, ned_from_global
from quav_wire.ints import INT16, INT32, UINT16, boot_ms, clamp_int, time_ns, time_us

from ..control.euler_model import euler_from_quaternion
from ..runtime.rate_group import RateGroup
from ..runtime.supervisor import Mode
from . import modes
from .mavlink_ids import (MAV_AUTOPILOT_PX4, MAV_STATE_ACTIVE, MAV_STATE_BOOT, MAV_STATE_CALIBRATING,
                          MAV_STATE_CRITICAL, MAV_STATE_STANDBY, MAV_TYPE_QUADROTOR, MISSION_MODE_IN_MISSION,
                          MISSION_MODE_SUSPENDED, MISSION_STATE_NO_MISSION, MSG_ALTITUDE, MSG_ATTITUDE,
                          MSG_ATTITUDE_QUATERNION, MSG_AUTOPILOT_VERSION, MSG_BATTERY_STATUS, MSG_DEBUG_VECT,
                          MSG_EXTENDED_SYS_STATE, MSG_GLOBAL_POSITION_INT, MSG_GPS_GLOBAL_ORIGIN,
                          MSG_GPS_RAW_INT, MSG_HEARTBEAT, MSG_HIGHRES_IMU, MSG_HOME_POSITION,
                          MSG_LOCAL_POSITION_NED, MSG_MISSION_CURRENT, MSG_NAV_CONTROLLER_OUTPUT,
                          MSG_SERVO_OUTPUT_RAW, MSG_SYS_STATUS, MSG_SYSTEM_TIME, MSG_TIMESYNC, MSG_VFR_HUD,
                          ESTIMATE_BITS, SENSOR_BATTERY, SENSOR_GEOFENCE, UINT16_MAX, message_id)
from .snapshot import Snapshot

#: Default telemetry rates [Hz] by message id (0: off until requested).
DEFAULT_RATES_HZ: dict[int, float] = {
    MSG_HEARTBEAT: 1.0, MSG_SYS_STATUS: 1.0, MSG_ATTITUDE: 50.0, MSG_LOCAL_POSITION_NED: 50.0,
    MSG_GLOBAL_POSITION_INT: 10.0, MSG_EXTENDED_SYS_STATE: 5.0, MSG_MISSION_CURRENT: 1.0,
    MSG_HOME_POSITION: 0.5, MSG_VFR_HUD: 4.0, MSG_GPS_RAW_INT: 5.0, MSG_ATTITUDE_QUATERNION: 10.0,
    MSG_NAV_CONTROLLER_OUTPUT: 2.0, MSG_SERVO_OUTPUT_RAW: 5.0, MSG_BATTERY_STATUS: 1.0, MSG_ALTITUDE: 5.0,
    MSG_SYSTEM_TIME: 1.0, MSG_TIMESYNC: 0.2, MSG_DEBUG_VECT: 5.0, MSG_HIGHRES_IMU: 0.0,
}

#: REQUEST_DATA_STREAM groups (MAV_DATA_STREAM) -> the messages they stand for here (ArduPilot's grouping)
DATA_STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    1: (MSG_GPS_RAW_INT,),
    2: (MSG_SYS_STATUS, MSG_MISSION_CURRENT, MSG_NAV_CONTROLLER_OUTPUT),
    3: (MSG_SERVO_OUTPUT_RAW,),
    6: (MSG_LOCAL_POSITION_NED, MSG_GLOBAL_POSITION_INT),
    10: (MSG_ATTITUDE,),
    11: (MSG_VFR_HUD,),
    12: (MSG_BATTERY_STATUS, MSG_ALTITUDE),
}

#: DEBUG_VECT names, sent together at the stream's rate: the tracking error, the estimated external
#: force and torque, and the plan's progress (elapsed s, duration s, fraction)
DEBUG_VECTS = ("POS_ERR", "F_HAT", "TAU_HAT", "PROGRESS")


def ned_to_lla(home_lla: tuple[float, float, float], home_ned, p) -> tuple[float, float, float]:
    """Geodetic position (lat, lon [deg], alt AMSL [m]) of NED point `p`, home (at `home_lla`) at
    `home_ned`: quav_wire.geodesy's map about home, the one missions and the plant's GPS use."""
    lat, lon = global_from_ned(p[0] - home_ned[0], p[1] - home_ned[1], home_lla)
    return lat, lon, alt_amsl(home_lla[2], p[2] - home_ned[2])


def lla_to_ned(home_lla: tuple[float, float, float], home_ned, lat: float, lon: float,
               alt: float) -> tuple[float, float, float]:
    """Inverse of `ned_to_lla`."""
    n, e = ned_from_global(lat, lon, home_lla)
    return home_ned[0] + n, home_ned[1] + e, home_ned[2] + down_from_amsl(home_lla[2], alt)


# ---------------------------------------------------------------------------------------- helpers

def usable_state(snap: Snapshot):
    """The state estimate if there is one and it is finite, else None."""
    s = snap.state
    return s if s is not None and s.is_finite() else None


def fresh(snap: Snapshot, now: float) -> bool:
    """A finite state estimate no older than the supervisor's state timeout."""
    s = snap.state
    return s is not None and s.is_finite() and now - s.t <= snap.status.state_timeout_s


def _yaw(s) -> float:
    w, x, y, z = s.q
    return euler_from_quaternion(w, x, y, z)[2]


def _e7(deg: float) -> int:
    return clamp_int(deg * 1e7, *INT32)


def _mm(m: float) -> int:
    return clamp_int(m * 1000.0, *INT32)


# ---------------------------------------------------------------------------------------- builders

def heartbeat(mav, now: float, snap: Snapshot, link):
    st = snap.status
    base, custom = modes.encode(st.mode, st.armed)
    if snap.state is None:
        status = MAV_STATE_BOOT
    elif snap.calibrating:
        status = MAV_STATE_CALIBRATING
    elif st.armed:
        status = MAV_STATE_ACTIVE if fresh(snap, now) and st.failsafe is None else MAV_STATE_CRITICAL
    else:
        status = MAV_STATE_STANDBY
    return mav.heartbeat_encode(MAV_TYPE_QUADROTOR, MAV_AUTOPILOT_PX4, base, custom, status, 3)


def sys_status(mav, now: float, snap: Snapshot, link):
    present = enabled = link.cfg.sensors
    health = present & ~ESTIMATE_BITS
    alive, lost = snap.status.sensors     # what the failsafes know (runtime/failsafe.py)
    if fresh(snap, now):
        health |= present & ESTIMATE_BITS
    elif alive:
        health |= present & alive         # a state-loss descent: the IMU and barometer still work
    health &= ~lost
    # the geofence: present with one to keep to, enabled when a breach does something, healthy unless
    # breached (healthy too when absent: MAVProxy reports any unhealthy bit as "fence breach")
    st = snap.status
    if st.fence_active:
        present |= SENSOR_GEOFENCE
        if st.fence_action != 0:
            enabled |= SENSOR_GEOFENCE
    if st.fence_breach is None:
        health |= SENSOR_GEOFENCE
    b = snap.battery
    # the battery: present and enabled once the plant reports a pack, unhealthy from CRITICAL on
    if b is not None:
        present |= SENSOR_BATTERY
        enabled |= SENSOR_BATTERY
        if b.charge_state < 3:
            health |= SENSOR_BATTERY
    volt, amps, left = (UINT16_MAX, -1, -1) if b is None else (
        clamp_int(b.voltage_v * 1000.0, 0, UINT16_MAX - 1), clamp_int(b.current_a * 100.0, -1, 32767),
        clamp_int(100.0 * b.remaining, -1, 100))
    return mav.sys_status_encode(present, enabled, health, 0, volt, amps, left,
                                 min(link.drop_rate(), 10000), min(link.bad_packets, UINT16_MAX), 0, 0, 0, 0)


def attitude(mav, now: float, snap: Snapshot, link):
    s = usable_state(snap)
    if s is None:
        return None
    w, x, y, z = s.q
    roll, pitch, yaw = euler_from_quaternion(w, x, y, z)
    return mav.attitude_encode(boot_ms(now), roll, pitch, yaw, *s.omega)


def local_position(mav, now: float, snap: Snapshot, link):
    s = usable_state(snap)
    if s is None:
        return None
    return mav.local_position_ned_encode(boot_ms(now), *s.p, *s.v)


def global_position(mav, now: float, snap: Snapshot, link):
    s = usable_state(snap)
    if s is None:
        return None
    home = snap.home
    lat, lon, alt = ned_to_lla(home.lla, home.ned, s.p)
    hdg = clamp_int((math.degrees(_yaw(s)) % 360.0) * 100.0, 0, 36000) % 36000
    return mav.global_position_int_encode(
        boot_ms(now), _e7(lat), _e7(lon), _mm(alt), _mm(home.ned[2] - s.p[2]),
        clamp_int(s.v[0] * 100.0, *INT16), clamp_int(s.v[1] * 100.0, *INT16), clamp_int(s.v[2] * 100.0, *INT16),
        hdg)


def extended_sys_state(mav, now: float, snap: Snapshot, link):
    return mav.extended_sys_state_encode(0, int(snap.status.landed))   # vtol_state UNDEFINED


def home_position(mav, now: float, snap: Snapshot, link):
    home = snap.home
    lat, lon, alt = home.lla
    n, e, d = home.ned
    return mav.home_position_encode(_e7(lat), _e7(lon), _mm(alt), float(n), float(e), float(d),
                                    [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, time_us(now))


def mission_current(mav, now: float, snap: Snapshot, link):
    st = snap.status
    n = link.mission_count() if st.flown_items is None else st.flown_items
    state = int(st.mission_phase) if n else MISSION_STATE_NO_MISSION
    mode = MISSION_MODE_IN_MISSION if st.mode == Mode.MISSION else MISSION_MODE_SUSPENDED
    return mav.mission_current_encode(st.current_seq & 0xFFFF, n if n else UINT16_MAX, state, mode)


def gps_global_origin(mav, now: float, snap: Snapshot, link):
    """The geodetic position of the local NED origin (MAVSDK's get_gps_global_origin)."""
    lat, lon, alt = ned_to_lla(snap.home.lla, snap.home.ned, (0.0, 0.0, 0.0))
    return mav.gps_global_origin_encode(_e7(lat), _e7(lon), _mm(alt), time_us(now))


def autopilot_version(mav, now: float, snap: Snapshot, link):
    major, minor, patch = link.cfg.sw_version
    version = (major & 0xFF) << 24 | (minor & 0xFF) << 16 | (patch & 0xFF) << 8 | 0xFF  # release
    return mav.autopilot_version_encode(
        link.cfg.capabilities, version, version, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0,
        0x5155_4156_0000_0000 | link.sysid)   # uid: "QUAV" + sysid


def vfr_hud(mav, now: float, snap: Snapshot, link):
    s = usable_state(snap)
    if s is None:
        return None
    out = snap.control
    gs = math.hypot(s.v[0], s.v[1])
    heading = clamp_int(math.degrees(_yaw(s)), -360, 360) % 360
    throttle = clamp_int(100.0 * out.thrust_n / out.thrust_max_n, 0, 100) if out.valid else 0
    alt = snap.home.lla[2] + (snap.home.ned[2] - s.p[2])
    return mav.vfr_hud_encode(gs, gs, heading, throttle, alt, -s.v[2])


def gps_raw_int(mav, now: float, snap: Snapshot, link):
    s = usable_state(snap)
    if s is None:
        return None
    lat, lon, alt = ned_to_lla(snap.home.lla, snap.home.ned, s.p)
    vel = math.hypot(s.v[0], s.v[1])
    cog = clamp_int(math.degrees(math.atan2(s.v[1], s.v[0])) * 100.0, -36000, 36000) % 36000 if vel > 0.05 \
        else 65535
    return mav.gps_raw_int_encode(time_us(now), 3, _e7(lat), _e7(lon), _mm(alt), 50, 50,
                                  clamp_int(vel * 100.0, 0, 65534), cog, 12)


def attitude_quaternion(mav, now: float, snap: Snapshot, link):
    s = usable_state(snap)
    if s is None:
        return None
    w, x, y, z = s.q
    return mav.attitude_quaternion_encode(boot_ms(now), w, x, y, z, *s.omega, [0.0, 0.0, 0.0, 0.0])


def nav_controller_output(mav, now: float, snap: Snapshot, link):
    s, out = usable_state(snap), snap.control
    if s is None or not out.valid or out.ref_p is None:
        return None
    d = [r - p for r, p in zip(out.ref_p, s.p)]
    bearing = clamp_int(math.degrees(math.atan2(d[1], d[0])), *INT16) if math.hypot(d[0], d[1]) > 1e-3 else 0
    return mav.nav_controller_output_encode(
        math.degrees(out.eta_d[0]), math.degrees(out.eta_d[1]), clamp_int(math.degrees(out.eta_d[2]), *INT16),
        bearing, clamp_int(math.hypot(d[0], d[1], d[2]), *UINT16), s.p[2] - out.ref_p[2], 0.0, 0.0)


def servo_output_raw(mav, now: float, snap: Snapshot, link):
    out = snap.control
    pwm = [clamp_int(1000.0 + 1000.0 * u, 1000, 2000) for u in out.u] if out.valid else [0] * 4
    return mav.servo_output_raw_encode(time_us(now) & 0xFFFFFFFF, 0, *pwm, 0, 0, 0, 0,
                                       0, 0, 0, 0, 0, 0, 0, 0)


def battery_status(mav, now: float, snap: Snapshot, link):
    b = snap.battery
    if b is None:
        return None
    n = min(b.cells, 10)
    cells = [clamp_int(v, 0, 65534) for v in b.cell_mv[:n]] + [65535] * (10 - n)
    remaining = clamp_int(100.0 * b.remaining, -1, 100)
    return mav.battery_status_encode(0, 1, 1, 32767, cells, clamp_int(b.current_a * 100.0, -1, 32767),
                                     clamp_int(b.used_mah, -1, INT32[1]), clamp_int(b.energy_j / 100.0, -1, INT32[1]),
                                     remaining, 0, b.charge_state, [0, 0, 0, 0], 0, b.fault_bitmask & 0xFFFFFFFF)


def altitude(mav, now: float, snap: Snapshot, link):
    s = usable_state(snap)
    if s is None:
        return None
    rel = snap.home.ned[2] - s.p[2]
    amsl = snap.home.lla[2] + rel
    return mav.altitude_encode(time_us(now), amsl, amsl, -s.p[2], rel, float("nan"), max(0.0, rel))


def system_time(mav, now: float, snap: Snapshot, link):
    return mav.system_time_encode(0, boot_ms(now))


def timesync(mav, now: float, snap: Snapshot, link):
    """A request (tc1 = 0) stamped with our time [ns], as PX4 sends them."""
    return mav.timesync_encode(0, time_ns(now))


def debug_vect(mav, now: float, snap: Snapshot, link):
    """The DEBUG_VECTS, together (a list: ground tools read them by name, e.g. quav-gcs status)."""
    out = snap.control
    if not out.valid:
        return None
    t_us = time_us(now)
    values = {"POS_ERR": out.pos_err, "F_HAT": out.f_hat, "TAU_HAT": out.tau_hat, "PROGRESS": out.progress}
    return [mav.debug_vect_encode(name.encode(), t_us, *(float(c) for c in values[name])) for name in DEBUG_VECTS]


def highres_imu(mav, now: float, snap: Snapshot, link):
    """The vehicle's calibrated IMU (what the IMU-aided state source uses), stamped with its sample time."""
    h = snap.imu
    if h is None:
        return None
    (ax, ay, az), (gx, gy, gz) = snap.imu_offsets.accel, snap.imu_offsets.gyro
    return mav.highres_imu_encode(h.time_usec, h.xacc - ax, h.yacc - ay, h.zacc - az, h.xgyro - gx, h.ygyro - gy,
                                  h.zgyro - gz, h.xmag, h.ymag, h.zmag, h.abs_pressure, h.diff_pressure,
                                  h.pressure_alt, h.temperature, h.fields_updated & 0x1FFF)


#: Streamed messages -> builder (every id in DEFAULT_RATES_HZ has one).
BUILDERS = {
    MSG_HEARTBEAT: heartbeat, MSG_SYS_STATUS: sys_status, MSG_ATTITUDE: attitude,
    MSG_LOCAL_POSITION_NED: local_position, MSG_GLOBAL_POSITION_INT: global_position,
    MSG_EXTENDED_SYS_STATE: extended_sys_state, MSG_MISSION_CURRENT: mission_current,
    MSG_HOME_POSITION: home_position, MSG_VFR_HUD: vfr_hud, MSG_GPS_RAW_INT: gps_raw_int,
    MSG_ATTITUDE_QUATERNION: attitude_quaternion, MSG_NAV_CONTROLLER_OUTPUT: nav_controller_output,
    MSG_SERVO_OUTPUT_RAW: servo_output_raw, MSG_BATTERY_STATUS: battery_status, MSG_ALTITUDE: altitude,
    MSG_SYSTEM_TIME: system_time, MSG_TIMESYNC: timesync, MSG_DEBUG_VECT: debug_vect,
    MSG_HIGHRES_IMU: highres_imu,
}
#: Everything REQUEST_MESSAGE can ask for: the streams and the on-request-only messages.
ONE_SHOT = {**BUILDERS, MSG_AUTOPILOT_VERSION: autopilot_version, MSG_GPS_GLOBAL_ORIGIN: gps_global_origin}


class StreamTable:
    """Which streams run at which interval. rates_hz: message id or name -> Hz (0 = off), over the
    defaults. `due(now_us)` lists the ids whose grid point has come (each group advances once)."""

    def __init__(self, rates_hz=None) -> None:
        self._default_hz = dict(DEFAULT_RATES_HZ)
        for key, hz in (rates_hz or {}).items():
            msgid = message_id(key)
            if msgid not in BUILDERS:
                raise ValueError(f"no telemetry stream for message id {msgid}")
            self._default_hz[msgid] = float(hz)
        self.groups: dict[int, RateGroup | None] = {}
        for msgid in BUILDERS:
            self.set_interval(msgid, 0)

    def interval_us(self, msgid: int | str) -> int | None:
        """Current interval of a stream [us]; None when disabled; KeyError when not a stream."""
        group = self.groups[message_id(msgid)]
        return None if group is None else group.period_us

    def set_interval(self, msgid: int | str, interval_us: float) -> bool:
        """Set a stream's interval: > 0 us, -1 disable, 0 back to the default. False if not a stream."""
        msgid = message_id(msgid)
        if msgid not in BUILDERS:
            return False
        if interval_us == 0:
            hz = self._default_hz.get(msgid, 0.0)
            self.groups[msgid] = RateGroup(f"msg{msgid}", hz) if hz > 0 else None
        elif interval_us < 0:
            self.groups[msgid] = None
        else:
            self.groups[msgid] = RateGroup(f"msg{msgid}", 1e6 / interval_us)
        return True

    def data_stream_rate(self, group_id: int) -> tuple[int, bool] | None:
        """(fastest rate [Hz], any on) of a REQUEST_DATA_STREAM group; None if not a group here."""
        msgids = DATA_STREAM_GROUPS.get(group_id)
        if msgids is None:
            return None
        periods = [self.groups[m].period_us for m in msgids if self.groups.get(m) is not None]
        return (int(round(1e6 / min(periods))) if periods else 0), bool(periods)
