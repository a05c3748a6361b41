"""Geometric path primitives p(s), s in [0, 1] (section III-2 of the paper).

Each primitive has one method, ``at(s)``, giving the position [m] and its first three derivatives
with respect to the path parameter s (dp/ds, d2p/ds2, d3p/ds3, all in m). :func:`chain` composes
them with a time law's s, ds/dt, d2s/dt2, d3s/dt3 into p, v, a, j with respect to time. Plain floats
and tuples only: this runs at 1 kHz inside the control loop.
"""
from __future__ import annotations

import math

Vec3 = tuple[float, float, float]
Derivs = tuple[Vec3, Vec3, Vec3, Vec3]

#: Helix axis shorthands: name -> (axis a, centre direction u); w = a x u completes the frame.
AXES: dict[str, tuple[Vec3, Vec3]] = {
    "x": ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    "y": ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
    "z": ((0.0, 0.0, 1.0), (1.0, 0.0, 0.0)),
}

_ORTHO_TOL = 1e-9


def unit_vector(v: Vec3, what: str = "vector") -> Vec3:
    """v / |v|; ValueError (naming `what`) for a zero or non-finite vector."""
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if not n > 1e-12 or not math.isfinite(n):
        raise ValueError(f"{what} must be a finite non-zero vector, got {tuple(v)!r}")
    return (v[0] / n, v[1] / n, v[2] / n)


def helix_frame(axis: str | Vec3, centre_dir: Vec3 | None = None) -> tuple[Vec3, Vec3, Vec3]:
    """Orthonormal (a, u, w) of a helix: axis a, centre direction u (orthogonal to a), w = a x u.

    axis is "x", "y", "z" (see AXES) or a vector; a vector axis needs centre_dir. centre_dir, when
    given, replaces the shorthand's u and must be orthogonal to the axis. Raises ValueError.
    """
    if isinstance(axis, str):
        if axis not in AXES:
            raise ValueError(f"axis {axis!r} is not one of {', '.join(AXES)}")
        a, u = AXES[axis]
    else:
        a = unit_vector(tuple(axis), "axis")
        if centre_dir is None:
            raise ValueError("a helix with a vector axis needs centre_dir")
        u = a  # replaced below
    if centre_dir is not None:
        u = unit_vector(tuple(centre_dir), "centre_dir")
        if abs(a[0] * u[0] + a[1] * u[1] + a[2] * u[2]) > _ORTHO_TOL:
            raise ValueError(f"centre_dir {tuple(centre_dir)!r} is not orthogonal to the axis {a!r}")
    w = (a[1] * u[2] - a[2] * u[1], a[2] * u[0] - a[0] * u[2], a[0] * u[1] - a[1] * u[0])
    return a, u, w


class Line:
    """Straight segment p(s) = (1 - s) p_i + s p_f (paper eq. 6); p_i, p_f in m."""

    __slots__ = ("p_i", "p_f", "_d")

    def __init__(self, p_i: Vec3, p_f: Vec3):
        self.p_i = tuple(float(c) for c in p_i)
        self.p_f = tuple(float(c) for c in p_f)
        self._d = (self.p_f[0] - self.p_i[0], self.p_f[1] - self.p_i[1], self.p_f[2] - self.p_i[2])

    @property
    def end(self) -> Vec3:
        """p(1) [m]."""
        return self.p_f

    def at(self, s: float) -> Derivs:
        """p(s), dp/ds, d2p/ds2, d3p/ds3 [m]."""
        pi, d = self.p_i, self._d
        return (
            (pi[0] + s * d[0], pi[1] + s * d[1], pi[2] + s * d[2]),
            d,
            (0.0, 0.0, 0.0),
            (0.0, 0.0, 0.0),
        )


class Helix:
    """Helix p(s) = p0 + advance s a + rho (1 - cos(alpha s)) u - rho sin(alpha s) w.

    p0 [m] start point, advance [m] travel along the unit axis a, rho = radius [m], alpha = angle
    [rad] swept over s in [0, 1] (6 pi = 3 turns). The point turns right-handedly about a by
    alpha s around the centre p0 + rho u (+ the advance), so it leaves p0 along -w for alpha > 0.
    Paper helix 1: axis "x", advance 1.5, radius 0.5, angle 6 pi; helix 3: axis "z", advance -1.5
    (a climb in NED), radius 0.75, angle 3 pi.
    """

    __slots__ = ("p0", "advance", "radius", "angle", "a", "u", "w", "end")

    def __init__(self, p0: Vec3, axis: str | Vec3, advance: float, radius: float, angle: float,
                 centre_dir: Vec3 | None = None):
        if not radius >= 0.0:
            raise ValueError(f"radius must be >= 0, got {radius!r}")
        self.p0 = tuple(float(c) for c in p0)
        self.advance = float(advance)
        self.radius = float(radius)
        self.angle = float(angle)
        self.a, self.u, self.w = helix_frame(axis, centre_dir)
        self.end = self.at(1.0)[0]

    def at(self, s: float) -> Derivs:
        """p(s), dp/ds, d2p/ds2, d3p/ds3 [m]."""
        p0, a, u, w = self.p0, self.a, self.u, self.w
        th = self.angle * s
        c, sn = math.cos(th), math.sin(th)
        r = self.radius
        r1 = r * self.angle
        r2 = r1 * self.angle
        r3 = r2 * self.angle
        adv = self.advance
        # coefficients of (a, u, w) for p and each derivative
        pa, pu, pw = adv * s, r * (1.0 - c), -r * sn
        d1u, d1w = r1 * sn, -r1 * c
        d2u, d2w = r2 * c, r2 * sn
        d3u, d3w = -r3 * sn, r3 * c
        return (
            (p0[0] + pa * a[0] + pu * u[0] + pw * w[0],
             p0[1] + pa * a[1] + pu * u[1] + pw * w[1],
             p0[2] + pa * a[2] + pu * u[2] + pw * w[2]),
            (adv * a[0] + d1u * u[0] + d1w * w[0],
             adv * a[1] + d1u * u[1] + d1w * w[1],
             adv * a[2] + d1u * u[2] + d1w * w[2]),
            (d2u * u[0] + d2w * w[0], d2u * u[1] + d2w * w[1], d2u * u[2] + d2w * w[2]),
            (d3u * u[0] + d3w * w[0], d3u * u[1] + d3w * w[1], d3u * u[2] + d3w * w[2]),
        )


def chain(derivs: Derivs, sd: float, sdd: float, sddd: float) -> Derivs:
    """Time derivatives from path derivatives and a time law (chain rule).

    derivs = prim.at(s); sd, sdd, sddd = ds/dt [1/s], d2s/dt2, d3s/dt3. Returns p [m], v [m/s],
    a [m/s^2], j [m/s^3]: v = p' sd, a = p'' sd^2 + p' sdd, j = p''' sd^3 + 3 p'' sd sdd + p' sddd.
    """
    p, d1, d2, d3 = derivs
    sd2 = sd * sd
    sd3 = sd2 * sd
    k = 3.0 * sd * sdd
    return (
        p,
        (d1[0] * sd, d1[1] * sd, d1[2] * sd),
        (d2[0] * sd2 + d1[0] * sdd, d2[1] * sd2 + d1[1] * sdd, d2[2] * sd2 + d1[2] * sdd),
        (d3[0] * sd3 + k * d2[0] + d1[0] * sddd,
         d3[1] * sd3 + k * d2[1] + d1[1] * sddd,
         d3[2] * sd3 + k * d2[2] + d1[2] * sddd),
    )
