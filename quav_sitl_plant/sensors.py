"""Sensor models of the plant: what the simulated vehicle's sensors read, from the truth. Pure, no I/O.

Every model samples the rigid-body truth (NED world, FRD body, quaternion (w, x, y, z) body→NED):

  IMU           accel = specific force R^T (a - g e3) [m/s^2] body FRD (≈ (0, 0, -9.81) at rest),
                gyro = body rates [rad/s] FRD. Sampled at every physics step (every HIL_SENSOR).
  magnetometer  a constant earth field [gauss] given in NED, rotated into the body (R^T m).
  barometer     ISA (troposphere): p = 1013.25 (1 - 2.25577e-5 h)^5.25588 [hPa] at altitude
                h = home_alt - z [m AMSL]; temperature = 15 - 0.0065 h + offset [°C];
                pressure_alt [m] = the ISA altitude of the (noisy) pressure.
  GPS           lat/lon by quav_wire.geodesy's map about home (PX4's azimuthal equidistant
                projection, radius 6371000 m: the one the vehicle's telemetry and missions use);
                alt = home_alt - z [m AMSL]; NED velocity [m/s]; fix type, eph/epv [cm],
                satellites from the configuration.

Each sensor has its own rate (except the IMU, which is the HIL_SENSOR rate = the physics rate);
a sensor's value is held between its updates. Rates are scheduled on integer simulated
microseconds: a sensor of period P updates at the first sample with t >= its next due time, then
the due time advances by P (never more than one update per sample, no bursts after a gap).

Imperfections are configuration (all off by default): white Gaussian noise (1-sigma per sample),
constant bias, and a fault mode per sensor — "none", "off" (no new sample: HIL_SENSOR without the
group's fields_updated bits, no HIL_GPS, no ODOMETRY) or "stuck" (the last good sample repeated,
still flagged as new, as PX4's failure injection does). Each sensor draws from its own
``random.Random`` seeded from (seed, sensor name), so turning noise on in one sensor leaves the
others' streams unchanged and a run is reproducible from its logged seed. ``SensorSuite.set_fault``
changes a fault mode at run time (the hook for live fault injection).

Configuration (TOML, every key optional; see ``SENSOR_SCHEMA``)::

    seed = 0
    [home]      lat_deg = 47.397742   lon_deg = 8.545594   alt_m = 488.0   # PX4's default home
    [imu]       accel_noise = 0.0  accel_bias = [0, 0, 0]  accel_fault = "none"   # m/s^2
                gyro_noise = 0.0   gyro_bias = [0, 0, 0]   gyro_fault = "none"    # rad/s
    [mag]       rate_hz = 100  field_ned = [0.2154, 0.0113, 0.4289]  noise = 0  bias = [0,0,0]  fault
    [baro]      rate_hz = 50   noise_hpa = 0  bias_hpa = 0  temperature_offset_c = 0  fault
    [gps]       rate_hz = 10   pos_noise_m = 0  alt_noise_m = 0  vel_noise_ms = 0
                eph_cm = 100  epv_cm = 100  satellites = 10  fix_type = 3  fault
    [odometry]  velocity_frame = "local_ned"  fault = "none"     # every step, truth (mocap grade)
    [ground_truth] rate_hz = 200                                 # HIL_STATE_QUATERNION
"""
from __future__ import annotations

import math
import random
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from quav_config import ConfigError, Field, load_toml, parse
from quav_wire.geodesy import MapProjection, alt_amsl, alt_mm
from quav_wire.ints import clamp_int as _clamp_int

from .rotation import to_body

__all__ = [
    "SENSOR_SCHEMA", "SensorConfig", "SensorSuite", "sensor_config", "load_sensor_config",
    "isa_pressure_hpa", "isa_altitude_m", "isa_temperature_c", "ned_to_geodetic",
    "specific_force_body", "FAULT_MODES", "SENSOR_UNITS",
]

