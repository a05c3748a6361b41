"""Mission files for our wire items: QGC WPL 110 text (what MAVProxy's ``wp load`` reads), JSON, and
QGroundControl's ``.plan`` (plan_files.py).

QGC WPL 110: first line ``QGC WPL 110``, then one tab-separated line per item,
``seq current frame command p1 p2 p3 p4 x y z autocontinue``. Lines are written so that MAVProxy
uploads exactly our items (seq 0 = first item to fly, PX4 style: it uploads every line, line 0
included, and renumbers them in file order). MAVProxy keeps x/y as floats and, on sending,
multiplies them by 1e7 for commands its dialect marks ``hasLocation`` (NAV_WAYPOINT, LOITER_TIME,
TAKEOFF, LAND), whatever the frame, and truncates them with ``int()`` for the others (our helix
and line, MAV_CMD_USER_1/2). So the file's x/y column holds:

* our paper helix / line: the wire integers themselves (axis code, micro-radians, 0.1 mm);
* location commands: the wire integer x 1e-7 - degrees for global frames, and (as MAVProxy's own
  ``wp save`` writes) metres x 1e-3 for a LOCAL_NED waypoint (wire x is metres x 1e4). Each such
  number is the double nearest x 1e-7, nudged by an ulp if needed so that MAVProxy's truncating
  ``int(x * 1e7)`` gives back exactly the wire integer.

Params and z are written with ``repr`` (exact; NaN as ``nan``). The reader gives what MAVProxy
would upload (location x/y: ``int(x * 1e7)``); it accepts what pymavlink's loader accepts
(whitespace-separated, ``#`` comment lines, blank lines, a command 0 on the first line read as
NAV_WAYPOINT) and refuses a fractional x/y for commands MAVProxy would truncate.

JSON: a list of items, one object per item with a ``command`` name and named fields in SI units:

* ``{"command": "helix", "axis": "x", "advance": 1.5, "radius": 0.5, "angle": 18.849556,
  "duration": 40.0, "hold": 15.0, "yaw": 0.785}`` (angle [rad], yaw [rad] or null = keep)
* ``{"command": "line", "to": [2.5, 1.0, -3.0]}`` or ``"delta": [...]`` (m NED), with
  ``duration``, ``hold``, ``yaw`` as the helix
* ``{"command": "hold", "time": 15.0}`` (optional ``"frame": "mission" | "local_ned"``)
* ``{"command": "waypoint", "frame": "local_ned", "ned": [n, e, d]}`` or ``"frame":
  "global_relative_alt_int", "lat": .., "lon": .., "alt": ..`` (deg, m above home), with
  ``hold`` [s], ``yaw_deg`` (null = keep), ``acceptance_radius``, ``pass_radius`` [m]
* ``{"command": "takeoff", "alt": 2.0}`` (m above home; ``frame``, ``yaw_deg``, ``pitch``; global
  frames also ``lat``, ``lon``)
* ``{"command": "land"}`` (``frame``, ``yaw_deg``, ``abort_alt``, ``land_mode``; global frames
  also ``lat``, ``lon``)

``current`` / ``autocontinue`` appear only when not 0 / 1. Fields the autopilot ignores (e.g. a
local takeoff's x/y) are not kept in JSON. Every reader and writer validates with
:func:`~quav_autopilot.link.mission_encoding.check_item`; errors are :class:`MissionFileError`
naming the file, the line (WPL) or item (JSON) and the field.

:func:`export_mission` writes the packaged paper mission ("paper"), its "ground" variant (takeoff
to the paper's 2 m start height, the paper mission, land) or any mission file in either format.
"""
from __future__ import annotations

import argparse
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from quav_config import ConfigError, Field, parse
from quav_autopilot.api import (
    ANGLE_SCALE, AXIS_CODES, AXIS_NUMBERS, LINE_ABSOLUTE, LINE_RELATIVE, MAV_CMD_QUAV_HELIX,
    MAV_CMD_QUAV_LINE, MIN_DURATION, POSITION_SCALE, MissionItem, check_item, items_from_mission,
    load_mission, mission_from_items, paper_mission)
