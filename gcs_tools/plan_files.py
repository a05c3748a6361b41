"""QGroundControl `.plan` files (JSON, fileType "Plan", mission version 2) for our wire items.

Each item is a "SimpleItem" with its MAVLink `command`, `frame`, `autoContinue`, `doJumpId` (seq + 1)
and seven `params`: param1-4, then x, y and z as MISSION_ITEM_INT defines them - degrees for global
frames (wire / 1e7), metres for local ones (wire / 1e4), and the raw integers for MAV_FRAME_MISSION (our
helix's axis code and micro-radians). NaN travels as null, as QGC writes it. `plannedHomePosition` is
the vehicle's home. The geoFence section (QGC's polygons and circles, lat/lon, inclusion or exclusion)
is read and written by `plan_to_fence_items` / `fence_items_to_plan` (`quav-gcs fence`); rally points
are written empty.

Reading refuses what the vehicle could not fly, naming the file, the item and the field: a
ComplexItem (survey, corridor: QGC expands them itself only when it uploads), missing or mistyped
keys, a params list that is not seven numbers-or-null, a fractional x/y where the wire needs an
integer, and any item `check_item` refuses.
"""
from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import Any

from quav_autopilot.api import MissionItem, check_item, position_scale
from quav_autopilot.api import mission_items as mi

from .mission_errors import MissionFileError, item_error

__all__ = ["items_to_plan", "plan_to_items", "plan_to_fence_items", "fence_items_to_plan", "DEFAULT_HOME"]

DEFAULT_HOME = (47.397742, 8.545594, 488.0)      # the autopilot's default home (autopilot.toml)
MAV_AUTOPILOT_PX4, MAV_TYPE_QUADROTOR = 12, 2


def _error(source: str, field: str, text: str, item: int | None = None) -> MissionFileError:
    return MissionFileError(source, field, text, item=item)


def _json_num(v: float) -> float | None:
    return None if math.isnan(v) else float(v)


def items_to_plan(items: Sequence[MissionItem], home_lla: Sequence[float] = DEFAULT_HOME,
                  source: str = "", cruise_speed: float = 1.0) -> str:
    out = []
    for i, it in enumerate(items):
        problem = check_item(it)
        if problem is not None:
            raise item_error(source, i, problem)
        scale = position_scale(it.frame)
        x = it.x / scale if scale != 1.0 else int(it.x)
        y = it.y / scale if scale != 1.0 else int(it.y)
        out.append({"type": "SimpleItem", "command": int(it.command), "frame": int(it.frame),
                    "autoContinue": bool(it.autocontinue), "doJumpId": i + 1,
                    "params": [_json_num(p) for p in it.params] + [x, y, _json_num(it.z)]})
    plan = {
        "fileType": "Plan", "version": 1, "groundStation": "QUAV SITL gcs_tools",
        "mission": {"version": 2, "firmwareType": MAV_AUTOPILOT_PX4, "vehicleType": MAV_TYPE_QUADROTOR,
                    "cruiseSpeed": cruise_speed, "hoverSpeed": cruise_speed, "globalPlanAltitudeMode": 1,
                    "plannedHomePosition": [float(v) for v in home_lla], "items": out},
        "geoFence": {"version": 2, "circles": [], "polygons": []},
        "rallyPoints": {"version": 2, "points": []},
    }
    return json.dumps(plan, indent=2, allow_nan=False) + "\n"


def _number(v: Any, source: str, field: str, item: int) -> float:
    if v is None:
        return math.nan
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise _error(source, field, f"must be a finite number or null, got {v!r}", item)
    return float(v)


def _wire_xy(v: float, frame: int, source: str, field: str, item: int) -> int:
    scale = position_scale(frame)
    if math.isnan(v):
        raise _error(source, field, "a position cannot be null", item)
    scaled = v * scale
    wire = round(scaled)
    if scale == 1.0 and wire != scaled:
        raise _error(source, field, f"must be an integer for frame {frame} (MAV_FRAME_MISSION), got {v!r}", item)
    if not mi.INT32_MIN <= wire <= mi.INT32_MAX:
        raise _error(source, field, f"{v!r} is out of the int32 range of the wire", item)
    return wire


def _read_plan(text: str, source: str) -> dict:
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise _error(source, f"line {exc.lineno}", f"not JSON: {exc.msg}") from None
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise _error(source, "fileType", 'not a QGroundControl plan (fileType must be "Plan")')
    return doc


def plan_to_items(text: str, source: str = "") -> list[MissionItem]:
    mission = _read_plan(text, source).get("mission")
    if not isinstance(mission, dict) or not isinstance(mission.get("items"), list):
        raise _error(source, "mission.items", "missing or not a list")
    items: list[MissionItem] = []
    for i, raw in enumerate(mission["items"]):
        where = f"mission.items[{i}]"
        if not isinstance(raw, dict):
            raise _error(source, where, "must be an object", i)
        kind = raw.get("type")
        if kind != "SimpleItem":
            raise _error(source, f"{where}.type",
                         f"{kind!r} items are not supported (only SimpleItem; QGC expands "
                         "surveys and corridors only when it uploads)", i)
        for key in ("command", "frame"):
            if isinstance(raw.get(key), bool) or not isinstance(raw.get(key), int):
                raise _error(source, f"{where}.{key}", f"must be an integer, got {raw.get(key)!r}", i)
        params = raw.get("params")
        if not isinstance(params, list) or len(params) != 7:
            raise _error(source, f"{where}.params", f"must be a list of 7 numbers or null, got {params!r}", i)
        p = [_number(v, source, f"{where}.params[{k}]", i) for k, v in enumerate(params)]
        frame = raw["frame"]
        auto = raw.get("autoContinue", True)
        if not isinstance(auto, bool):
            raise _error(source, f"{where}.autoContinue", f"must be true or false, got {auto!r}", i)
        item = MissionItem(seq=i, frame=frame, command=raw["command"], autocontinue=int(auto),
                           param1=p[0], param2=p[1], param3=p[2], param4=p[3],
                           x=_wire_xy(p[4], frame, source, f"{where}.params[4]", i),
                           y=_wire_xy(p[5], frame, source, f"{where}.params[5]", i), z=p[6])
        problem = check_item(item)
        if problem is not None:
            raise item_error(source, i, problem)
        items.append(item)
    return items