FAULT_MODES = ("none", "off", "stuck")
SENSOR_UNITS = ("accel", "gyro", "mag", "baro", "gps", "odometry")
VELOCITY_FRAMES = ("local_ned", "body_frd")

ISA_P0_HPA = 1013.25
ISA_T0_C = 15.0
ISA_LAPSE = 0.0065                  # K/m
_ISA_K = 2.25577e-5                 # L / T0 [1/m]
_ISA_N = 5.25588                    # g M / (R L)
_ISA_INV_N = 1.0 / _ISA_N
_NAN = float("nan")
_UINT16_MAX = 65535                 # HIL_GPS eph / epv: unknown

#: HIL_SENSOR.fields_updated groups (all bits of a group, as PX4 requires)
ACCEL_BITS = 0x007
GYRO_BITS = 0x038
MAG_BITS = 0x1C0
BARO_BITS = 0x1A00                  # abs_pressure | pressure_alt | temperature

_F = Field
SENSOR_SCHEMA = {
    "seed": _F("int", 0, lo=0, hi=2**63 - 1, doc="seed of every sensor's noise generator"),
    "home": {
        "lat_deg": _F("float", 47.397742, lo=-89.0, hi=89.0, doc="deg, latitude of NED origin"),
        "lon_deg": _F("float", 8.545594, lo=-180.0, hi=180.0, doc="deg, longitude of NED origin"),
        "alt_m": _F("float", 488.0, lo=-500.0, hi=10000.0, doc="m AMSL of NED z = 0"),
    },
    "imu": {
        "accel_noise": _F("float", 0.0, lo=0.0, hi=100.0, doc="m/s^2, 1-sigma per sample, each axis"),
        "accel_bias": _F("floats", (0.0, 0.0, 0.0), length=3, lo=-100.0, hi=100.0, doc="m/s^2 FRD"),
        "accel_fault": _F("str", "none", choices=FAULT_MODES),
        "gyro_noise": _F("float", 0.0, lo=0.0, hi=10.0, doc="rad/s, 1-sigma per sample, each axis"),
        "gyro_bias": _F("floats", (0.0, 0.0, 0.0), length=3, lo=-10.0, hi=10.0, doc="rad/s FRD"),
        "gyro_fault": _F("str", "none", choices=FAULT_MODES),
    },
    "mag": {
        "rate_hz": _F("float", 100.0, lo=0.01, hi=100000.0, doc="Hz"),
        "field_ned": _F("floats", (0.2154, 0.0113, 0.4289), length=3, lo=-2.0, hi=2.0,
                        doc="gauss, earth field in NED (about WMM at PX4's default home)"),
        "noise": _F("float", 0.0, lo=0.0, hi=2.0, doc="gauss, 1-sigma per sample, each axis"),
        "bias": _F("floats", (0.0, 0.0, 0.0), length=3, lo=-2.0, hi=2.0, doc="gauss, body FRD"),
        "fault": _F("str", "none", choices=FAULT_MODES),
    },
    "baro": {
        "rate_hz": _F("float", 50.0, lo=0.01, hi=100000.0, doc="Hz"),
        "noise_hpa": _F("float", 0.0, lo=0.0, hi=100.0, doc="hPa, 1-sigma per sample"),
        "bias_hpa": _F("float", 0.0, lo=-100.0, hi=100.0, doc="hPa"),
        "temperature_offset_c": _F("float", 0.0, lo=-100.0, hi=100.0, doc="°C added to ISA"),
        "fault": _F("str", "none", choices=FAULT_MODES),
    },
    "gps": {
        "rate_hz": _F("float", 10.0, lo=0.01, hi=100000.0, doc="Hz"),
        "pos_noise_m": _F("float", 0.0, lo=0.0, hi=1000.0, doc="m, 1-sigma, north and east each"),
        "alt_noise_m": _F("float", 0.0, lo=0.0, hi=1000.0, doc="m, 1-sigma"),
        "vel_noise_ms": _F("float", 0.0, lo=0.0, hi=100.0, doc="m/s, 1-sigma, each axis"),
        "eph_cm": _F("int", 100, lo=0, hi=65535, doc="HIL_GPS.eph (HDOP x 100)"),
        "epv_cm": _F("int", 100, lo=0, hi=65535, doc="HIL_GPS.epv (VDOP x 100)"),
        "satellites": _F("int", 10, lo=0, hi=255),
        "fix_type": _F("int", 3, lo=0, hi=8, doc="GPS_FIX_TYPE (3 = 3D fix)"),
        "fault": _F("str", "none", choices=FAULT_MODES),
    },
    "odometry": {
        "velocity_frame": _F("str", "local_ned", choices=VELOCITY_FRAMES,
                             doc="ODOMETRY twist frame = child_frame_id: LOCAL_NED (1) or BODY_FRD (12)"),
        "fault": _F("str", "none", choices=FAULT_MODES),
    },
    "ground_truth": {
        "rate_hz": _F("float", 200.0, lo=0.01, hi=100000.0, doc="Hz, HIL_STATE_QUATERNION"),
    },
}