from quav_autopilot.api import DEG_E7
from quav_autopilot.api import mission_items as mi

from .mission_errors import MissionFileError, item_error
from .plan_files import items_to_plan, plan_to_items

WPL_HEADER = "QGC WPL 110"

#: Our commands that common.xml marks hasLocation: MAVProxy scales their x/y by 1e7.
LOCATION_COMMANDS = frozenset({mi.MAV_CMD_NAV_WAYPOINT, mi.MAV_CMD_NAV_LOITER_TIME,
                               mi.MAV_CMD_NAV_LAND, mi.MAV_CMD_NAV_TAKEOFF})

FORMATS = ("wpl", "json", "plan")


# ---- QGC WPL 110 ------------------------------------------------------------------------------

def _num(v: float) -> str:
    return repr(float(v))


def location_text(value: int) -> str:
    """x/y column text for a location command: float(text) * 1e7 truncates back to `value`."""
    d = value / DEG_E7
    toward = math.copysign(math.inf, value)
    for _ in range(64):
        if int(d * DEG_E7) == value:
            return repr(d)
        d = math.nextafter(d, toward)
    raise AssertionError(f"no double truncates back to {value}")  # cannot happen for int32


def items_to_wpl(items: Sequence[MissionItem], source: str = "") -> str:
    """QGC WPL 110 text of `items` (renumbered 0..n-1 in order)."""
    out = [WPL_HEADER]
    for i, it in enumerate(items):
        problem = check_item(it)
        if problem is not None:
            raise item_error(source, i, problem)
        if it.command in LOCATION_COMMANDS:
            x, y = location_text(it.x), location_text(it.y)
        else:
            x, y = str(int(it.x)), str(int(it.y))
        out.append("\t".join([str(i), str(it.current), str(it.frame), str(it.command),
                              *(_num(p) for p in it.params), x, y, _num(it.z),
                              str(it.autocontinue)]))
    return "\n".join(out) + "\n"


_WPL_COLUMNS = ("seq", "current", "frame", "command", "param1", "param2", "param3", "param4",
                "x", "y", "z", "autocontinue")
_WPL_INTS = frozenset({"seq", "current", "frame", "command", "autocontinue"})


def wpl_to_items(text: str, source: str = "") -> list[MissionItem]:
    """Items of QGC WPL 110 text, as MAVProxy's ``wp load`` would upload them."""
    lines = text.splitlines()
    if not lines or lines[0].strip() != WPL_HEADER:
        first = lines[0].strip() if lines else ""
        raise MissionFileError(source, "line 1", f"expected the header {WPL_HEADER!r}, got "
                                                 f"{first!r}", line=1)
    items: list[MissionItem] = []
    for lineno, raw in enumerate(lines[1:], start=2):
        if raw.startswith("#") or not raw.strip():
            continue
        i = len(items)
        where = f"line {lineno} (item {i})"
        cols = raw.split()
        if len(cols) != 12:
            raise MissionFileError(source, where, f"expected 12 values ({' '.join(_WPL_COLUMNS)})"
                                                  f", got {len(cols)}", line=lineno, item=i)
        v: dict[str, Any] = {}
        for name, text_value in zip(_WPL_COLUMNS, cols):
            try:
                v[name] = int(text_value) if name in _WPL_INTS else float(text_value)
            except ValueError:
                kind = "a whole number" if name in _WPL_INTS else "a number"
                raise MissionFileError(source, f"{where}.{name}",
                                       f"expected {kind}, got {text_value!r}",
                                       line=lineno, item=i) from None
        if v["command"] == 0 and i == 0:  # pymavlink: Mission Planner's home line
            v["command"] = mi.MAV_CMD_NAV_WAYPOINT
        xy = {}
        for name in ("x", "y"):
            f = v[name]
            if not math.isfinite(f):
                raise MissionFileError(source, f"{where}.{name}", f"must be finite, got {f!r}",
                                       line=lineno, item=i)
            if v["command"] in LOCATION_COMMANDS:
                xy[name] = int(f * DEG_E7)  # exactly as MAVProxy (truncating)
            elif f.is_integer():
                xy[name] = int(f)
            else:
                raise MissionFileError(
                    source, f"{where}.{name}", f"must be a whole number for command "
                    f"{v['command']} (MAVProxy truncates it to an integer), got {f!r}",
                    line=lineno, item=i)
        item = MissionItem(seq=i, frame=v["frame"], command=v["command"], current=v["current"],
                           autocontinue=v["autocontinue"], param1=v["param1"],
                           param2=v["param2"], param3=v["param3"], param4=v["param4"],
                           x=xy["x"], y=xy["y"], z=v["z"])
        problem = check_item(item)
        if problem is not None:
            raise item_error(source, i, problem, lineno)
        items.append(item)
    return items


