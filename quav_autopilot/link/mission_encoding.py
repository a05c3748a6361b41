"""How a mission travels over MAVLink: wire :class:`MissionItem` s <-> guidance items.

Sequence convention (PX4 style; we identify as a PX4-style autopilot): seq 0 is the first item to
fly. There is no home item. :func:`mission_from_items` makes exactly one guidance item per wire
item, so ``mission.items[i]`` (and ``Reference.segment == i``) is wire seq i.

Encoding (x, y are the int32 fields of MISSION_ITEM_INT; "NaN = keep" means the yaw is left where
the previous item put it). The same table is in the dialect ``quav_autopilot/data/quav.xml``
(enum QUAV_MISSION_CMD; it reuses common.xml's ids and never redefines them).

=========================  ===============  ===================================================
command                    frame            fields
=========================  ===============  ===================================================
paper helix                MISSION (2)      param1 duration [s] (> 0), param2 hold [s] (>= 0),
MAV_CMD_USER_1 (31010)                      param3 final yaw [rad, unwrapped] (NaN = keep),
                                            param4 radius [m] (>= 0), x axis code (1 = x,
                                            2 = y, 3 = z), y swept angle alpha [urad] (signed
                                            int32: 6 pi = 18849556), z advance along the axis
                                            [m] (NED: advance -1.5 about z is a 1.5 m climb)
paper line                 LOCAL_NED (1)    param1 duration [s] (> 0), param2 hold [s] (>= 0),
MAV_CMD_USER_2 (31011)                      param3 final yaw [rad, unwrapped] (NaN = keep),
                                            param4 0 = absolute target / 1 = relative (delta
                                            from the segment start), x north [0.1 mm = m x 1e4],
                                            y east [0.1 mm], z down [m]
hold                       MISSION (2) or   param1 time [s] (> 0): dead time where the vehicle
MAV_CMD_NAV_LOITER_TIME    any local frame  is; param2-4, x, y, z ignored
(19)
waypoint                   LOCAL_NED (1),   a line from the previous point to the target: NED
MAV_CMD_NAV_WAYPOINT (16)  GLOBAL_REL_ALT   x/y m x 1e4, z down [m]; or lat/lon degE7 projected
                           (3), GLOBAL_REL_ about ``home`` (quav_wire.geodesy: PX4's azimuthal
                           ALT_INT (6)      equidistant map), z altitude above home [m, up].
                                            duration T = max(1 s, 2.1875 d / cruise_speed) (the
                                            time law's peak speed is 2.1875 d / T); param1 hold
                                            [s]; param2/3 (radii) ignored; param4 yaw [deg]
                                            (NaN = keep), a heading: turns the shortest way
takeoff                    LOCAL_NED (1)    vertical line from where the vehicle is up to the
MAV_CMD_NAV_TAKEOFF (22)   or 3 / 6         altitude z above home (LOCAL_NED: z is NED down,
                                            -2 = 2 m up; global: z = +2 = 2 m up; must be above
                                            home); T = max(1 s, 2.1875 |dz| / climb_speed);
                                            param4 yaw [deg] heading (NaN = keep); x, y,
                                            param1-3 ignored. Tagged ``kind="takeoff"``.
land                       LOCAL_NED (1),   vertical line down to the ground (NED z = 0);
MAV_CMD_NAV_LAND (21)      MISSION (2),     T = max(1 s, 2.1875 |dz| / descent_speed); param4
                           3 / 6            yaw [deg] heading (NaN = keep); x, y, z, param1-3
                                            ignored. Tagged ``kind="land"``: the executor then
                                            detects touchdown and disarms.
=========================  ===============  ===================================================

Ignored fields may hold anything but infinity. ``current`` and ``autocontinue`` must be 0 or 1.
Bounds: every duration, hold and hold time is at most MAX_DURATION (1 day), and so is the motion a
waypoint, takeoff or land line takes (checked when the mission is built at its start, with the real
home); |z| is at most MAX_COORD_M (1e5 m); a plan holds at most MAX_MISSION_ITEMS (500) items.
Anything else is refused by :func:`validate_item` (the MissionServer ``validate`` callback):
unknown command -> MAV_MISSION_UNSUPPORTED, frame not in the table -> MAV_MISSION_UNSUPPORTED_FRAME,
a bad value -> MAV_MISSION_INVALID_PARAM1..4 / INVALID_PARAM5_X / 6_Y / 7 (z).

Going the other way, :func:`items_from_mission` encodes "line" and "waypoint" lines and helices
with the two paper commands (exact timing), "takeoff" / "land" lines as NAV_TAKEOFF / NAV_LAND
(vertical only; their duration is not on the wire and comes back from the climb / descent speed;
a takeoff hold becomes a following NAV_LOITER_TIME) and holds as NAV_LOITER_TIME. A helix whose
axis is not one of x, y, z (up to sign) with its default centre direction cannot be encoded in
one item and is refused, naming the item.

Precision: positions are quantised to 0.1 mm and helix angles to 1 urad on the wire; params and z
are float32 on a real link (the paper mission survives both to better than 1e-6 in p, v, a, yaw).
A legacy MISSION_ITEM carries x/y as float32 too: exact below 2**24 (16.7 rad of helix angle,
1677 m of line coordinate), coarser above.
Pure Python; no pymavlink import.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from quav_autopilot.guidance.mission import (MAX_DURATION, MIN_DURATION, HelixItem, HoldItem, Item,
                                             LineItem, Mission)
from quav_autopilot.guidance.primitives import AXES, Helix, Vec3, unit_vector
from quav_autopilot.guidance.time_law import S_DOT_PEAK

from quav_wire.geodesy import DEG_E7, ned_from_global

from . import mission_items as mi
from .mission_items import MissionItem, MissionItemError
from .mission_validation import ItemValidator

MAV_CMD_QUAV_HELIX = mi.MAV_CMD_USER_1      # 31010
MAV_CMD_QUAV_LINE = mi.MAV_CMD_USER_1 + 1   # 31011 (MAV_CMD_USER_2)

#: Helix axis codes carried in x.
AXIS_CODES: dict[int, str] = {1: "x", 2: "y", 3: "z"}
AXIS_NUMBERS: dict[str, int] = {v: k for k, v in AXIS_CODES.items()}

LINE_ABSOLUTE, LINE_RELATIVE = 0.0, 1.0
POSITION_SCALE = 1e4   # local x/y: metres x 1e4 (0.1 mm)
ANGLE_SCALE = 1e6      # helix y: micro-radians

#: Largest |z| [m] of an item (down, altitude, helix advance): as the state sources' plausibility limit.
MAX_COORD_M = 1e5

#: Most items in one plan (MISSION, FENCE or RALLY): the MissionServer's capacity, and check_plan's.
MAX_MISSION_ITEMS = 500

#: Shortest motion of a waypoint, takeoff or land line [s].
MIN_COMMAND_DURATION = 1.0
DEFAULT_CRUISE_SPEED = 1.0   # m/s
DEFAULT_CLIMB_SPEED = 0.5    # m/s
DEFAULT_DESCENT_SPEED = 0.5  # m/s

COMMAND_NAMES: dict[int, str] = {
    MAV_CMD_QUAV_HELIX: "MAV_CMD_USER_1 (helix)",
    MAV_CMD_QUAV_LINE: "MAV_CMD_USER_2 (line)",
    mi.MAV_CMD_NAV_LOITER_TIME: "MAV_CMD_NAV_LOITER_TIME (hold)",
    mi.MAV_CMD_NAV_WAYPOINT: "MAV_CMD_NAV_WAYPOINT",
    mi.MAV_CMD_NAV_TAKEOFF: "MAV_CMD_NAV_TAKEOFF",
    mi.MAV_CMD_NAV_LAND: "MAV_CMD_NAV_LAND",
}
SUPPORTED_COMMANDS = frozenset(COMMAND_NAMES)

_GLOBAL_REL = frozenset({mi.MAV_FRAME_GLOBAL_RELATIVE_ALT, mi.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})
FRAMES: dict[int, frozenset[int]] = {
    MAV_CMD_QUAV_HELIX: frozenset({mi.MAV_FRAME_MISSION}),
    MAV_CMD_QUAV_LINE: frozenset({mi.MAV_FRAME_LOCAL_NED}),
    mi.MAV_CMD_NAV_LOITER_TIME: frozenset({mi.MAV_FRAME_MISSION}) | mi.LOCAL_FRAMES,
    mi.MAV_CMD_NAV_WAYPOINT: frozenset({mi.MAV_FRAME_LOCAL_NED}) | _GLOBAL_REL,
    mi.MAV_CMD_NAV_TAKEOFF: frozenset({mi.MAV_FRAME_LOCAL_NED}) | _GLOBAL_REL,
    mi.MAV_CMD_NAV_LAND: frozenset({mi.MAV_FRAME_LOCAL_NED, mi.MAV_FRAME_MISSION}) | _GLOBAL_REL,
}

#: MAV_MISSION_RESULT for a bad value of each wire field.
FIELD_RESULTS: dict[str, int] = {
    "param1": mi.MAV_MISSION_INVALID_PARAM1, "param2": mi.MAV_MISSION_INVALID_PARAM2,
    "param3": mi.MAV_MISSION_INVALID_PARAM3, "param4": mi.MAV_MISSION_INVALID_PARAM4,
    "x": mi.MAV_MISSION_INVALID_PARAM5_X, "y": mi.MAV_MISSION_INVALID_PARAM6_Y,
    "z": mi.MAV_MISSION_INVALID_PARAM7,
}

# Meaning of each used wire field, per command (for messages and the file formats).
FIELD_LABELS: dict[int, dict[str, str]] = {
    MAV_CMD_QUAV_HELIX: {"param1": "duration", "param2": "hold", "param3": "yaw",
                         "param4": "radius", "x": "axis", "y": "angle", "z": "advance"},
    MAV_CMD_QUAV_LINE: {"param1": "duration", "param2": "hold", "param3": "yaw",
                        "param4": "relative", "x": "north", "y": "east", "z": "down"},
    mi.MAV_CMD_NAV_LOITER_TIME: {"param1": "time"},
    mi.MAV_CMD_NAV_WAYPOINT: {"param1": "hold", "param2": "acceptance_radius",
                              "param3": "pass_radius", "param4": "yaw_deg", "x": "north/lat",
                              "y": "east/lon", "z": "down/alt"},
    mi.MAV_CMD_NAV_TAKEOFF: {"param1": "pitch", "param4": "yaw_deg", "z": "altitude"},
    mi.MAV_CMD_NAV_LAND: {"param1": "abort_alt", "param2": "land_mode", "param4": "yaw_deg"},
}

_FIELDS = ("param1", "param2", "param3", "param4", "x", "y", "z")
_fallback_validator = ItemValidator()


@dataclass(frozen=True)
class ItemProblem:
    """Why an item is refused: the MAV_MISSION_RESULT, the wire field ("param1", "x", "frame",
    "command", ...) and a sentence."""

    result: int
    field: str
    text: str

    def __str__(self) -> str:
        return f"{self.field}: {self.text}"


def command_name(command: int) -> str:
    return COMMAND_NAMES.get(command, f"command {command}")


def _label(command: int, fld: str) -> str:
    label = FIELD_LABELS.get(command, {}).get(fld)
    return f"{fld} ({label})" if label else fld


# ---- per-item checks --------------------------------------------------------------------------

def _bad(item: MissionItem, fld: str, text: str) -> ItemProblem:
    return ItemProblem(FIELD_RESULTS[fld], _label(item.command, fld), text)


def _need_time(item, fld, minimum, what):
    v = getattr(item, fld)
    if not (minimum <= v <= MAX_DURATION):          # NaN fails too
        return _bad(item, fld, f"{what} must be >= {minimum:g} s and <= {MAX_DURATION:g} s, got {v!r}")
    return None


def _need_yaw(item, fld, unit):
    v = getattr(item, fld)
    if math.isinf(v):
        return _bad(item, fld, f"yaw [{unit}] must be finite or NaN (keep), got {v!r}")
    return None


def _need_finite(item, fld, what):
    v = getattr(item, fld)
    if not math.isfinite(v):
        return _bad(item, fld, f"{what} must be finite, got {v!r}")
    return None


def _need_coord(item, fld, what):
    v = getattr(item, fld)
    if not abs(v) <= MAX_COORD_M:                   # NaN fails too
        return _bad(item, fld, f"{what} must be finite and within +-{MAX_COORD_M:g} m, got {v!r}")
    return None


def _ignored(item, flds):
    for fld in flds:
        v = getattr(item, fld)
        if isinstance(v, float) and math.isinf(v):
            return _bad(item, fld, f"unused, but infinity is not allowed (got {v!r})")
    return None


def _need_int32(item, fld):
    v = getattr(item, fld)
    if not (isinstance(v, int) and mi.INT32_MIN <= v <= mi.INT32_MAX):
        return _bad(item, fld, f"must be an int32, got {v!r}")
    return None


def _check_helix(item):
    return (_need_time(item, "param1", MIN_DURATION, "duration")
            or _need_time(item, "param2", 0.0, "hold")
            or _need_yaw(item, "param3", "rad")
            or (None if math.isfinite(item.param4) and item.param4 >= 0.0 else
                _bad(item, "param4", f"radius must be >= 0 m and finite, got {item.param4!r}"))
            or (None if item.x in AXIS_CODES else
                _bad(item, "x", f"axis code must be 1 (x), 2 (y) or 3 (z), got {item.x!r}"))
            or _need_int32(item, "y")
            or _need_coord(item, "z", "advance [m]"))


def _check_line(item):
    return (_need_time(item, "param1", MIN_DURATION, "duration")
            or _need_time(item, "param2", 0.0, "hold")
            or _need_yaw(item, "param3", "rad")
            or (None if item.param4 in (LINE_ABSOLUTE, LINE_RELATIVE) else
                _bad(item, "param4", f"must be 0 (absolute) or 1 (relative), got {item.param4!r}"))
            or _need_int32(item, "x") or _need_int32(item, "y")
            or _need_coord(item, "z", "down [m]"))


def _check_hold(item):
    return (_need_time(item, "param1", MIN_DURATION, "hold time")
            or _ignored(item, ("param2", "param3", "param4", "z")))


def _check_latlon(item):
    if item.frame in _GLOBAL_REL:
        if not (isinstance(item.x, int) and abs(item.x) <= 90 * DEG_E7):
            return _bad(item, "x", f"latitude must be within +-90 deg (degE7), got {item.x!r}")
        if not (isinstance(item.y, int) and abs(item.y) <= 180 * DEG_E7):
            return _bad(item, "y", f"longitude must be within +-180 deg (degE7), got {item.y!r}")
        return None
    return _need_int32(item, "x") or _need_int32(item, "y")


def _check_waypoint(item):
    return (_need_time(item, "param1", 0.0, "hold")
            or _ignored(item, ("param2", "param3"))
            or _need_yaw(item, "param4", "deg")
            or _check_latlon(item)
            or _need_coord(item, "z", "altitude / down [m]"))


def _check_takeoff(item):
    problem = (_ignored(item, ("param1", "param2", "param3"))
               or _need_yaw(item, "param4", "deg")
               or _need_coord(item, "z", "altitude [m]"))
    if problem:
        return problem
    local = item.frame == mi.MAV_FRAME_LOCAL_NED
    if not (-item.z if local else item.z) > 0.0:
        return _bad(item, "z", f"takeoff altitude must be above home, got z = {item.z!r} "
                               f"({'NED down: 2 m up is -2' if local else 'm up: 2 m up is 2'})")
    return None


def _check_land(item):
    return (_ignored(item, ("param1", "param2", "param3", "z"))
            or _need_yaw(item, "param4", "deg"))


_CHECKS = {
    MAV_CMD_QUAV_HELIX: _check_helix,
    MAV_CMD_QUAV_LINE: _check_line,
    mi.MAV_CMD_NAV_LOITER_TIME: _check_hold,
    mi.MAV_CMD_NAV_WAYPOINT: _check_waypoint,
    mi.MAV_CMD_NAV_TAKEOFF: _check_takeoff,
    mi.MAV_CMD_NAV_LAND: _check_land,
}


def check_item(item: MissionItem) -> ItemProblem | None:
    """None if the item is one we can fly, else the problem (result, wire field, reason).

    Items of FENCE and RALLY plans go to the default :class:`ItemValidator`.
    """
    if item.mission_type != mi.MAV_MISSION_TYPE_MISSION:
        res = _fallback_validator(item)
        return None if res == mi.MAV_MISSION_ACCEPTED else ItemProblem(
            res, "item", "refused by the default fence/rally validator")
    check = _CHECKS.get(item.command)
    if check is None:
        supported = ", ".join(f"{c}" for c in sorted(SUPPORTED_COMMANDS))
        return ItemProblem(mi.MAV_MISSION_UNSUPPORTED, "command",
                           f"command {item.command} is not supported (supported: {supported})")
    if item.frame not in FRAMES[item.command]:
        frames = ", ".join(str(f) for f in sorted(FRAMES[item.command]))
        return ItemProblem(mi.MAV_MISSION_UNSUPPORTED_FRAME, "frame",
                           f"{command_name(item.command)} needs frame {frames}, got {item.frame}")
    problem = check(item)
    if problem:
        return problem
    if item.current not in (0, 1) or item.autocontinue not in (0, 1):
        return ItemProblem(mi.MAV_MISSION_INVALID, "current/autocontinue",
                           f"must be 0 or 1, got {item.current!r} / {item.autocontinue!r}")
    return None


def validate_item(item: MissionItem) -> int:
    """MAV_MISSION_RESULT for one uploaded item (the MissionServer ``validate`` callback)."""
    problem = check_item(item)
    return mi.MAV_MISSION_ACCEPTED if problem is None else problem.result


def describe(item: MissionItem, index: int | None = None) -> str:
    where = f"item {index}" if index is not None else "item"
    return f"{where} (seq {item.seq}, {command_name(item.command)})"


def check_plan(items: Sequence[MissionItem]) -> tuple[int, str] | None:
    """Whole-plan check: None if the plan is fine, else (MAV_MISSION_RESULT, reason).

    Every item passes :func:`check_item`; seq runs 0..n-1; nothing follows a NAV_LAND (the
    vehicle disarms on touchdown); the plan converts to a mission (a dummy home stands in for
    the real one). Continuity is by construction (each item starts where the last one ended);
    an empty plan is fine.
    """
    if len(items) > MAX_MISSION_ITEMS:
        return mi.MAV_MISSION_NO_SPACE, f"{len(items)} items: at most {MAX_MISSION_ITEMS} in one plan"
    for i, item in enumerate(items):
        problem = check_item(item)
        if problem is not None:
            return problem.result, f"{describe(item, i)}: {problem}"
        if item.seq != i:
            return mi.MAV_MISSION_INVALID_SEQUENCE, f"{describe(item, i)}: seq should be {i}"
    if any(it.mission_type != mi.MAV_MISSION_TYPE_MISSION for it in items):
        return None  # a fence / rally plan: nothing more to check here
    lands = [i for i, it in enumerate(items) if it.command == mi.MAV_CMD_NAV_LAND]
    if lands and lands[0] != len(items) - 1:
        i = lands[0] + 1
        return mi.MAV_MISSION_INVALID, (f"{describe(items[i], i)}: comes after the land at "
                                        f"item {lands[0]} and would never fly")
    try:
        mission_from_items(items, (0.0, 0.0, 0.0), 0.0, home=(0.0, 0.0), check_times=False)
    except (MissionItemError, ValueError) as exc:
        return getattr(exc, "result", mi.MAV_MISSION_ERROR), str(exc)
    return None


def validate_plan(items: Sequence[MissionItem]) -> int:
    """MAV_MISSION_RESULT of :func:`check_plan` (ACCEPTED when it finds nothing)."""
    found = check_plan(items)
    return mi.MAV_MISSION_ACCEPTED if found is None else found[0]


def server_validate_plan(mission_type: int, items: Sequence[MissionItem]) -> int:
    """:func:`validate_plan` with the MissionServer ``validate_plan(mission_type, items)`` shape
    (FENCE and RALLY plans are accepted as they are)."""
    if mission_type != mi.MAV_MISSION_TYPE_MISSION:
        return mi.MAV_MISSION_ACCEPTED
    return validate_plan(items)


# ---- wire -> guidance -------------------------------------------------------------------------

def _keep(v: float) -> float | None:
    return None if math.isnan(v) else float(v)


def _heading(prev_yaw: float, deg: float) -> float | None:
    """Yaw [rad, unwrapped] reached by turning the shortest way from prev_yaw to heading deg."""
    if math.isnan(deg):
        return None
    return prev_yaw + math.remainder(math.radians(deg) - prev_yaw, math.tau)


def _motion_time(distance: float, speed: float) -> float:
    return max(MIN_COMMAND_DURATION, S_DOT_PEAK * distance / speed)


def _check_speed(value: float, name: str) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be > 0 m/s and finite, got {value!r}")
    return value


def mission_from_items(items: Sequence[MissionItem], start: Vec3, start_yaw: float = 0.0,
                       home=None, *, cruise_speed: float = DEFAULT_CRUISE_SPEED,
                       climb_speed: float = DEFAULT_CLIMB_SPEED,
                       descent_speed: float = DEFAULT_DESCENT_SPEED, name: str = "",
                       check_times: bool = True) -> Mission:
    """The Mission flown from ``start`` [m NED] and ``start_yaw`` [rad] (where the vehicle is when
    the mission starts) by the wire items, one guidance item per wire item.

    home: (lat, lon[, alt]) [deg] origin of local NED, needed only by global-frame items.
    Speeds [m/s] set the durations of waypoint, takeoff and land lines (see the module table); one
    longer than MAX_DURATION is refused (check_times; check_plan, with a dummy home, leaves it to the start).
    Raises MissionItemError (with ``.result``) naming the item for anything we cannot fly.
    """
    cruise = _check_speed(cruise_speed, "cruise_speed")
    climb = _check_speed(climb_speed, "climb_speed")
    descent = _check_speed(descent_speed, "descent_speed")
    p: Vec3 = tuple(float(c) for c in start)
    yaw = float(start_yaw)
    out: list[Item] = []
    for i, it in enumerate(items):
        if it.mission_type != mi.MAV_MISSION_TYPE_MISSION:
            raise MissionItemError(mi.MAV_MISSION_INVALID, f"{describe(it, i)}: not a MISSION "
                                                           f"item (type {it.mission_type})")
        problem = check_item(it)
        if problem is not None:
            raise MissionItemError(problem.result, f"{describe(it, i)}: {problem}")
        cmd = it.command
        end, new_yaw = p, None
        if cmd == MAV_CMD_QUAV_HELIX:
            g = HelixItem(AXIS_CODES[it.x], float(it.z), float(it.param4), it.y / ANGLE_SCALE,
                          float(it.param1), float(it.param2), _keep(it.param3))
            end = Helix(p, g.axis, g.advance, g.radius, g.angle).end
            new_yaw = g.yaw
        elif cmd == MAV_CMD_QUAV_LINE:
            target = (it.x / POSITION_SCALE, it.y / POSITION_SCALE, float(it.z))
            if it.param4 == LINE_RELATIVE:
                g = LineItem(float(it.param1), delta=target, hold=float(it.param2),
                             yaw=_keep(it.param3))
                end = (p[0] + target[0], p[1] + target[1], p[2] + target[2])
            else:
                g = LineItem(float(it.param1), to=target, hold=float(it.param2),
                             yaw=_keep(it.param3))
                end = target
            new_yaw = g.yaw
        elif cmd == mi.MAV_CMD_NAV_LOITER_TIME:
            g = HoldItem(float(it.param1))
        elif cmd == mi.MAV_CMD_NAV_WAYPOINT:
            if it.frame == mi.MAV_FRAME_LOCAL_NED:
                end = (it.x / POSITION_SCALE, it.y / POSITION_SCALE, float(it.z))
            else:
                try:
                    n, e = ned_from_global(it.x / DEG_E7, it.y / DEG_E7, home)
                except ValueError as exc:
                    raise MissionItemError(mi.MAV_MISSION_ERROR,
                                           f"{describe(it, i)}: {exc}") from None
                end = (n, e, -float(it.z))
            new_yaw = _heading(yaw, it.param4)
            g = LineItem(_motion_time(math.dist(p, end), cruise), to=end, hold=float(it.param1),
                         yaw=new_yaw, kind="waypoint")
        elif cmd == mi.MAV_CMD_NAV_TAKEOFF:
            down = float(it.z) if it.frame == mi.MAV_FRAME_LOCAL_NED else -float(it.z)
            end = (p[0], p[1], down)
            new_yaw = _heading(yaw, it.param4)
            g = LineItem(_motion_time(abs(down - p[2]), climb), to=end, yaw=new_yaw,
                         kind="takeoff")
        else:  # MAV_CMD_NAV_LAND
            end = (p[0], p[1], 0.0)
            new_yaw = _heading(yaw, it.param4)
            g = LineItem(_motion_time(abs(p[2]), descent), to=end, yaw=new_yaw, kind="land")
        if check_times and isinstance(g, LineItem) and g.duration > MAX_DURATION:   # time from length
            raise MissionItemError(mi.MAV_MISSION_INVALID_PARAM7 if cmd != mi.MAV_CMD_NAV_WAYPOINT else
                                   mi.MAV_MISSION_INVALID_PARAM5_X,
                                   f"{describe(it, i)}: its motion would take {g.duration:.3g} s "
                                   f"(at most {MAX_DURATION:g} s): the target is too far")
        out.append(g)
        p = end
        if new_yaw is not None:
            yaw = new_yaw
    try:
        return Mission(start, out, start_yaw, name)
    except ValueError as exc:  # not expected after check_item; keep the wire result meaningful
        raise MissionItemError(mi.MAV_MISSION_ERROR, str(exc)) from None


# ---- guidance -> wire -------------------------------------------------------------------------

def _helix_code(item: HelixItem, where: str) -> tuple[int, float]:
    """(axis code, sign) of an encodable helix: axis +-x/y/z with its default centre direction."""
    refuse = (f"{where}: a helix about axis {item.axis!r}"
              + (f" with centre_dir {item.centre_dir!r}" if item.centre_dir is not None else "")
              + " is not encodable in one MAV_CMD_USER_1 item (only axes x, y, z with their "
                "default centre directions are; split it or fly it from a mission file)")
    if isinstance(item.axis, str):
        if item.axis not in AXES:
            raise ValueError(f"{where}: unknown helix axis {item.axis!r}")
        name, sign = item.axis, 1.0
    else:
        try:
            a = unit_vector(tuple(item.axis), "axis")
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None
        for name, (ax, _) in AXES.items():
            dot = a[0] * ax[0] + a[1] * ax[1] + a[2] * ax[2]
            if abs(abs(dot) - 1.0) < 1e-12:
                sign = 1.0 if dot > 0.0 else -1.0
                break
        else:
            raise ValueError(refuse)
        if item.centre_dir is None:
            raise ValueError(refuse)
    if item.centre_dir is not None:
        try:
            u = unit_vector(tuple(item.centre_dir), "centre_dir")
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None
        du = AXES[name][1]
        if abs(u[0] * du[0] + u[1] * du[1] + u[2] * du[2] - 1.0) > 1e-12:
            raise ValueError(refuse)
    return AXIS_NUMBERS[name], sign


def _scaled_int(value: float, scale: float, where: str, what: str) -> int:
    v = round(value * scale)
    if not (math.isfinite(value) and mi.INT32_MIN <= v <= mi.INT32_MAX):
        raise ValueError(f"{where}: {what} {value!r} does not fit the int32 wire field")
    return int(v)


def _nan(v: float | None) -> float:
    return math.nan if v is None else float(v)


def _deg(v: float | None) -> float:
    return math.nan if v is None else math.degrees(v)


def items_from_mission(mission: Mission) -> list[MissionItem]:
    """The wire items of a mission (seq 0 = its first item); see the module table.

    The paper mission gives three items: helix, line, helix, each with its dead time in param2.
    Raises ValueError naming the item (``item[i]``) for what cannot be encoded.
    """
    out: list[MissionItem] = []
    p: Vec3 = mission.start
    yaw = mission.start_yaw

    def add(**kw) -> None:
        it = MissionItem(seq=len(out), **kw)
        problem = check_item(it)
        if problem is not None:
            raise ValueError(f"{where}: cannot be encoded as {command_name(it.command)}: "
                             f"{problem}")
        out.append(it)

    for i, item in enumerate(mission.items):
        where = f"item[{i}]"
        if isinstance(item, HoldItem):
            add(frame=mi.MAV_FRAME_MISSION, command=mi.MAV_CMD_NAV_LOITER_TIME,
                param1=float(item.hold))
            continue
        if isinstance(item, HelixItem):
            code, sign = _helix_code(item, where)
            add(frame=mi.MAV_FRAME_MISSION, command=MAV_CMD_QUAV_HELIX,
                param1=float(item.duration), param2=float(item.hold), param3=_nan(item.yaw),
                param4=float(item.radius), x=code,
                y=_scaled_int(sign * item.angle, ANGLE_SCALE, where, "angle [rad]"),
                z=sign * float(item.advance))
            p = Helix(p, item.axis, item.advance, item.radius, item.angle, item.centre_dir).end
        elif isinstance(item, LineItem):
            rel = item.delta is not None
            v = item.delta if rel else item.to
            end = tuple(p[k] + v[k] for k in range(3)) if rel else tuple(float(c) for c in v)
            if item.kind in ("line", "waypoint"):
                add(frame=mi.MAV_FRAME_LOCAL_NED, command=MAV_CMD_QUAV_LINE,
                    param1=float(item.duration), param2=float(item.hold), param3=_nan(item.yaw),
                    param4=LINE_RELATIVE if rel else LINE_ABSOLUTE,
                    x=_scaled_int(v[0], POSITION_SCALE, where, "north [m]"),
                    y=_scaled_int(v[1], POSITION_SCALE, where, "east [m]"), z=float(v[2]))
            else:
                kind = item.kind
                if abs(end[0] - p[0]) > 1e-9 or abs(end[1] - p[1]) > 1e-9:
                    raise ValueError(f"{where}: a {kind} line must be vertical to be encoded as "
                                     f"MAV_CMD_NAV_{kind.upper()} (from {p} to {end}); use a "
                                     "plain line")
                if item.yaw is not None and abs(math.remainder(item.yaw - yaw, math.tau)
                                                - (item.yaw - yaw)) > 1e-9:
                    raise ValueError(f"{where}: {kind} yaw {item.yaw!r} rad is more than half a "
                                     f"turn from {yaw!r}; NAV_{kind.upper()} yaw is a heading "
                                     "(shortest turn)")
                if kind == "takeoff":
                    if not end[2] < 0.0:
                        raise ValueError(f"{where}: takeoff must end above home (NED z < 0), "
                                         f"got z = {end[2]!r}")
                    add(frame=mi.MAV_FRAME_LOCAL_NED, command=mi.MAV_CMD_NAV_TAKEOFF,
                        param4=_deg(item.yaw), z=float(end[2]))
                    if item.hold > 0.0:
                        add(frame=mi.MAV_FRAME_MISSION, command=mi.MAV_CMD_NAV_LOITER_TIME,
                            param1=float(item.hold))
                else:
                    if abs(end[2]) > 1e-9:
                        raise ValueError(f"{where}: land must end on the ground (NED z = 0), "
                                         f"got z = {end[2]!r}")
                    if item.hold > 0.0:
                        raise ValueError(f"{where}: a land item cannot carry a hold "
                                         "(the vehicle disarms on touchdown)")
                    add(frame=mi.MAV_FRAME_LOCAL_NED, command=mi.MAV_CMD_NAV_LAND,
                        param4=_deg(item.yaw))
            p = end
        else:
            raise TypeError(f"{where}: not a mission item: {item!r}")
        if item.yaw is not None:
            yaw = float(item.yaw)
    return out