@dataclass(frozen=True)
class SensorConfig:
    """Validated sensor configuration (nested dicts as in SENSOR_SCHEMA) plus its source."""

    values: Mapping[str, Any]
    source: str = "defaults"

    def __getitem__(self, key: str) -> Any:
        return self.values[key]

    def as_dict(self) -> dict:
        return {k: (dict(v) if isinstance(v, Mapping) else v) for k, v in self.values.items()}


def sensor_config(data: Mapping[str, Any] | None = None, source: str = "defaults",
                  seed: int | None = None) -> SensorConfig:
    """Check a raw table against SENSOR_SCHEMA (ConfigError names source and field)."""
    values = parse(dict(data or {}), SENSOR_SCHEMA, source)
    if seed is not None:
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ConfigError(source, "seed", f"must be a non-negative integer, got {seed!r}")
        values["seed"] = seed
    return SensorConfig(values, source)


def load_sensor_config(path: str | Path | None = None, seed: int | None = None) -> SensorConfig:
    """Sensor configuration from a TOML file (None = defaults); the file may hold the sensor
    tables at top level or under a [sensors] table."""
    if path is None:
        return sensor_config(None, "defaults", seed)
    data = load_toml(path)
    if "sensors" in data and isinstance(data["sensors"], Mapping) and len(data) == 1:
        data = data["sensors"]
    return sensor_config(data, str(path), seed)


# ---------------------------------------------------------------------------- pure models


def isa_pressure_hpa(alt_m: float) -> float:
    """ISA static pressure [hPa] at altitude alt_m [m AMSL] (troposphere formula)."""
    b = 1.0 - _ISA_K * alt_m
    return ISA_P0_HPA * (b ** _ISA_N if b > 0.0 else 0.0)


def isa_altitude_m(pressure_hpa: float) -> float:
    """ISA altitude [m AMSL] of a static pressure [hPa] (inverse of isa_pressure_hpa)."""
    if not pressure_hpa > 0.0:
        return 1.0 / _ISA_K
    return (1.0 - (pressure_hpa / ISA_P0_HPA) ** _ISA_INV_N) / _ISA_K


def isa_temperature_c(alt_m: float) -> float:
    """ISA temperature [°C] at altitude alt_m [m AMSL]."""
    return ISA_T0_C - ISA_LAPSE * alt_m


def ned_to_geodetic(home: tuple[float, float, float], n: float, e: float, d: float
                    ) -> tuple[float, float, float]:
    """(lat_deg, lon_deg, alt_m AMSL) of the NED point (n, e, d) [m] about home (lat, lon, alt), by
    quav_wire.geodesy's map."""
    lat, lon = MapProjection(home[0], home[1]).reproject(n, e)
    return lat, lon, alt_amsl(home[2], d)


