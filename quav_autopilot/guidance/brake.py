"""Coming to rest from a moving reference without a jump, and plans made of several parts.

A mode switch in flight (hold, land, return, a new mission) must not make the reference jump: with the
paper's gains a velocity step of 1e-3 m/s already saturates the rotors through the attitude loop. A
BrakeToRest blends from the reference in force (p, v, a, jerk; yaw and its rates) to rest with a 7th-order
polynomial per axis, continuous up to jerk at both ends, like the mission's own time law.
"""
from __future__ import annotations

from math import sqrt

from .reference import Reference

# Rows: p(1), p'(1), p''(1), p'''(1) in terms of c4..c7 of p(tau) = sum c_i tau^i
_M = ((1.0, 1.0, 1.0, 1.0), (4.0, 5.0, 6.0, 7.0), (12.0, 20.0, 30.0, 42.0), (24.0, 60.0, 120.0, 210.0))


def _solve4(m, b):
    """Gaussian elimination with partial pivoting (4x4, used once per brake)."""
    a = [list(row) + [rhs] for row, rhs in zip(m, b)]
    for c in range(4):
        piv = max(range(c, 4), key=lambda r: abs(a[r][c]))
        a[c], a[piv] = a[piv], a[c]
        for r in range(c + 1, 4):
            f = a[r][c] / a[c][c]
            for k in range(c, 5):
                a[r][k] -= f * a[c][k]
    x = [0.0] * 4
    for r in range(3, -1, -1):
        x[r] = (a[r][4] - sum(a[r][k] * x[k] for k in range(r + 1, 4))) / a[r][r]
    return x


class _Septic:
    """One scalar from (x, x', x'', x''') at t = 0 to rest at x1 at t = T."""

    __slots__ = ("c", "T")

    def __init__(self, x0: float, v0: float, a0: float, j0: float, x1: float, T: float):
        c0, c1, c2, c3 = x0, v0 * T, a0 * T * T / 2.0, j0 * T ** 3 / 6.0
        rhs = (x1 - (c0 + c1 + c2 + c3), -(c1 + 2 * c2 + 3 * c3), -(2 * c2 + 6 * c3), -(6 * c3))
        self.c = (c0, c1, c2, c3, *_solve4(_M, rhs))
        self.T = T

    def at(self, t: float) -> tuple[float, float, float, float]:
        T = self.T
        u = min(max(t / T, 0.0), 1.0)
        c = self.c
        p = sum(c[i] * u ** i for i in range(8))
        d1 = sum(i * c[i] * u ** (i - 1) for i in range(1, 8)) / T
        d2 = sum(i * (i - 1) * c[i] * u ** (i - 2) for i in range(2, 8)) / (T * T)
        d3 = sum(i * (i - 1) * (i - 2) * c[i] * u ** (i - 3) for i in range(3, 8)) / T ** 3
        if t >= T:
            d1 = d2 = d3 = 0.0
        return p, d1, d2, d3


class _BrakeItem:
    kind = "brake"
    hold = 0.0


class BrakeToRest:
    """A plan (the shape of guidance.Mission: sample, duration, items, start) that stops the reference.

    decel [m/s^2] and yaw_decel [rad/s^2] set the duration T = max(min_s, 2.5 |v| / decel,
    2.5 |yaw_rate| / yaw_decel, ...); the stop point is where the motion would naturally end,
    p1 = p0 + v0 T/2 + a0 T^2/10 + j0 T^3/120 (yaw likewise)."""

    def __init__(self, ref: Reference, decel: float = 1.0, yaw_decel: float = 1.0, min_s: float = 0.5):
        v, a, j = ref.v, ref.a, ref.j
        speed = sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2)
        acc = sqrt(a[0] ** 2 + a[1] ** 2 + a[2] ** 2)
        T = max(min_s, 2.5 * speed / decel, 2.5 * sqrt(acc / decel), 2.5 * abs(ref.yaw_rate) / yaw_decel,
                2.5 * sqrt(abs(ref.yaw_acc) / yaw_decel))
        end = lambda x, dx, ddx, dddx: x + dx * T / 2.0 + ddx * T * T / 10.0 + dddx * T ** 3 / 120.0  # noqa: E731
        self.axes = [_Septic(ref.p[i], v[i], a[i], j[i], end(ref.p[i], v[i], a[i], j[i]), T) for i in range(3)]
        self.yaw = _Septic(ref.yaw, ref.yaw_rate, ref.yaw_acc, 0.0, end(ref.yaw, ref.yaw_rate, ref.yaw_acc, 0.0), T)
        self.duration = T
        self.items = [_BrakeItem()]
        self.start = tuple(ref.p)
        self.start_yaw = ref.yaw
        self.end_ref = self.sample(T)
        self.end = self.end_ref.p

    def sample(self, t: float) -> Reference:
        x, y, z = (ax.at(t) for ax in self.axes)
        w = self.yaw.at(t)
        seg = 0 if t < self.duration else 1
        return Reference((x[0], y[0], z[0]), (x[1], y[1], z[1]), (x[2], y[2], z[2]), (x[3], y[3], z[3]),
                         w[0], w[1], w[2], seg)


class PlanSequence:
    """Plans flown one after the other; segment indices run on across them."""

    def __init__(self, plans):
        self.plans = list(plans)
        self.starts, total, self.offsets, n = [], 0.0, [], 0
        for p in self.plans:
            self.starts.append(total)
            self.offsets.append(n)
            total += p.duration
            n += len(p.items)
        self.duration = total
        self.items = [it for p in self.plans for it in p.items]
        self.start = self.plans[0].start
        self.start_yaw = self.plans[0].start_yaw

    def sample(self, t: float) -> Reference:
        i = len(self.plans) - 1
        while i > 0 and t < self.starts[i]:
            i -= 1
        r = self.plans[i].sample(t - self.starts[i])
        seg = r.segment + self.offsets[i] if r.segment >= 0 else r.segment
        if i < len(self.plans) - 1 and r.segment >= len(self.plans[i].items):
            seg = self.offsets[i + 1]
        return Reference(r.p, r.v, r.a, r.j, r.yaw, r.yaw_rate, r.yaw_acc, seg)


def is_moving(ref: Reference | None, tol: float = 1e-9) -> bool:
    if ref is None:
        return False
    return any(abs(x) > tol for x in (*ref.v, *ref.a, *ref.j, ref.yaw_rate, ref.yaw_acc))
