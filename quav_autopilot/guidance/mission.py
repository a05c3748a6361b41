"""A mission: a chain of path items, each a timed motion followed by a dead time at rest.

Every item starts where the previous one ended (position and yaw), so the reference is continuous
up to jerk by construction (the time law is rest-to-rest). Time t [s] is measured from the mission
start. :meth:`Mission.sample` is the 1 kHz hot path: per-item constants are precomputed, it uses
plain floats, and it finds the item from the last one used (bisect as a fallback).

File form (TOML, see ``data/missions/paper.toml``): ``name``, ``start`` [m NED], ``start_yaw``
[rad], then ``[[item]]`` tables with ``kind`` = "line" | "helix" | "hold", or one of the tagged
lines "waypoint" | "takeoff" | "land" (same fields as "line"; the tag tells the executor what the
line is for, e.g. "land" ends in touchdown detection and disarm). :func:`mission_from_dict`
checks them and fails with a ConfigError naming the file and the field (``item[1].duration``);
:meth:`Mission.to_dict` gives the same form back.
"""
from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any, ClassVar, Mapping, Union

from quav_config import ConfigError, Field, load_toml, parse
from quav_config.schema import check_value

from .primitives import AXES, Helix, Line, Vec3, chain, helix_frame, unit_vector
from .reference import Reference
from .time_law import septic

#: Shortest motion or dead time [s] a file may ask for (one 1 kHz control period).
MIN_DURATION = 1e-3
#: Longest motion or hold of one item [s] (1 day): far beyond any flight on one battery, small enough that
#: every time and sample count derived from a plan stays finite and cheap. Upload refuses anything longer.
MAX_DURATION = 86400.0

#: Tags of a :class:`LineItem`: a plain line, or one made from a waypoint, takeoff or land command.
LINE_KINDS = ("line", "waypoint", "takeoff", "land")

_ZERO = (0.0, 0.0, 0.0)