def specific_force_body(x: tuple, rotor_speeds: tuple, resting: bool, f_ext_world: tuple | None,
                        c_t: float, mass: float, g: float) -> tuple[float, float, float]:
    """What an ideal accelerometer at the centre of mass reads [m/s^2], body FRD.

    x: the plant's 13-tuple state; resting: held or on the ground (no acceleration: -g R^T e3);
    otherwise (0, 0, -T/m) + R^T f_ext / m with T = c_t sum(w_i^2). Equals
    Plant.specific_force_body, at a quarter of the cost."""
    w, qx, qy, qz = x[6], x[7], x[8], x[9]
    if resting:
        return (-g * 2.0 * (qx * qz - w * qy), -g * 2.0 * (qy * qz + w * qx),
                -g * (1.0 - 2.0 * (qx * qx + qy * qy)))
    r1, r2, r3, r4 = rotor_speeds
    az = -c_t * (r1 * r1 + r2 * r2 + r3 * r3 + r4 * r4) / mass
    if f_ext_world is None:
        return (0.0, 0.0, az)
    fx, fy, fz = f_ext_world
    fx /= mass
    fy /= mass
    fz /= mass
    bx, by, bz = to_body(w, qx, qy, qz, fx, fy, fz)
    return (bx, by, bz + az)


def _period_us(rate_hz: float) -> int:
    return max(1, int(round(1e6 / rate_hz)))


class _Schedule:
    """Integer-microsecond rate schedule: due at the first t >= next, then next += period."""

    __slots__ = ("period_us", "next_us")

    def __init__(self, rate_hz: float) -> None:
        self.period_us = _period_us(rate_hz)
        self.next_us = 0

    def due(self, t_us: int) -> bool:
        if t_us < self.next_us:
            return False
        n = self.next_us + self.period_us
        if n <= t_us:                       # after a gap: no burst, next one period from now
            n = t_us + self.period_us
        self.next_us = n
        return True


