"""The one map between local NED and latitude/longitude, shared by the plant and the vehicle. Pure.

Projection: azimuthal equidistant about a reference point (home: the geodetic position of local NED's
origin) on a sphere of radius EARTH_RADIUS_M = 6 371 000 m, as PX4's ``MapProjection``
(``lib/geo``, CONSTANTS_RADIUS_OF_EARTH). A point at north/east (n, e) lies at great-circle distance
hypot(n, e) from the reference, at bearing atan2(e, n): both are kept exactly on the sphere.

Accuracy:
  * numerical: project -> reproject returns a point to < 1e-6 m out to 10 km (float64; tested to 1 mm);
  * on the sphere, distances between two points away from the reference stretch across the bearing by
    c / sin(c) - 1 ≈ c^2 / 6 (c = distance / R): 4e-7 at 10 km;
  * against the WGS-84 ellipsoid (what a real GPS reports), the sphere's radius differs from the radii of
    curvature: at PX4's default home (47.4° N) north-south +0.015 %, east-west -0.29 % (2.9 m at 1 km);
    anywhere within 0.6 %. The plant and the vehicle use this same map, so they agree with each other to
    float64 rounding whatever the Earth does.

Wire conventions: MAVLink carries latitude/longitude as int32 degrees x 1e7 (1e-7° = 1.1 cm north),
rounded here to the nearest unit (not truncated) and clamped to ±90° / ±180°; altitudes are metres AMSL
(alt = ref_alt - down) or, in millimetres, int32.
"""
from __future__ import annotations

import math

from .ints import INT32, clamp_int

__all__ = ["EARTH_RADIUS_M", "DEG_E7", "MapProjection", "ned_from_global", "global_from_ned",
           "lat_e7", "lon_e7", "alt_mm", "alt_amsl", "down_from_amsl"]

EARTH_RADIUS_M = 6371000.0    # m: PX4's CONSTANTS_RADIUS_OF_EARTH, the sphere of the projection
DEG_E7 = 1e7                  # MAVLink's lat/lon integers: degrees x 1e7
LAT_E7_MAX = 900_000_000
LON_E7_MAX = 1_800_000_000


class MapProjection:
    """Azimuthal equidistant projection about (lat0, lon0) [deg] on the EARTH_RADIUS_M sphere.

    ValueError for a reference that is not finite or is outside ±90° / ±180°.
    """

    __slots__ = ("lat0", "lon0", "_lat0_rad", "_lon0_rad", "_sin0", "_cos0")

    def __init__(self, lat0: float, lon0: float):
        lat0, lon0 = float(lat0), float(lon0)
        if not (abs(lat0) <= 90.0 and abs(lon0) <= 180.0):        # NaN fails both
            raise ValueError(f"home lat/lon out of range: ({lat0!r}, {lon0!r})")
        self.lat0, self.lon0 = lat0, lon0
        self._lat0_rad, self._lon0_rad = math.radians(lat0), math.radians(lon0)
        self._sin0, self._cos0 = math.sin(self._lat0_rad), math.cos(self._lat0_rad)

    @classmethod
    def about(cls, ref) -> "MapProjection":
        """The projection about `ref` = (lat, lon) or (lat, lon, alt) [deg, deg, m]."""
        if ref is None:
            raise ValueError("a global position needs the home position as reference (home=(lat, lon) degrees)")
        if len(ref) not in (2, 3):
            raise ValueError(f"home must be (lat, lon) or (lat, lon, alt), got {ref!r}")
        return cls(ref[0], ref[1])

    def project(self, lat: float, lon: float) -> tuple[float, float]:
        """(north, east) [m] of lat/lon [deg]."""
        la, dlon = math.radians(lat), math.radians(lon) - self._lon0_rad
        sin_l, cos_l, cos_dl = math.sin(la), math.cos(la), math.cos(dlon)
        arg = min(1.0, max(-1.0, self._sin0 * sin_l + self._cos0 * cos_l * cos_dl))
        c = math.acos(arg)                       # angular distance from the reference
        k = 1.0 if c < 1e-12 else c / math.sin(c)
        return (k * (self._cos0 * sin_l - self._sin0 * cos_l * cos_dl) * EARTH_RADIUS_M,
                k * cos_l * math.sin(dlon) * EARTH_RADIUS_M)

    def reproject(self, north: float, east: float) -> tuple[float, float]:
        """(lat, lon) [deg] of a NED point [m]; longitude in [-180, 180]."""
        x, y = north / EARTH_RADIUS_M, east / EARTH_RADIUS_M
        c = math.hypot(x, y)
        if c == 0.0:
            return self.lat0, self.lon0
        sin_c, cos_c = math.sin(c), math.cos(c)
        lat = math.asin(min(1.0, max(-1.0, cos_c * self._sin0 + x * sin_c * self._cos0 / c)))
        dlon = math.atan2(y * sin_c, c * self._cos0 * cos_c - x * self._sin0 * sin_c)
        return math.degrees(lat), math.remainder(self.lon0 + math.degrees(dlon), 360.0)

    def reproject_e7(self, north: float, east: float) -> tuple[int, int]:
        """(lat, lon) [degE7] of a NED point [m], as MAVLink carries them."""
        lat, lon = self.reproject(north, east)
        return lat_e7(lat), lon_e7(lon)


def ned_from_global(lat: float, lon: float, ref) -> tuple[float, float]:
    """(north, east) [m] of lat/lon [deg] about ref (lat, lon[, alt]); see MapProjection."""
    return MapProjection.about(ref).project(lat, lon)


def global_from_ned(north: float, east: float, ref) -> tuple[float, float]:
    """(lat, lon) [deg] of a NED point [m] about ref (lat, lon[, alt]): the inverse of ned_from_global."""
    return MapProjection.about(ref).reproject(north, east)


def lat_e7(lat: float) -> int:
    """Latitude [deg] -> degE7, rounded, within ±90° (NaN -> 0)."""
    return clamp_int(lat * DEG_E7, -LAT_E7_MAX, LAT_E7_MAX)


def lon_e7(lon: float) -> int:
    """Longitude [deg] -> degE7, rounded, within ±180° (NaN -> 0)."""
    return clamp_int(lon * DEG_E7, -LON_E7_MAX, LON_E7_MAX)


def alt_mm(alt_m: float) -> int:
    """An altitude [m] as MAVLink's int32 millimetres, rounded."""
    return clamp_int(alt_m * 1000.0, *INT32)


def alt_amsl(ref_alt: float, down: float) -> float:
    """Altitude AMSL [m] of NED down `down` [m], local NED's origin at ref_alt [m AMSL]."""
    return ref_alt - down


def down_from_amsl(ref_alt: float, alt: float) -> float:
    """NED down [m] of altitude `alt` [m AMSL]: the inverse of alt_amsl."""
    return ref_alt - alt