# ---- the geoFence section ---------------------------------------------------------------------------

def _latlon(v: Any, source: str, field: str) -> tuple[float, float]:
    if not (isinstance(v, list) and len(v) >= 2 and all(isinstance(c, (int, float)) and not isinstance(c, bool)
                                                        and math.isfinite(c) for c in v[:2])):
        raise _error(source, field, f"must be [latitude, longitude] in degrees, got {v!r}")
    lat, lon = float(v[0]), float(v[1])
    if not (abs(lat) <= 90.0 and abs(lon) <= 180.0):
        raise _error(source, field, f"latitude/longitude out of range: {lat}, {lon}")
    return lat, lon


def _inclusion(z: dict, source: str, field: str) -> bool:
    inc = z.get("inclusion", True)
    if not isinstance(inc, bool):
        raise _error(source, f"{field}.inclusion", f"must be true or false, got {inc!r}")
    return inc


def plan_to_fence_items(text: str, source: str = "") -> list[MissionItem]:
    """The FENCE plan of a .plan file's geoFence section (QGC's polygons and circles), in lat/lon
    (MAV_FRAME_GLOBAL_INT), numbered 0..n-1. An absent or empty section is an empty fence."""
    fence = _read_plan(text, source).get("geoFence", {})
    if not isinstance(fence, dict):
        raise _error(source, "geoFence", "must be an object")
    out: list[tuple[int, float, float, float]] = []      # (command, param1, lat, lon)
    polygons, circles = fence.get("polygons", []), fence.get("circles", [])
    if not isinstance(polygons, list) or not isinstance(circles, list):
        raise _error(source, "geoFence", "polygons and circles must be lists")
    for i, z in enumerate(polygons):
        where = f"geoFence.polygons[{i}]"
        if not isinstance(z, dict) or not isinstance(z.get("polygon"), list) or len(z["polygon"]) < 3:
            raise _error(source, f"{where}.polygon", "must be a list of at least 3 [lat, lon] vertices")
        cmd = (mi.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION if _inclusion(z, source, where)
               else mi.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION)
        n = len(z["polygon"])
        out += [(cmd, float(n), *_latlon(v, source, f"{where}.polygon[{k}]")) for k, v in enumerate(z["polygon"])]
    for i, z in enumerate(circles):
        where = f"geoFence.circles[{i}]"
        c = z.get("circle") if isinstance(z, dict) else None
        if not isinstance(c, dict):
            raise _error(source, f"{where}.circle", "must be an object with center and radius")
        r = c.get("radius")
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not (math.isfinite(r) and r > 0):
            raise _error(source, f"{where}.circle.radius", f"must be a number of metres > 0, got {r!r}")
        cmd = mi.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION if _inclusion(z, source, where) else mi.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
        out.append((cmd, float(r), *_latlon(c.get("center"), source, f"{where}.circle.center")))
    return [MissionItem(seq, mi.MAV_FRAME_GLOBAL_INT, cmd, param1=p1, x=round(lat * 1e7), y=round(lon * 1e7),
                        mission_type=mi.MAV_MISSION_TYPE_FENCE) for seq, (cmd, p1, lat, lon) in enumerate(out)]


def fence_items_to_plan(items: Sequence[MissionItem], home_lla: Sequence[float] = DEFAULT_HOME) -> str:
    """A .plan file holding a FENCE plan (global-frame polygons and circles) in its geoFence section, with
    an empty mission. Local-frame fence items are not written (QGC keeps fences in lat/lon)."""
    polygons, circles = [], []
    i = 0
    while i < len(items):
        it = items[i]
        inclusion = it.command in (mi.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, mi.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION)
        if it.frame not in mi.GLOBAL_FRAMES:
            raise _error("<fence>", f"item {i}", f"frame {it.frame}: only global-frame fences go into a .plan")
        if it.command in (mi.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, mi.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION):
            n = max(1, int(it.param1))
            group = items[i:i + n]
            polygons.append({"inclusion": inclusion, "version": 1,
                             "polygon": [[g.x * 1e-7, g.y * 1e-7] for g in group]})
            i += len(group)
            continue
        if it.command in (mi.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, mi.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION):
            circles.append({"inclusion": inclusion, "version": 1,
                            "circle": {"center": [it.x * 1e-7, it.y * 1e-7], "radius": float(it.param1)}})
        i += 1
    plan = json.loads(items_to_plan([], home_lla))
    plan["geoFence"] = {"version": 2, "circles": circles, "polygons": polygons}
    return json.dumps(plan, indent=2, allow_nan=False) + "\n"