class SensorSuite:
    """The vehicle's sensors (see the module doc). Holds only sensor state (held values, faults,
    random generators, schedules); the truth comes in with every call.

    hil_sensor(t_us, x, sf) -> the 14 HIL_SENSOR values after time_usec, in XML order
        (xacc..zacc, xgyro..zgyro, xmag..zmag, abs_pressure, diff_pressure, pressure_alt,
        temperature, fields_updated); x is the plant's 13-tuple state, sf the specific force.
    gps(t_us, x) -> (fix_type, lat_e7, lon_e7, alt_mm, eph, epv, vel, vn, ve, vd, cog, sats) or None
        (not due, or off).
    ground_truth_due(t_us) -> bool; odometry_on -> bool.
    """

    def __init__(self, config: SensorConfig | None = None) -> None:
        cfg = config if config is not None else sensor_config()
        self.config = cfg
        self.seed = int(cfg["seed"])
        h = cfg["home"]
        self.home = (h["lat_deg"], h["lon_deg"], h["alt_m"])
        imu, mag, baro, gps = cfg["imu"], cfg["mag"], cfg["baro"], cfg["gps"]
        self._rng = {u: random.Random(f"quav-plant/{self.seed}/{u}") for u in SENSOR_UNITS}
        self._faults = {u: "none" for u in SENSOR_UNITS}
        # IMU
        self._an = imu["accel_noise"]
        self._ab = tuple(imu["accel_bias"])
        self._gn = imu["gyro_noise"]
        self._gb = tuple(imu["gyro_bias"])
        self._accel = (0.0, 0.0, 0.0)
        self._gyro = (0.0, 0.0, 0.0)
        # magnetometer
        self._mag_sched = _Schedule(mag["rate_hz"])
        self._mfield = tuple(mag["field_ned"])
        self._mn = mag["noise"]
        self._mb = tuple(mag["bias"])
        self._mag = (0.0, 0.0, 0.0)
        self._mag_have = False
        # barometer
        self._baro_sched = _Schedule(baro["rate_hz"])
        self._bn = baro["noise_hpa"]
        self._bb = baro["bias_hpa"]
        self._bt = baro["temperature_offset_c"]
        self._baro_have = False
        self._baro = (isa_pressure_hpa(self.home[2]), self.home[2], isa_temperature_c(self.home[2]) + self._bt)
        # GPS
        self._gps_sched = _Schedule(gps["rate_hz"])
        self._gps_pn = gps["pos_noise_m"]
        self._gps_an = gps["alt_noise_m"]
        self._gps_vn = gps["vel_noise_ms"]
        self._gps_const = (gps["eph_cm"], gps["epv_cm"], gps["satellites"], gps["fix_type"])
        self._gps_last: tuple | None = None
        self._map = MapProjection(self.home[0], self.home[1])
        # ODOMETRY and HIL_STATE_QUATERNION
        self.odometry_velocity_frame = cfg["odometry"]["velocity_frame"]
        self._gt_sched = _Schedule(cfg["ground_truth"]["rate_hz"])
        # live faults (quav_sitl_plant.faults): unit -> SensorChannel, set by the plant's runner
        self.channels: dict = {}
        self._reported: dict = {}
        # while a channel acts: (t, unit, as without the fault, as sent, new sample?, fix, satellites)
        # per sample of a faulted unit, for the plant's log (None: not noted; the runner sets a list and drains it)
        self.fault_samples: list | None = None
        self._odometry_fault_off = False    # a live sensor_off on "odometry" (set_odometry_off)
        for unit, mode in (("accel", imu["accel_fault"]), ("gyro", imu["gyro_fault"]),
                           ("mag", mag["fault"]), ("baro", baro["fault"]), ("gps", gps["fault"]),
                           ("odometry", cfg["odometry"]["fault"])):
            self.set_fault(unit, mode)

    # ------------------------------------------------------------------ faults

    @property
    def faults(self) -> dict[str, str]:
        return dict(self._faults)

    def set_fault(self, unit: str, mode: str) -> None:
        """Set a sensor's fault mode ("none", "off", "stuck"); unit in SENSOR_UNITS."""
        if unit not in SENSOR_UNITS:
            raise ValueError(f"unknown sensor {unit!r} (known: {', '.join(SENSOR_UNITS)})")
        if mode not in FAULT_MODES:
            raise ValueError(f"unknown fault mode {mode!r} (known: {', '.join(FAULT_MODES)})")
        self._faults[unit] = mode
        f = self._faults
        self._accel_live = f["accel"] == "none"
        self._accel_bits = 0 if f["accel"] == "off" else ACCEL_BITS
        self._gyro_live = f["gyro"] == "none"
        self._gyro_bits = 0 if f["gyro"] == "off" else GYRO_BITS
        self._imu_live = self._accel_live and self._gyro_live
        self.odometry_on = f["odometry"] != "off" and not self._odometry_fault_off

    def set_odometry_off(self, off: bool) -> None:
        """A live (timeline or Zenoh) sensor_off on "odometry": no ODOMETRY while it acts. (The other
        sensor kinds act on the position ODOMETRY reports: hil.py.)"""
        self._odometry_fault_off = off
        self.odometry_on = self._faults["odometry"] != "off" and not off

    # ------------------------------------------------------------------ HIL_SENSOR

    def hil_sensor(self, t_us: int, x: tuple, sf: tuple) -> tuple:
        """The HIL_SENSOR values at t_us (see the class doc)."""
        bits = self._accel_bits | self._gyro_bits
        if self._imu_live:
            an = self._an
            if an:
                g = self._rng["accel"].gauss
                ab = self._ab
                self._accel = (sf[0] + ab[0] + g(0.0, an), sf[1] + ab[1] + g(0.0, an), sf[2] + ab[2] + g(0.0, an))
            else:
                ab = self._ab
                self._accel = (sf[0] + ab[0], sf[1] + ab[1], sf[2] + ab[2])
            gn = self._gn
            gb = self._gb
            if gn:
                g = self._rng["gyro"].gauss
                self._gyro = (x[10] + gb[0] + g(0.0, gn), x[11] + gb[1] + g(0.0, gn), x[12] + gb[2] + g(0.0, gn))
            else:
                self._gyro = (x[10] + gb[0], x[11] + gb[1], x[12] + gb[2])
        else:
            self._imu_slow(x, sf)
        if self._mag_sched.due(t_us):
            mode = self._faults["mag"]
            if mode == "none" or (mode == "stuck" and not self._mag_have):
                self._mag = self._mag_sample(x)
                self._mag_have = True
                bits |= MAG_BITS
            elif mode == "stuck":
                bits |= MAG_BITS
        if self._baro_sched.due(t_us):
            mode = self._faults["baro"]
            if mode == "none" or (mode == "stuck" and not self._baro_have):
                self._baro = self._baro_sample(x[2])
                self._baro_have = True
                bits |= BARO_BITS
            elif mode == "stuck":
                bits |= BARO_BITS
        a = self._accel
        w = self._gyro
        m = self._mag
        p, palt, temp = self._baro
        if self.channels:
            return self._faulted(t_us * 1e-6, a, w, m, p, palt, temp, bits)
        return (a[0], a[1], a[2], w[0], w[1], w[2], m[0], m[1], m[2], p, 0.0, palt, temp, bits)

    def _faulted(self, t: float, a, w, m, p, palt, temp, bits) -> tuple:
        """HIL_SENSOR values through the live faults' channels: a unit that is off this sample has its
        fields_updated bits cleared (its values are the last it reported). Each faulted unit's sample is
        noted in fault_samples, as it would have been and as sent."""
        ch = self.channels
        rep = self._reported
        get = ch.get
        notes = self.fault_samples
        c = get("accel")
        if c is not None and bits & ACCEL_BITS:
            v = c.apply(t, a)
            if v is None:
                bits &= ~ACCEL_BITS
                v = rep.get("accel", a)
            if notes is not None:
                notes.append((t, "accel", a, v, bool(bits & ACCEL_BITS), -1, -1))
            a = v
        c = get("gyro")
        if c is not None and bits & GYRO_BITS:
            v = c.apply(t, w)
            if v is None:
                bits &= ~GYRO_BITS
                v = rep.get("gyro", w)
            if notes is not None:
                notes.append((t, "gyro", w, v, bool(bits & GYRO_BITS), -1, -1))
            w = v
        c = get("mag")
        if c is not None and bits & MAG_BITS:
            v = c.apply(t, m)
            if v is None:
                bits &= ~MAG_BITS
                v = rep.get("mag", m)
            if notes is not None:
                notes.append((t, "mag", m, v, bool(bits & MAG_BITS), -1, -1))
            m = v
        c = get("baro")
        if c is not None and bits & BARO_BITS:
            p0, palt0 = p, palt
            v = c.apply(t, (p,))
            if v is None:
                bits &= ~BARO_BITS
                p, palt = rep.get("baro", (p, palt))
            else:
                p = v[0]
                palt = isa_altitude_m(p) if p == p and p > 0.0 else p
            if notes is not None:
                notes.append((t, "baro", (p0, palt0, temp), (p, palt, temp), bool(bits & BARO_BITS), -1, -1))
        rep["accel"], rep["gyro"], rep["mag"], rep["baro"] = a, w, m, (p, palt)
        return (a[0], a[1], a[2], w[0], w[1], w[2], m[0], m[1], m[2], p, 0.0, palt, temp, bits)

    def _imu_slow(self, x: tuple, sf: tuple) -> None:
        """IMU update when accel or gyro is faulted (stuck / off keep the last values)."""
        if self._accel_live:
            an, ab = self._an, self._ab
            g = self._rng["accel"].gauss
            self._accel = tuple(sf[i] + ab[i] + (g(0.0, an) if an else 0.0) for i in range(3))
        if self._gyro_live:
            gn, gb = self._gn, self._gb
            g = self._rng["gyro"].gauss
            self._gyro = tuple(x[10 + i] + gb[i] + (g(0.0, gn) if gn else 0.0) for i in range(3))

    def _mag_sample(self, x: tuple) -> tuple[float, float, float]:
        mx, my, mz = self._mfield
        bx, by, bz = to_body(x[6], x[7], x[8], x[9], mx, my, mz)
        b = self._mb
        bx += b[0]
        by += b[1]
        bz += b[2]
        n = self._mn
        if n:
            g = self._rng["mag"].gauss
            bx += g(0.0, n)
            by += g(0.0, n)
            bz += g(0.0, n)
        return (bx, by, bz)

    def _baro_sample(self, z: float) -> tuple[float, float, float]:
        alt = self.home[2] - z
        p = isa_pressure_hpa(alt) + self._bb
        if self._bn:
            p += self._rng["baro"].gauss(0.0, self._bn)
        return (p, isa_altitude_m(p), isa_temperature_c(alt) + self._bt)

    # ------------------------------------------------------------------ GPS, truth

    def gps(self, t_us: int, x: tuple) -> tuple | None:
        """HIL_GPS values after time_usec up to satellites_visible, or None (not due / off)."""
        if not self._gps_sched.due(t_us):
            return None
        mode = self._faults["gps"]
        if mode == "off":
            return None
        if mode == "stuck" and self._gps_last is not None:
            return self._gps_last
        n, e, d, vn, ve, vd = x[0], x[1], x[2], x[3], x[4], x[5]
        if self._gps_pn:
            g = self._rng["gps"].gauss
            n += g(0.0, self._gps_pn)
            e += g(0.0, self._gps_pn)
        if self._gps_an:
            d += self._rng["gps"].gauss(0.0, self._gps_an)
        if self._gps_vn:
            g = self._rng["gps"].gauss
            s = self._gps_vn
            vn += g(0.0, s)
            ve += g(0.0, s)
            vd += g(0.0, s)
        eph, epv, sats, fix = self._gps_const
        c = self.channels.get("gps")
        if c is not None:
            t = t_us * 1e-6
            # the whole fix goes through the faults: a stuck or delayed GPS repeats its velocity too
            v = c.apply(t, (n, e, d, vn, ve, vd))
            if v is None:
                if self.fault_samples is not None:
                    self.fault_samples.append((t, "gps", (n, e, d), (_NAN, _NAN, _NAN), False, -1, -1))
                return None
            true_ned = (n, e, d)
            n, e, d, vn, ve, vd = (x if x == x else 0.0 for x in v)     # NaN garbage: lat/lon are integers
            jn, je, jd = c.jump
            n, e, d = n + jn, e + je, d + jd
            if c.degrade is not None:
                fix, sats = min(fix, c.degrade[0]), min(sats, c.degrade[1])
            if c.fix_lost:                  # no fix: the position it still carries is flagged unknown
                fix, sats, eph, epv = 0, 0, _UINT16_MAX, _UINT16_MAX
            if self.fault_samples is not None:
                self.fault_samples.append((t, "gps", true_ned, (n, e, d), True, fix, sats))
        vel = math.hypot(vn, ve)
        vel_cm = _clamp_int(vel * 100.0, 0, 65534)
        if vel_cm == 0:
            cog = 65535                                        # unknown
        else:
            cog = _clamp_int(math.degrees(math.atan2(ve, vn)) % 360.0 * 100.0, 0, 35999)
        out = (fix, *self.geodetic_e7(n, e, d), eph, epv, vel_cm,
               _clamp_int(vn * 100.0, -32767, 32767), _clamp_int(ve * 100.0, -32767, 32767),
               _clamp_int(vd * 100.0, -32767, 32767), cog, sats)
        self._gps_last = out
        return out

    def ground_truth_due(self, t_us: int) -> bool:
        """HIL_STATE_QUATERNION is due at this sample."""
        return self._gt_sched.due(t_us)

    def geodetic_e7(self, n: float, e: float, d: float) -> tuple[int, int, int]:
        """(lat degE7, lon degE7, alt mm AMSL) of a NED point (as given: noise is the caller's)."""
        lat, lon = self._map.reproject_e7(n, e)
        return lat, lon, alt_mm(alt_amsl(self.home[2], d))
