"""The geofence: where the vehicle may fly. Pure geometry in the local NED frame, no I/O.

Zones come from the uploaded FENCE plan (link/fence_encoding.py): polygons and circles, each an
inclusion or an exclusion, as MAVLink's fence items define them; limits come from parameters (the
horizontal distance from home and the height above it, PX4's GF_MAX_HOR_DIST / GF_MAX_VER_DIST, 0 = off).
A position is inside when it is inside at least one inclusion zone (if there are any: their union, as on
PX4), outside every exclusion zone, and within both limits.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

NE = tuple[float, float]


@dataclass(frozen=True)
class Zone:
    """A polygon (`vertices`, north/east [m], in order) or a circle (`center`, `radius` [m])."""

    inclusion: bool
    vertices: tuple[NE, ...] = ()
    center: NE | None = None
    radius: float = 0.0

    def contains(self, n: float, e: float) -> bool:
        if self.center is not None:
            return math.hypot(n - self.center[0], e - self.center[1]) <= self.radius
        inside = False                       # even-odd ray casting along +east
        vs = self.vertices
        j = len(vs) - 1
        for i in range(len(vs)):
            (ni, ei), (nj, ej) = vs[i], vs[j]
            if (ni > n) != (nj > n):
                e_cross = ei + (n - ni) * (ej - ei) / (nj - ni)
                if e < e_cross:
                    inside = not inside
            j = i
        return inside

    def describe(self) -> str:
        kind = "inclusion" if self.inclusion else "exclusion"
        if self.center is not None:
            return f"{kind} circle r {self.radius:g} m"
        return f"{kind} polygon of {len(self.vertices)} vertices"


@dataclass(frozen=True)
class Geofence:
    zones: tuple[Zone, ...] = ()

    @property
    def inclusions(self) -> tuple[Zone, ...]:
        return tuple(z for z in self.zones if z.inclusion)

    def breach(self, p, home, max_horizontal: float = 0.0, max_vertical: float = 0.0) -> str | None:
        """None when position p (NED) is allowed, else what it breaks. home: NED of home."""
        n, e, d = p
        if max_horizontal > 0.0:
            dist = math.hypot(n - home[0], e - home[1])
            if dist > max_horizontal:
                return f"{dist:.1f} m from home (max {max_horizontal:g} m)"
        if max_vertical > 0.0 and home[2] - d > max_vertical:
            return f"{home[2] - d:.1f} m above home (max {max_vertical:g} m)"
        inclusions = self.inclusions
        if inclusions and not any(z.contains(n, e) for z in inclusions):
            return "outside every inclusion zone"
        for z in self.zones:
            if not z.inclusion and z.contains(n, e):
                return f"inside an {z.describe()}"
        return None

    def active(self, max_horizontal: float = 0.0, max_vertical: float = 0.0) -> bool:
        """Whether there is anything to keep to."""
        return bool(self.zones) or max_horizontal > 0.0 or max_vertical > 0.0