# ---- JSON -------------------------------------------------------------------------------------

FRAME_NAMES = {
    "local_ned": mi.MAV_FRAME_LOCAL_NED,
    "mission": mi.MAV_FRAME_MISSION,
    "global_relative_alt": mi.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    "global_relative_alt_int": mi.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
}
_FRAME_OF = {v: k for k, v in FRAME_NAMES.items()}
_GLOBAL = frozenset({"global_relative_alt", "global_relative_alt_int"})
_POS_FRAMES = ("local_ned", "global_relative_alt", "global_relative_alt_int")

_COMMON = {
    "command": Field("str", doc="item command name"),
    "current": Field("int", default=0, lo=0, hi=1),
    "autocontinue": Field("int", default=1, lo=0, hi=1),
}
_TIMES = {
    "duration": Field("float", lo=MIN_DURATION, doc="s"),
    "hold": Field("float", default=0.0, lo=0.0, doc="s"),
    "yaw": Field("float", default=None, doc="rad, unwrapped; null = keep"),
}
_SCHEMAS: dict[str, dict[str, Field]] = {
    "helix": {**_COMMON, "axis": Field("str", choices=tuple(AXIS_NUMBERS)),
              "advance": Field("float", doc="m"), "radius": Field("float", lo=0.0, doc="m"),
              "angle": Field("float", doc="rad"), **_TIMES},
    "line": {**_COMMON, "to": Field("floats", default=None, length=3, doc="m NED"),
             "delta": Field("floats", default=None, length=3, doc="m NED"), **_TIMES},
    "hold": {**_COMMON, "time": Field("float", lo=MIN_DURATION, doc="s"),
             "frame": Field("str", default="mission", choices=("mission", "local_ned"))},
    "waypoint": {**_COMMON, "frame": Field("str", default="local_ned", choices=_POS_FRAMES),
                 "ned": Field("floats", default=None, length=3, doc="m NED (local frame)"),
                 "lat": Field("float", default=None, lo=-90.0, hi=90.0, doc="deg"),
                 "lon": Field("float", default=None, lo=-180.0, hi=180.0, doc="deg"),
                 "alt": Field("float", default=None, doc="m above home"),
                 "hold": Field("float", default=0.0, lo=0.0, doc="s"),
                 "yaw_deg": Field("float", default=None, doc="deg heading; null = keep"),
                 "acceptance_radius": Field("float", default=0.0),
                 "pass_radius": Field("float", default=0.0)},
    "takeoff": {**_COMMON, "frame": Field("str", default="local_ned", choices=_POS_FRAMES),
                "alt": Field("float", doc="m above home"),
                "yaw_deg": Field("float", default=None, doc="deg heading; null = keep"),
                "pitch": Field("float", default=0.0, doc="deg (ignored)"),
                "lat": Field("float", default=None, lo=-90.0, hi=90.0, doc="deg (ignored)"),
                "lon": Field("float", default=None, lo=-180.0, hi=180.0, doc="deg (ignored)")},
    "land": {**_COMMON, "frame": Field("str", default="local_ned",
                                       choices=("local_ned", "mission", *_GLOBAL)),
             "yaw_deg": Field("float", default=None, doc="deg heading; null = keep"),
             "abort_alt": Field("float", default=0.0, doc="m (ignored)"),
             "land_mode": Field("float", default=0.0, doc="(ignored)"),
             "lat": Field("float", default=None, lo=-90.0, hi=90.0, doc="deg (ignored)"),
             "lon": Field("float", default=None, lo=-180.0, hi=180.0, doc="deg (ignored)")},
}
_NULLABLE = frozenset({"yaw", "yaw_deg"})
_COMMAND_OF = {"helix": MAV_CMD_QUAV_HELIX, "line": MAV_CMD_QUAV_LINE,
               "hold": mi.MAV_CMD_NAV_LOITER_TIME, "waypoint": mi.MAV_CMD_NAV_WAYPOINT,
               "takeoff": mi.MAV_CMD_NAV_TAKEOFF, "land": mi.MAV_CMD_NAV_LAND}
