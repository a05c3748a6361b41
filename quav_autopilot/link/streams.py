"""Builders of the telemetry a ground station expects beyond the basics (GcsLink registers them as
streams): VFR_HUD, GPS_RAW_INT, ATTITUDE_QUATERNION, NAV_CONTROLLER_OUTPUT, SERVO_OUTPUT_RAW,
BATTERY_STATUS, ALTITUDE, SYSTEM_TIME, TIMESYNC, DEBUG_VECT and HIGHRES_IMU (off unless requested, as on PX4's
normal link). Pure functions of the state, the controller's outputs
and the home point; each returns one pymavlink message, or None while its inputs are missing.

GPS_RAW_INT reports the estimate as a 3D fix (the state comes from mocap in SITL: accuracies are the
configured ones, not measured). SYSTEM_TIME carries time_unix_usec 0 (unknown: the vehicle runs on
simulated time and never reads the wall clock).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..control.euler_model import euler_from_quaternion
from quav_wire.ints import INT16, UINT16, boot_ms, clamp_int, time_ns, time_us

from ..estimation.state import VehicleState

MSG_SYSTEM_TIME = 2
MSG_GPS_RAW_INT = 24
MSG_ATTITUDE_QUATERNION = 31
MSG_SERVO_OUTPUT_RAW = 36
MSG_NAV_CONTROLLER_OUTPUT = 62
MSG_VFR_HUD = 74
MSG_TIMESYNC = 111
MSG_HIGHRES_IMU = 105
MSG_ALTITUDE = 141
MSG_BATTERY_STATUS = 147
MSG_DEBUG_VECT = 250

DEFAULT_RATES_HZ = {MSG_VFR_HUD: 4.0, MSG_GPS_RAW_INT: 5.0, MSG_ATTITUDE_QUATERNION: 10.0,
                    MSG_NAV_CONTROLLER_OUTPUT: 2.0, MSG_SERVO_OUTPUT_RAW: 5.0, MSG_BATTERY_STATUS: 1.0,
                    MSG_ALTITUDE: 5.0, MSG_SYSTEM_TIME: 1.0, MSG_TIMESYNC: 0.2, MSG_DEBUG_VECT: 5.0,
                    MSG_HIGHRES_IMU: 0.0}

#: DEBUG_VECT names, sent together at the stream's rate: the tracking error, the estimated external
#: force and torque, and the plan's progress (elapsed s, duration s, fraction)
DEBUG_VECTS = ("POS_ERR", "F_HAT", "TAU_HAT", "PROGRESS")

_I32 = (-(2 ** 31), 2 ** 31 - 1)


_clamp = clamp_int         # every integer field goes through it: nothing out of range reaches the packer


@dataclass
class Outputs:
    """What the controller did at the last step (the app fills it in): rotor commands u in 0..1 (the
    wire's normalisation, omega = u * omega_max), collective thrust and its maximum [N], the desired
    attitude [rad], the reference position (NED) and the battery (telemetry.battery.Battery)."""

    u: tuple = (0.0, 0.0, 0.0, 0.0)
    thrust_n: float = 0.0
    thrust_max_n: float = 1.0
    eta_d: tuple = (0.0, 0.0, 0.0)
    ref_p: tuple | None = None
    pos_err: tuple = (0.0, 0.0, 0.0)
    f_hat: tuple = (0.0, 0.0, 0.0)
    tau_hat: tuple = (0.0, 0.0, 0.0)
    progress: tuple = (0.0, 0.0, 0.0)      # elapsed [s], duration [s], fraction of the plan in force
    battery: object = None
    #: the latest raw IMU sample (a HIL_SENSOR record: time_usec, xacc.., xgyro.., xmag.., abs_pressure,
    #: diff_pressure, pressure_alt, temperature, fields_updated) and the calibration offsets (accel, gyro)
    #: HIGHRES_IMU takes off it; applied only when the message is built
    imu: object = None
    imu_offsets: tuple = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    valid: bool = False
    extra: dict = field(default_factory=dict)


def _yaw(s: VehicleState) -> float:
    w, x, y, z = s.q
    return euler_from_quaternion(w, x, y, z)[2]


def vfr_hud(mav, now: float, s: VehicleState | None, out: Outputs, home_lla, home_ned):
    if s is None:
        return None
    gs = math.hypot(s.v[0], s.v[1])
    heading = _clamp(math.degrees(_yaw(s)), -360, 360) % 360
    throttle = _clamp(100.0 * out.thrust_n / out.thrust_max_n, 0, 100) if out.valid else 0
    alt = home_lla[2] + (home_ned[2] - s.p[2])
    return mav.vfr_hud_encode(gs, gs, heading, throttle, alt, -s.v[2])


def gps_raw_int(mav, now: float, s: VehicleState | None, out: Outputs, home_lla, home_ned):
    from .gcs import ned_to_lla
    if s is None:
        return None
    lat, lon, alt = ned_to_lla(home_lla, home_ned, s.p)
    vel = math.hypot(s.v[0], s.v[1])
    cog = _clamp(math.degrees(math.atan2(s.v[1], s.v[0])) * 100.0, -36000, 36000) % 36000 if vel > 0.05 else 65535
    return mav.gps_raw_int_encode(time_us(now), 3, _clamp(lat * 1e7, *_I32), _clamp(lon * 1e7, *_I32),
                                  _clamp(alt * 1000.0, *_I32), 50, 50, _clamp(vel * 100.0, 0, 65534), cog, 12)


def attitude_quaternion(mav, now: float, s: VehicleState | None, out: Outputs, home_lla, home_ned):
    if s is None:
        return None
    w, x, y, z = s.q
    return mav.attitude_quaternion_encode(boot_ms(now), w, x, y, z, *s.omega,
                                          [0.0, 0.0, 0.0, 0.0])


def nav_controller_output(mav, now: float, s: VehicleState | None, out: Outputs, home_lla, home_ned):
    if s is None or not out.valid or out.ref_p is None:
        return None
    d = [r - p for r, p in zip(out.ref_p, s.p)]
    bearing = _clamp(math.degrees(math.atan2(d[1], d[0])), *INT16) if math.hypot(d[0], d[1]) > 1e-3 else 0
    return mav.nav_controller_output_encode(
        math.degrees(out.eta_d[0]), math.degrees(out.eta_d[1]), _clamp(math.degrees(out.eta_d[2]), *INT16),
        bearing, _clamp(math.hypot(d[0], d[1], d[2]), *UINT16), s.p[2] - out.ref_p[2], 0.0,
        0.0)


def servo_output_raw(mav, now: float, s: VehicleState | None, out: Outputs, home_lla, home_ned):
    pwm = [_clamp(1000.0 + 1000.0 * u, 1000, 2000) for u in out.u] if out.valid else [0] * 4
    return mav.servo_output_raw_encode(time_us(now) & 0xFFFFFFFF, 0, *pwm, 0, 0, 0, 0,
                                       0, 0, 0, 0, 0, 0, 0, 0)


def battery_status(mav, now: float, s: VehicleState | None, out: Outputs, home_lla, home_ned):
    b = out.battery
    if b is None:
        return None
    cells = [_clamp(b.voltage_v / b.cfg.cells * 1000.0, 0, 65534)] * b.cfg.cells + [65535] * (10 - b.cfg.cells)
    remaining = _clamp(100.0 * b.remaining, 0, 100)
    return mav.battery_status_encode(0, 1, 1, 32767, cells, _clamp(b.current_a * 100.0, -1, 32767),
                                     _clamp(b.used_mah, -1, 2 ** 31 - 1), _clamp(b.energy_j / 100.0, -1, 2 ** 31 - 1),
                                     remaining, 0, 1 if remaining > 30 else (2 if remaining > 15 else 3),
                                     [0, 0, 0, 0], 0, 0)


def altitude(mav, now: float, s: VehicleState | None, out: Outputs, home_lla, home_ned):
    if s is None:
        return None
    rel = home_ned[2] - s.p[2]
    amsl = home_lla[2] + rel
    return mav.altitude_encode(time_us(now), amsl, amsl, -s.p[2], rel, float("nan"), max(0.0, rel))


def system_time(mav, now: float, s, out, home_lla, home_ned):
    return mav.system_time_encode(0, boot_ms(now))


def timesync(mav, now: float, s, out, home_lla, home_ned):
    """A request (tc1 = 0) stamped with our time [ns], as PX4 sends them."""
    return mav.timesync_encode(0, time_ns(now))


def debug_vect(mav, now: float, s, out: Outputs, home_lla, home_ned):
    """The DEBUG_VECTS, together (a list: ground tools read them by name, e.g. quav-gcs status)."""
    if not out.valid:
        return None
    t_us = time_us(now)
    values = {"POS_ERR": out.pos_err, "F_HAT": out.f_hat, "TAU_HAT": out.tau_hat, "PROGRESS": out.progress}
    return [mav.debug_vect_encode(name.encode(), t_us, *(float(c) for c in values[name])) for name in DEBUG_VECTS]


def highres_imu(mav, now: float, s, out: Outputs, home_lla, home_ned):
    """The vehicle's calibrated IMU (what the IMU-aided state source uses), stamped with its sample time."""
    h = out.imu
    if h is None:
        return None
    (ax, ay, az), (gx, gy, gz) = out.imu_offsets
    return mav.highres_imu_encode(h.time_usec, h.xacc - ax, h.yacc - ay, h.zacc - az, h.xgyro - gx, h.ygyro - gy,
                                  h.zgyro - gz, h.xmag, h.ymag, h.zmag, h.abs_pressure, h.diff_pressure,
                                  h.pressure_alt, h.temperature, h.fields_updated & 0x1FFF)


BUILDERS = {MSG_VFR_HUD: vfr_hud, MSG_GPS_RAW_INT: gps_raw_int, MSG_ATTITUDE_QUATERNION: attitude_quaternion,
            MSG_NAV_CONTROLLER_OUTPUT: nav_controller_output, MSG_SERVO_OUTPUT_RAW: servo_output_raw,
            MSG_BATTERY_STATUS: battery_status, MSG_ALTITUDE: altitude, MSG_SYSTEM_TIME: system_time,
            MSG_TIMESYNC: timesync, MSG_DEBUG_VECT: debug_vect, MSG_HIGHRES_IMU: highres_imu}
