"""FENCE plans (MAVLink's fence items) -> guidance.geofence.Geofence, and their check at upload.

  NAV_FENCE_POLYGON_VERTEX_INCLUSION 5001 / _EXCLUSION 5002   param1 = the polygon's vertex count (>= 3):
                                                              that many consecutive items, one per vertex
  NAV_FENCE_CIRCLE_INCLUSION 5003 / _EXCLUSION 5004           param1 = radius [m] > 0, x/y the centre
  NAV_FENCE_RETURN_POINT 5000                                 accepted, not used (a breach's RTL goes home)

x/y are latitude/longitude (degE7) in the global frames, as QGroundControl and MAVSDK send them, mapped to
local NED as mission items are (quav_wire.geodesy.ned_from_global about `home`), or north/east metres
(x 1e4) in MAV_FRAME_LOCAL_NED. Altitudes are not part of a zone (the height limit is GF_MAX_VER_DIST).
"""
from __future__ import annotations

import math
from typing import Sequence

from quav_wire.geodesy import ned_from_global

from ..guidance.geofence import Geofence, Zone
from . import mission_items as mi
from .mission_encoding import MissionItemError

POLYGONS = {mi.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION: True, mi.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION: False}
CIRCLES = {mi.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION: True, mi.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION: False}
MAV_FRAME_LOCAL_NED = 1


def _where(item: mi.MissionItem, i: int) -> str:
    return f"fence item {i} (seq {item.seq}, command {item.command})"


def _north_east(item: mi.MissionItem, i: int, home) -> tuple[float, float]:
    if item.frame in mi.GLOBAL_FRAMES:
        lat, lon = item.x * 1e-7, item.y * 1e-7
        if not (abs(lat) <= 90.0 and abs(lon) <= 180.0):
            raise MissionItemError(mi.MAV_MISSION_INVALID_PARAM5_X, f"{_where(item, i)}: lat/lon "
                                                                   f"{lat:g}, {lon:g} out of range")
        return ned_from_global(lat, lon, home)
    if item.frame == MAV_FRAME_LOCAL_NED:
        x, y, _ = item.position()
        return x, y
    raise MissionItemError(mi.MAV_MISSION_UNSUPPORTED_FRAME,
                           f"{_where(item, i)}: frame {item.frame} (global frames or LOCAL_NED only)")


def fence_from_items(items: Sequence[mi.MissionItem], home) -> Geofence:
    """The Geofence of a FENCE plan; MissionItemError (with `.result`) naming the item otherwise.
    home: (lat, lon) [deg] of the local NED origin, as for missions."""
    zones: list[Zone] = []
    i = 0
    while i < len(items):
        it = items[i]
        if it.command in POLYGONS:
            n = it.param1
            if not (math.isfinite(n) and n == int(n) and n >= 3):
                raise MissionItemError(mi.MAV_MISSION_INVALID_PARAM1,
                                       f"{_where(it, i)}: param1 (vertex count) must be a whole number >= 3, got {n!r}")
            n = int(n)
            group = items[i:i + n]
            if len(group) < n or any(g.command != it.command or g.param1 != it.param1 for g in group):
                raise MissionItemError(mi.MAV_MISSION_INVALID_SEQUENCE,
                                       f"{_where(it, i)}: a polygon of {n} vertices needs {n} consecutive "
                                       f"vertex items of the same kind")
            zones.append(Zone(POLYGONS[it.command], tuple(_north_east(g, i + k, home) for k, g in enumerate(group))))
            i += n
        elif it.command in CIRCLES:
            r = it.param1
            if not (math.isfinite(r) and r > 0.0):
                raise MissionItemError(mi.MAV_MISSION_INVALID_PARAM1,
                                       f"{_where(it, i)}: param1 (radius) must be > 0 m, got {r!r}")
            zones.append(Zone(CIRCLES[it.command], center=_north_east(it, i, home), radius=float(r)))
            i += 1
        elif it.command == mi.MAV_CMD_NAV_FENCE_RETURN_POINT:
            _north_east(it, i, home)
            i += 1
        else:
            raise MissionItemError(mi.MAV_MISSION_UNSUPPORTED, f"{_where(it, i)}: not a fence item")
    return Geofence(tuple(zones))


def check_fence(items: Sequence[mi.MissionItem], home) -> tuple[int, str] | None:
    """None if the FENCE plan is usable, else (MAV_MISSION_RESULT, reason)."""
    try:
        fence_from_items(items, home)
    except MissionItemError as exc:
        return exc.result, str(exc)
    return None