_NAME_OF = {v: k for k, v in _COMMAND_OF.items()}
# wire field -> JSON field, per command (for error messages on items read from JSON)
_JSON_FIELDS = {
    "helix": {"param1": "duration", "param2": "hold", "param3": "yaw", "param4": "radius",
              "x": "axis", "y": "angle", "z": "advance"},
    "line": {"param1": "duration", "param2": "hold", "param3": "yaw", "param4": "to",
             "x": "to", "y": "to", "z": "to"},
    "hold": {"param1": "time", "frame": "frame"},
    "waypoint": {"param1": "hold", "param2": "acceptance_radius", "param3": "pass_radius",
                 "param4": "yaw_deg", "x": "lat", "y": "lon", "z": "alt"},
    "takeoff": {"param1": "pitch", "param4": "yaw_deg", "z": "alt", "x": "lat", "y": "lon"},
    "land": {"param1": "abort_alt", "param2": "land_mode", "param4": "yaw_deg", "x": "lat",
             "y": "lon"},
}


def _opt(v: float) -> float | None:
    return None if math.isnan(v) else float(v)


def item_to_json(item: MissionItem) -> dict:
    """The JSON object of one (valid) item."""
    name = _NAME_OF[item.command]
    d: dict[str, Any] = {"command": name}
    c = item.command
    if c == MAV_CMD_QUAV_HELIX:
        d.update(axis=AXIS_CODES[item.x], advance=float(item.z), radius=float(item.param4),
                 angle=item.y / ANGLE_SCALE, duration=float(item.param1),
                 hold=float(item.param2), yaw=_opt(item.param3))
    elif c == MAV_CMD_QUAV_LINE:
        key = "delta" if item.param4 == LINE_RELATIVE else "to"
        d[key] = [item.x / POSITION_SCALE, item.y / POSITION_SCALE, float(item.z)]
        d.update(duration=float(item.param1), hold=float(item.param2), yaw=_opt(item.param3))
    elif c == mi.MAV_CMD_NAV_LOITER_TIME:
        d["time"] = float(item.param1)
        if item.frame != mi.MAV_FRAME_MISSION:
            d["frame"] = _FRAME_OF.get(item.frame, "local_ned")
    else:
        frame = _FRAME_OF[item.frame]
        d["frame"] = frame
        glob = frame in _GLOBAL
        if c == mi.MAV_CMD_NAV_WAYPOINT:
            if glob:
                d.update(lat=item.x / DEG_E7, lon=item.y / DEG_E7, alt=float(item.z))
            else:
                d["ned"] = [item.x / POSITION_SCALE, item.y / POSITION_SCALE, float(item.z)]
            d.update(hold=float(item.param1), yaw_deg=_opt(item.param4),
                     acceptance_radius=float(item.param2), pass_radius=float(item.param3))
        elif c == mi.MAV_CMD_NAV_TAKEOFF:
            d.update(alt=float(item.z) if glob else -float(item.z), yaw_deg=_opt(item.param4))
            if not math.isnan(item.param1) and item.param1 != 0.0:
                d["pitch"] = float(item.param1)
            if glob:
                d.update(lat=item.x / DEG_E7, lon=item.y / DEG_E7)
        else:  # land
            d["yaw_deg"] = _opt(item.param4)
            for key, value in (("abort_alt", item.param1), ("land_mode", item.param2)):
                if not math.isnan(value) and value != 0.0:
                    d[key] = float(value)
            if glob:
                d.update(lat=item.x / DEG_E7, lon=item.y / DEG_E7)
    if item.current != 0:
        d["current"] = item.current
    if item.autocontinue != 1:
        d["autocontinue"] = item.autocontinue
    return d