def _plain(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value


class _Item:
    kind: ClassVar[str]

    def to_dict(self) -> dict:
        """The item as a file table (None fields left out, vectors as lists)."""
        out = {"kind": self.kind}
        for f in fields(self):
            value = getattr(self, f.name)
            if value is not None:
                out[f.name] = _plain(value)
        return out


@dataclass(frozen=True)
class LineItem(_Item):
    """Straight line to ``to`` (absolute, m NED) or by ``delta`` (m, relative): give exactly one.

    duration [s] of the motion, hold [s] at rest after it, yaw [rad] target (None: keep).
    kind (keyword only): one of LINE_KINDS, "line" by default; the motion is the same line for all,
    the tag says what it is for ("takeoff", "land": the executor's flight-phase logic).
    """

    duration: float
    to: Vec3 | None = None
    delta: Vec3 | None = None
    hold: float = 0.0
    yaw: float | None = None
    kind: str = field(default="line", kw_only=True)

    def __post_init__(self) -> None:
        if self.kind not in LINE_KINDS:
            raise ValueError(f"LineItem kind must be one of {', '.join(LINE_KINDS)}, "
                             f"got {self.kind!r}")


@dataclass(frozen=True)
class HelixItem(_Item):
    """Helix from the current point (see :class:`~.primitives.Helix`): axis "x"/"y"/"z" or a vector,
    advance [m] along it, radius [m], angle [rad] swept, centre_dir (needed for a vector axis).

    duration [s] of the motion, hold [s] at rest after it, yaw [rad] target (None: keep).
    """

    axis: Union[str, Vec3]
    advance: float
    radius: float
    angle: float
    duration: float
    hold: float = 0.0
    yaw: float | None = None
    centre_dir: Vec3 | None = None
    kind: ClassVar[str] = "helix"


@dataclass(frozen=True)
class HoldItem(_Item):
    """Only a dead time of ``hold`` [s] at rest (position and yaw held)."""

    hold: float
    kind: ClassVar[str] = "hold"


Item = Union[LineItem, HelixItem, HoldItem]


class _Segment:
    """Precomputed constants of one item on the mission clock."""

    __slots__ = ("t0", "t1", "t2", "k", "path", "yaw0", "dyaw", "rest")

    def __init__(self, t0, duration, hold, path, yaw0, yaw1, end, index):
        self.t0 = t0
        self.t1 = t0 + duration  # end of motion
        self.t2 = self.t1 + hold  # end of item
        self.k = 1.0 / duration if duration > 0.0 else 0.0
        self.path = path
        self.yaw0 = yaw0
        self.dyaw = yaw1 - yaw0
        self.rest = Reference(end, _ZERO, _ZERO, _ZERO, yaw1, 0.0, 0.0, index)


def _check_time(value: float, what: str, positive: bool) -> None:
    if not math.isfinite(value) or value < 0.0 or (positive and value <= 0.0):
        raise ValueError(f"{what} must be {'> 0' if positive else '>= 0'} and finite, got {value!r}")


class Mission:
    """The reference trajectory of a list of items from ``start`` [m NED] and ``start_yaw`` [rad]."""

    def __init__(self, start: Vec3, items: list[Item] | tuple[Item, ...], start_yaw: float = 0.0,
                 name: str = ""):
        self.name = name
        self.start: Vec3 = tuple(float(c) for c in start)
        self.start_yaw = float(start_yaw)
        self.items: tuple[Item, ...] = tuple(items)
        self._segs = self._compile()
        n = len(self._segs)
        self._starts = tuple(s.t0 for s in self._segs)
        self._ends = tuple(s.t2 for s in self._segs)
        self.duration: float = self._ends[-1] if n else 0.0
        self._before = Reference(self.start, _ZERO, _ZERO, _ZERO, self.start_yaw, 0.0, 0.0, -1)
        last = self._segs[-1].rest if n else self._before
        self._after = Reference(last.p, _ZERO, _ZERO, _ZERO, last.yaw, 0.0, 0.0, n)
        self._last = 0

    def _compile(self) -> list[_Segment]:
        segs: list[_Segment] = []
        t, p, yaw = 0.0, self.start, self.start_yaw
        for i, item in enumerate(self.items):
            if isinstance(item, HoldItem):
                _check_time(item.hold, f"item[{i}].hold", positive=True)
                seg = _Segment(t, 0.0, item.hold, None, yaw, yaw, p, i)
            else:
                _check_time(item.duration, f"item[{i}].duration", positive=True)
                _check_time(item.hold, f"item[{i}].hold", positive=False)
                if isinstance(item, LineItem):
                    if (item.to is None) == (item.delta is None):
                        raise ValueError(f"item[{i}]: give exactly one of 'to' or 'delta'")
                    end = item.to if item.to is not None else tuple(
                        p[k] + item.delta[k] for k in range(3))
                    path = Line(p, end)
                elif isinstance(item, HelixItem):
                    path = Helix(p, item.axis, item.advance, item.radius, item.angle, item.centre_dir)
                else:
                    raise TypeError(f"item[{i}]: not a mission item: {item!r}")
                yaw1 = yaw if item.yaw is None else float(item.yaw)
                seg = _Segment(t, item.duration, item.hold, path, yaw, yaw1, path.end, i)
            segs.append(seg)
            t, p, yaw = seg.t2, seg.rest.p, seg.rest.yaw
        return segs

    @property
    def item_starts(self) -> tuple[float, ...]:
        """Start time [s] of each item (its motion begins there)."""
        return self._starts

    @property
    def motion_ends(self) -> tuple[float, ...]:
        """Time [s] each item's motion ends and its dead time begins."""
        return tuple(s.t1 for s in self._segs)

    @property
    def item_ends(self) -> tuple[float, ...]:
        """End time [s] of each item (motion plus dead time)."""
        return self._ends

    def item_at(self, t: float) -> int:
        """Index of the item in force at t [s].

        Items cover [start, end); -1 before 0, len(items) at or after the end (as Reference.segment).
        """
        if t < 0.0:
            return -1
        return bisect_right(self._ends, t)

    def sample(self, t: float) -> Reference:
        """The reference at mission time t [s] (at rest on the start before 0 and on the end after)."""
        segs = self._segs
        i = self._last
        if i < len(segs):
            seg = segs[i]
            if not (seg.t0 <= t < seg.t2):
                i += 1
                if i < len(segs) and segs[i].t0 <= t < segs[i].t2:
                    seg = segs[i]
                else:
                    if t < 0.0:
                        return self._before
                    i = bisect_right(self._ends, t)
                    if i >= len(segs):
                        return self._after
                    seg = segs[i]
                self._last = i
        else:
            return self._before if t < 0.0 else self._after
        if t >= seg.t1:
            return seg.rest
        k = seg.k
        s, ds, dds, ddds = septic((t - seg.t0) * k)
        sd, sdd, sddd = ds * k, dds * k * k, ddds * k * k * k
        p, v, a, j = chain(seg.path.at(s), sd, sdd, sddd)
        dy = seg.dyaw
        return Reference(p, v, a, j, seg.yaw0 + dy * s, dy * sd, dy * sdd, i)

    def to_dict(self) -> dict:
        """The mission in file form; :func:`mission_from_dict` gives it back."""
        return {
            "name": self.name,
            "start": list(self.start),
            "start_yaw": self.start_yaw,
            "item": [item.to_dict() for item in self.items],
        }

    def __repr__(self) -> str:
        return f"Mission({self.name!r}, {len(self.items)} items, {self.duration:g} s)"


def path_samples(plan, step_s: float = 0.25, max_samples: int = 4001):
    """(tau, Reference) along the whole of a plan (a Mission or anything with duration and sample):
    evenly spaced at most step_s apart, its start and end included, and never more than max_samples
    (a very long plan is sampled more coarsely), so a check over the path has a bounded cost."""
    d = plan.duration
    n = max(1, min(max_samples - 1, int(math.ceil(d / step_s))))
    for k in range(n + 1):
        tau = d * k / n
        yield tau, plan.sample(tau)


# ---- file form --------------------------------------------------------------------------------

_TOP = {
    "name": Field("str", default="", doc="mission name"),
    "start": Field("floats", length=3, doc="m, NED start position"),
    "start_yaw": Field("float", default=0.0, doc="rad, start yaw"),
}
_TIMES = {
    "duration": Field("float", lo=MIN_DURATION, doc="s, motion time"),
    "hold": Field("float", default=0.0, lo=0.0, doc="s, dead time at rest after the motion"),
    "yaw": Field("float", default=None, doc="rad, yaw at the end (unwrapped); absent: keep"),
}
_KIND = Field("str", choices=(*LINE_KINDS, "helix", "hold"), doc="item kind")
_LINE = {
    "kind": _KIND,
    "to": Field("floats", default=None, length=3, doc="m, NED end point"),
    "delta": Field("floats", default=None, length=3, doc="m, NED displacement"),
    **_TIMES,
}
_HELIX_AXIS_NAME = Field("str", choices=tuple(AXES), doc="axis shorthand")
_HELIX_AXIS_VEC = Field("floats", length=3, doc="axis vector (NED)")
_HELIX = {
    "kind": _KIND,
    "axis": _HELIX_AXIS_NAME,
    "advance": Field("float", doc="m, travel along the axis"),
    "radius": Field("float", lo=0.0, doc="m"),
    "angle": Field("float", doc="rad swept over the item (6 pi = 3 turns)"),
    "centre_dir": Field("floats", default=None, length=3, doc="direction from start to centre"),
    **_TIMES,
}
_HOLD = {
    "kind": _KIND,
    "hold": Field("float", lo=MIN_DURATION, doc="s, dead time"),
}


def _item_from_dict(raw: Any, source: str, i: int) -> Item:
    where = f"item[{i}]"
    if not isinstance(raw, Mapping):
        raise ConfigError(source, where, f"expected a table, got {raw!r}")
    if "kind" not in raw:
        raise ConfigError(source, f"{where}.kind", "missing")
    kind = check_value(raw["kind"], _KIND, source, f"{where}.kind")
    if kind == "hold":
        return HoldItem(parse(raw, _HOLD, source, where + ".")["hold"])
    if kind in LINE_KINDS:
        d = parse(raw, _LINE, source, where + ".")
        if (d["to"] is None) == (d["delta"] is None):
            raise ConfigError(source, f"{where}.to",
                              "give exactly one of 'to' (absolute) or 'delta' (relative)")
        return LineItem(d["duration"], d["to"], d["delta"], d["hold"], d["yaw"], kind=kind)
    schema = dict(_HELIX)
    if not isinstance(raw.get("axis"), str):
        schema["axis"] = _HELIX_AXIS_VEC
    d = parse(raw, schema, source, where + ".")
    if not isinstance(d["axis"], str):
        try:
            unit_vector(d["axis"], "axis")
        except ValueError as exc:
            raise ConfigError(source, f"{where}.axis", str(exc)) from None
        if d["centre_dir"] is None:
            raise ConfigError(source, f"{where}.centre_dir", "missing (a vector axis needs it)")
    try:
        helix_frame(d["axis"], d["centre_dir"])
    except ValueError as exc:
        raise ConfigError(source, f"{where}.centre_dir", str(exc)) from None
    return HelixItem(d["axis"], d["advance"], d["radius"], d["angle"], d["duration"], d["hold"],
                     d["yaw"], d["centre_dir"])


def mission_from_dict(data: Mapping[str, Any], source: str = "") -> Mission:
    """A Mission from its file form; any problem is a ConfigError naming ``source`` and the field."""
    if not isinstance(data, Mapping):
        raise ConfigError(source, "", f"expected a table, got {data!r}")
    known = sorted([*_TOP, "item"])
    for key in data:
        if key not in known:
            raise ConfigError(source, key, f"unknown field (known: {', '.join(known)})")
    top = parse({k: v for k, v in data.items() if k != "item"}, _TOP, source)
    if "item" not in data:
        raise ConfigError(source, "item", "missing")
    raw_items = data["item"]
    if not isinstance(raw_items, (list, tuple)) or not raw_items:
        raise ConfigError(source, "item", f"expected a non-empty list of tables, got {raw_items!r}")
    items = [_item_from_dict(raw, source, i) for i, raw in enumerate(raw_items)]
    return Mission(top["start"], items, top["start_yaw"], top["name"])


def load_mission(path: str | Path | resources.abc.Traversable) -> Mission:
    """Read a mission TOML file (errors name the file and the field)."""
    return mission_from_dict(load_toml(path), str(path))


def paper_mission() -> Mission:
    """The paper's 150 s mission (paper_notes section 3), from the package data."""
    return load_mission(resources.files("quav_autopilot") / "data" / "missions" / "paper.toml")