def items_to_json_data(items: Sequence[MissionItem], source: str = "") -> list[dict]:
    out = []
    for i, it in enumerate(items):
        problem = check_item(it)
        if problem is not None:
            raise item_error(source, i, problem)
        out.append(item_to_json(it))
    return out


def items_to_json(items: Sequence[MissionItem], source: str = "") -> str:
    """JSON text (a list of item objects, one per line) of `items`."""
    data = items_to_json_data(items, source)
    if not data:
        return "[]\n"
    return "[\n" + ",\n".join("  " + json.dumps(d) for d in data) + "\n]\n"


def _fixed(value: float, scale: float, source: str, field: str) -> int:
    v = round(value * scale)
    if not mi.INT32_MIN <= v <= mi.INT32_MAX:
        raise MissionFileError(source, field, f"{value!r} does not fit the wire's int32 "
                                              f"(x {scale:g})")
    return int(v)


def item_from_json(raw: Any, seq: int = 0, source: str = "") -> MissionItem:
    """One item from its JSON object (errors name ``item[seq].field``)."""
    where = f"item[{seq}]"
    if not isinstance(raw, Mapping):
        raise MissionFileError(source, where, f"expected an object, got {raw!r}", item=seq)
    name = raw.get("command")
    if name not in _SCHEMAS:
        raise MissionFileError(source, f"{where}.command",
                               f"{'missing' if name is None else repr(name) + ' is unknown'} "
                               f"(known: {', '.join(_SCHEMAS)})", item=seq)
    cleaned = {k: v for k, v in raw.items() if not (v is None and k in _NULLABLE)}
    try:
        d = parse(cleaned, _SCHEMAS[name], source, where + ".")
    except ConfigError as exc:
        raise MissionFileError(source, exc.field, exc.problem, item=seq) from None

    def need(key: str, why: str) -> Any:
        if d.get(key) is None:
            raise MissionFileError(source, f"{where}.{key}", f"missing ({why})", item=seq)
        return d[key]

    nan = math.nan
    kw: dict[str, Any] = {"seq": seq, "current": d["current"], "autocontinue": d["autocontinue"],
                          "command": _COMMAND_OF[name]}
    if name == "helix":
        kw.update(frame=mi.MAV_FRAME_MISSION, param1=d["duration"], param2=d["hold"],
                  param3=nan if d["yaw"] is None else d["yaw"], param4=d["radius"],
                  x=AXIS_NUMBERS[d["axis"]],
                  y=_fixed(d["angle"], ANGLE_SCALE, source, f"{where}.angle"), z=d["advance"])
    elif name == "line":
        if (d["to"] is None) == (d["delta"] is None):
            raise MissionFileError(source, f"{where}.to", "give exactly one of 'to' (absolute) "
                                                          "or 'delta' (relative)", item=seq)
        rel = d["delta"] is not None
        key = "delta" if rel else "to"
        v = d[key]
        kw.update(frame=mi.MAV_FRAME_LOCAL_NED, param1=d["duration"], param2=d["hold"],
                  param3=nan if d["yaw"] is None else d["yaw"],
                  param4=LINE_RELATIVE if rel else LINE_ABSOLUTE,
                  x=_fixed(v[0], POSITION_SCALE, source, f"{where}.{key}[0]"),
                  y=_fixed(v[1], POSITION_SCALE, source, f"{where}.{key}[1]"), z=v[2])
    elif name == "hold":
        kw.update(frame=FRAME_NAMES[d["frame"]], param1=d["time"])
    else:
        frame = d["frame"]
        glob = frame in _GLOBAL
        kw.update(frame=FRAME_NAMES[frame])
        yaw = nan if d["yaw_deg"] is None else d["yaw_deg"]
        if not glob:
            for key in ("lat", "lon"):
                if d.get(key) is not None:
                    raise MissionFileError(source, f"{where}.{key}", f"only for global frames "
                                                                     f"(frame is {frame!r})",
                                           item=seq)
        if name == "waypoint":
            if glob:
                lat, lon = need("lat", "global frame"), need("lon", "global frame")
                alt = need("alt", "global frame")
                kw.update(x=_fixed(lat, DEG_E7, source, f"{where}.lat"),
                          y=_fixed(lon, DEG_E7, source, f"{where}.lon"), z=alt)
                if d["ned"] is not None:
                    raise MissionFileError(source, f"{where}.ned", "only for frame 'local_ned'",
                                           item=seq)
            else:
                ned = need("ned", "frame 'local_ned'")
                if d["alt"] is not None:
                    raise MissionFileError(source, f"{where}.alt", "only for global frames "
                                                                   "(use 'ned')", item=seq)
                kw.update(x=_fixed(ned[0], POSITION_SCALE, source, f"{where}.ned[0]"),
                          y=_fixed(ned[1], POSITION_SCALE, source, f"{where}.ned[1]"), z=ned[2])
            kw.update(param1=d["hold"], param2=d["acceptance_radius"],
                      param3=d["pass_radius"], param4=yaw)
        elif name == "takeoff":
            kw.update(param1=d["pitch"], param4=yaw, z=d["alt"] if glob else -d["alt"])
        else:
            kw.update(param1=d["abort_alt"], param2=d["land_mode"], param4=yaw)
        if glob and name != "waypoint":
            kw.update(x=_fixed(d["lat"] or 0.0, DEG_E7, source, f"{where}.lat"),
                      y=_fixed(d["lon"] or 0.0, DEG_E7, source, f"{where}.lon"))
    item = MissionItem(**kw)
    problem = check_item(item)
    if problem is not None:
        wire = problem.field.split(" ")[0]
        fld = _JSON_FIELDS[name].get(wire, wire)
        if name == "line" and fld == "to" and d["delta"] is not None:
            fld = "delta"
        raise MissionFileError(source, f"{where}.{fld}", f"{problem.text} [wire {problem.field}]",
                               item=seq)
    return item


def json_data_to_items(data: Any, source: str = "") -> list[MissionItem]:
    """Items of a decoded JSON document: a list of item objects (or {"items": [...]})."""
    if isinstance(data, Mapping) and "items" in data:
        data = data["items"]
    if not isinstance(data, list):
        raise MissionFileError(source, "", f"expected a list of items, got {type(data).__name__}")
    return [item_from_json(raw, i, source) for i, raw in enumerate(data)]


def json_to_items(text: str, source: str = "") -> list[MissionItem]:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionFileError(source, f"line {exc.lineno}", f"not valid JSON ({exc.msg})",
                               line=exc.lineno) from None
    return json_data_to_items(data, source)


# ---- files and the packaged missions ----------------------------------------------------------

def format_of(path: str | Path) -> str:
    """"json" for a .json file, "plan" for a QGroundControl .plan, else "wpl" (.txt, .waypoints, ...)."""
    return {".json": "json", ".plan": "plan"}.get(Path(path).suffix.lower(), "wpl")


def items_to_text(items: Sequence[MissionItem], fmt: str, source: str = "") -> str:
    if fmt == "wpl":
        return items_to_wpl(items, source)
    if fmt == "json":
        return items_to_json(items, source)
    if fmt == "plan":
        return items_to_plan(items, source=source)
    raise ValueError(f"format must be one of {', '.join(FORMATS)}, got {fmt!r}")


def text_to_items(text: str, fmt: str, source: str = "") -> list[MissionItem]:
    if fmt == "wpl":
        return wpl_to_items(text, source)
    if fmt == "json":
        return json_to_items(text, source)
    if fmt == "plan":
        return plan_to_items(text, source)
    raise ValueError(f"format must be one of {', '.join(FORMATS)}, got {fmt!r}")


def read_mission_file(path: str | Path) -> list[MissionItem]:
    """Items of a .json or QGC WPL file (or of a mission .toml, encoded)."""
    p = Path(path)
    if p.suffix.lower() == ".toml":
        return items_from_mission(load_mission(p))
    try:
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionFileError(str(p), "", f"cannot read file ({exc})") from None
    return text_to_items(text, format_of(p), str(p))


def write_mission_file(path: str | Path, items: Sequence[MissionItem],
                       fmt: str | None = None) -> None:
    """Write items as JSON or QGC WPL (by default chosen from the file extension)."""
    text = items_to_text(items, fmt or format_of(path), str(path))
    Path(path).write_text(text)


def paper_items() -> list[MissionItem]:
    """The packaged paper mission's wire items (helix, line, helix)."""
    return items_from_mission(paper_mission())


def ground_start() -> tuple[float, float, float]:
    """Where the "ground" variant starts: on the ground (NED z = 0) under the paper's start."""
    s = paper_mission().start
    return (s[0], s[1], 0.0)


def ground_items() -> list[MissionItem]:
    """The "ground" variant: takeoff to the paper's start height (2 m), the paper mission, land."""
    paper = paper_mission()
    takeoff = MissionItem(0, mi.MAV_FRAME_LOCAL_NED, mi.MAV_CMD_NAV_TAKEOFF, param4=math.nan,
                          z=paper.start[2])
    land = MissionItem(0, mi.MAV_FRAME_LOCAL_NED, mi.MAV_CMD_NAV_LAND, param4=math.nan)
    items = [takeoff, *items_from_mission(paper), land]
    return [it.renumbered(i) for i, it in enumerate(items)]


def ground_mission(**speeds):
    """The Mission the "ground" variant flies from :func:`ground_start` (speeds as
    :func:`~quav_autopilot.link.mission_encoding.mission_from_items`)."""
    return mission_from_items(ground_items(), ground_start(), paper_mission().start_yaw,
                              name="ground", **speeds)


PACKAGED = {"paper": paper_items, "ground": ground_items}


def mission_items(name_or_file: str | Path) -> list[MissionItem]:
    """Items of a packaged mission ("paper", "ground") or of a file (.toml, .json, WPL)."""
    if isinstance(name_or_file, str) and name_or_file in PACKAGED:
        return PACKAGED[name_or_file]()
    return read_mission_file(name_or_file)


def export_mission(name_or_file: str | Path, fmt: str = "wpl",
                   path: str | Path | None = None) -> str:
    """Text of a packaged mission or mission file in `fmt` ("wpl" or "json"); also written to
    `path` when given."""
    text = items_to_text(mission_items(name_or_file), fmt, str(name_or_file))
    if path is not None:
        Path(path).write_text(text)
    return text


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Export a mission as QGC WPL 110 (for MAVProxy "
                                             "'wp load') or JSON.")
    ap.add_argument("mission", help="paper, ground, or a .toml / .json / WPL file")
    ap.add_argument("--format", choices=FORMATS, default=None,
                    help="output format (default: from -o's extension, else wpl)")
    ap.add_argument("-o", "--output", help="file to write (default: stdout)")
    args = ap.parse_args(argv)
    fmt = args.format or (format_of(args.output) if args.output else "wpl")
    try:
        text = export_mission(args.mission, fmt, args.output)
    except (ConfigError, ValueError) as exc:
        ap.exit(1, f"error: {exc}\n")
    if not args.output:
        print(text, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
