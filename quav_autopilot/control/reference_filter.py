"""Derivatives of the desired roll and pitch for the inner loop.

phi_d and theta_d come out of the outer loop (they depend on feedback), so their first and
second derivatives cannot come from the planner. Three documented choices:

- "difference": backward differences at the control rate (no lag beyond half a sample; the
  inner loop tracks phi_d, theta_d themselves). Differences turn any step of phi_d (a reference that
  jumps at a mode switch, a repeated or late sample on a free-running link) into a spike of 1/dt^2, so
  the rate and acceleration are limited (max_rate, max_acc: the paper's missions need at most 0.054
  rad/s and 2.9 rad/s^2, the defaults are 3 rad/s and 30 rad/s^2) and each clipped step counted;
- "feedforward": see FeedforwardAttitudeReference below;
- "filter": a second-order low-pass per channel, y'' = wn^2 (u - y) - 2 zeta wn y', discretised
  exactly (zero-order hold) at the control period; the inner loop tracks the filtered y with its
  analytic y', y''. wn must be >= ~200 rad/s with the paper's gains (50 rad/s destabilises the cascade).
"""
from __future__ import annotations

from math import ceil


def _expm2(a11: float, a12: float, a21: float, a22: float) -> tuple[float, float, float, float]:
    """exp of a 2x2 matrix by scaling and squaring of a Taylor series (used once, at set-up)."""
    norm = max(abs(a11) + abs(a12), abs(a21) + abs(a22))
    k = 0
    while norm > 0.5:
        norm *= 0.5
        k += 1
    s = 0.5 ** k
    b11, b12, b21, b22 = a11 * s, a12 * s, a21 * s, a22 * s
    # sum_{n<=12} B^n / n!
    r11, r12, r21, r22 = 1.0, 0.0, 0.0, 1.0
    t11, t12, t21, t22 = 1.0, 0.0, 0.0, 1.0
    for n in range(1, 13):
        t11, t12, t21, t22 = (
            (t11 * b11 + t12 * b21) / n, (t11 * b12 + t12 * b22) / n,
            (t21 * b11 + t22 * b21) / n, (t21 * b12 + t22 * b22) / n,
        )
        r11, r12, r21, r22 = r11 + t11, r12 + t12, r21 + t21, r22 + t22
    for _ in range(k):
        r11, r12, r21, r22 = (
            r11 * r11 + r12 * r21, r11 * r12 + r12 * r22,
            r21 * r11 + r22 * r21, r21 * r12 + r22 * r22,
        )
    return r11, r12, r21, r22


class AttitudeReferenceFilter:
    """Turns the outer loop's (phi_d, theta_d) into (value, rate, acceleration) for the inner loop."""

    __slots__ = ("kind", "dt", "wn", "zeta", "_phi", "_gam", "_state", "_started", "max_rate", "max_acc", "clipped")

    def __init__(self, kind: str, dt: float, omega_n: float = 300.0, zeta: float = 1.0,
                 max_rate: float = float("inf"), max_acc: float = float("inf")):
        if kind not in ("difference", "filter"):
            raise ValueError(f"unknown reference filter kind {kind!r}")
        self.kind = kind
        self.max_rate, self.max_acc = max_rate, max_acc
        self.clipped = 0
        self.wn = omega_n
        self.zeta = zeta
        self._discretise(dt)
        self.reset()

    def _discretise(self, dt: float) -> None:
        """Phi = exp(A dt) and the zero-order-hold input gain Gamma of the step dt."""
        self.dt = dt
        omega_n, zeta = self.wn, self.zeta
        a21, a22 = -omega_n * omega_n, -2.0 * zeta * omega_n
        p11, p12, p21, p22 = _expm2(0.0, dt, a21 * dt, a22 * dt)   # exp(A dt)
        self._phi = (p11, p12, p21, p22)
        # Gamma = A^-1 (Phi - I) B with B = (0, wn^2): A^-1 = [[a22, -1], [-a21, 0]] / (-a21)
        wn2 = omega_n * omega_n
        g1 = (a22 * p12 - (p22 - 1.0)) / (-a21) * wn2
        g2 = p12 * wn2
        self._gam = (g1, g2)

    def set_dt(self, dt: float) -> None:
        """The step the next updates cover (the discretisation is taken again; the state is kept)."""
        self._discretise(dt)

    def reset(self) -> None:
        self._started = False
        self._state = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # per channel: value, rate, (difference: last rate)

    def update(self, phi_d: float, theta_d: float) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
        """Returns ((phi, theta), (phi_dot, theta_dot), (phi_ddot, theta_ddot)) to track."""
        st = self._state
        if not self._started:
            self._started = True
            st[0], st[1], st[2] = phi_d, 0.0, 0.0
            st[3], st[4], st[5] = theta_d, 0.0, 0.0
            return (phi_d, theta_d), (0.0, 0.0), (0.0, 0.0)
        if self.kind == "difference":
            inv = 1.0 / self.dt
            r1 = (phi_d - st[0]) * inv
            r2 = (theta_d - st[3]) * inv
            lr, la = self.max_rate, self.max_acc
            if r1 > lr or r1 < -lr or r2 > lr or r2 < -lr:
                r1, r2 = max(-lr, min(lr, r1)), max(-lr, min(lr, r2))
                self.clipped += 1
            acc1 = (r1 - st[1]) * inv
            acc2 = (r2 - st[4]) * inv
            if acc1 > la or acc1 < -la or acc2 > la or acc2 < -la:
                acc1, acc2 = max(-la, min(la, acc1)), max(-la, min(la, acc2))
                self.clipped += 1
            st[0], st[1], st[3], st[4] = phi_d, r1, theta_d, r2
            return (phi_d, theta_d), (r1, r2), (acc1, acc2)
        p11, p12, p21, p22 = self._phi
        g1, g2 = self._gam
        wn2, c = self.wn * self.wn, 2.0 * self.zeta * self.wn
        y1, v1 = st[0], st[1]
        y1, v1 = p11 * y1 + p12 * v1 + g1 * phi_d, p21 * y1 + p22 * v1 + g2 * phi_d
        y2, v2 = st[3], st[4]
        y2, v2 = p11 * y2 + p12 * v2 + g1 * theta_d, p21 * y2 + p22 * v2 + g2 * theta_d
        st[0], st[1], st[3], st[4] = y1, v1, y2, v2
        return (y1, y2), (v1, v2), (wn2 * (phi_d - y1) - c * v1, wn2 * (theta_d - y2) - c * v2)


def planned_attitude(mu: tuple, j: tuple, yaw: float, yaw_rate: float, m: float, g: float,
                     h: float = 1e-3) -> tuple[float, float, float, float]:
    """(phi, theta, phi_dot, theta_dot) that realise the acceleration mu at yaw psi (eq. 31-32), the
    rates by a central difference along the jerk j and the yaw rate (exact to O(h^2))."""
    from .ismc import thrust_attitude

    mx, my, mz = mu
    _, p0, t0 = thrust_attitude(mx, my, mz, yaw, m, g)
    _, pp, tp = thrust_attitude(mx + j[0] * h, my + j[1] * h, mz + j[2] * h, yaw + yaw_rate * h, m, g)
    _, pm, tm = thrust_attitude(mx - j[0] * h, my - j[1] * h, mz - j[2] * h, yaw - yaw_rate * h, m, g)
    inv2h = 0.5 / h
    return p0, t0, (pp - pm) * inv2h, (tp - tm) * inv2h


class FeedforwardAttitudeReference:
    """phi_d, theta_d split into the attitude the planned flight needs and what the feedback adds.

    The feedforward part comes from the planner alone: the attitude that realises mu_ff = a_d - f_hat/m
    at yaw psi_d (eq. 31-32), whose rate is a central difference along the planned jerk and yaw rate
    (a_d +- j_d h, psi_d +- psi_dot_d h: exact to O(h^2), free of measurement noise) and whose
    acceleration is the backward difference of that rate. The feedback part (phi_d minus the
    feedforward) is what measurement noise reaches, so its derivatives come from the second-order
    filter; the inner loop tracks feedforward + filtered feedback. Against float32 mocap states (whose
    position steps the paper's high-gain outer loop turns into 3e-5 rad steps of phi_d) this keeps the
    reference smooth; its cost is the filter's lag on the feedback part during disturbance transients
    (S5 peak roll 3.1e-4 rad against 2.5e-4 with "difference").
    """

    __slots__ = ("dt", "mass", "g", "h", "residual", "_prev_rate", "_started")

    def __init__(self, dt: float, mass: float, g: float, omega_n: float, zeta: float, h: float = 1e-3):
        self.dt, self.mass, self.g, self.h = dt, mass, g, h
        self.residual = AttitudeReferenceFilter("filter", dt, omega_n, zeta)
        self.reset()

    def set_dt(self, dt: float) -> None:
        self.dt = dt
        self.residual.set_dt(dt)

    def reset(self) -> None:
        self.residual.reset()
        self._prev_rate = (0.0, 0.0)
        self._started = False

    def update(self, phi_d: float, theta_d: float, a: tuple, j: tuple, yaw: float, yaw_rate: float,
               f_fb: tuple):
        m = self.mass
        p0, t0, rp, rt = planned_attitude((a[0] - f_fb[0] / m, a[1] - f_fb[1] / m, a[2] - f_fb[2] / m), j,
                                          yaw, yaw_rate, m, self.g, self.h)
        if self._started:
            ap, at = (rp - self._prev_rate[0]) / self.dt, (rt - self._prev_rate[1]) / self.dt
        else:
            ap = at = 0.0
            self._started = True
        self._prev_rate = (rp, rt)
        (r1, r2), (dr1, dr2), (ar1, ar2) = self.residual.update(phi_d - p0, theta_d - t0)
        return (p0 + r1, t0 + r2), (rp + dr1, rt + dr2), (ap + ar1, at + ar2)


class ShapedAttitudeReference:
    """A reference model that never asks the vehicle for more than it can do (kind "shaped").

    Per channel (roll, pitch), the reference y follows phi_d / theta_d as a critically damped second-order
    system of natural frequency wn while that is within limits, and otherwise with the rate and the
    acceleration limited: the wanted rate is a square-root law of the error (k e near the target,
    sign(e) sqrt(2 A |e| - (A/k)^2) further away: the speed from which braking at A stops exactly at the
    target), limited to max_rate; the acceleration is 2 wn (wanted rate - rate), limited to A. In the
    linear region k = wn / 2, so y'' = wn^2 (u - y) - 2 wn y'. The limits A (roll, pitch) are a fraction
    of what the rotors can do at the hover collective (see FlightController), so the inner loop is asked
    only for reachable accelerations and the mixer does not saturate on the reference's account.
    Integrated semi-implicitly (v += a dt, y += v dt), so (y, v, a) are exactly consistent from step to
    step. `limiting` tells whether a limit acted in the last step (the outer loop's anti-windup reads it).
    """

    __slots__ = ("dt", "wn", "k", "k2", "max_rate", "acc", "_y", "_v", "_started", "limiting", "clipped",
                 "mass", "g", "_ff_rate", "_dt0", "_sub", "_h")

    def __init__(self, dt: float, omega_n: float, max_rate: float, max_acc: tuple[float, float],
                 mass: float = 1.0, g: float = 9.81):
        self.dt, self.wn = dt, omega_n
        self._dt0, self._sub, self._h = dt, 1, dt
        self.mass, self.g = mass, g
        self.k, self.k2 = 0.5 * omega_n, 2.0 * omega_n
        self.max_rate = max_rate
        self.acc = max_acc
        self.clipped = 0
        self.reset()

    def set_dt(self, dt: float) -> None:
        """The step the next updates cover. A step longer than the one built for is integrated in
        sub-steps no longer than that one or 0.3 / (2 omega_n), whichever is longer (the semi-implicit
        step stays well damped)."""
        self.dt = dt
        n = 1 if dt <= self._dt0 else ceil(dt / max(self._dt0, 0.15 / self.wn) - 1e-9)
        self._sub, self._h = n, dt / n

    def reset(self) -> None:
        self._y = [0.0, 0.0]
        self._v = [0.0, 0.0]
        self._ff_rate = None
        self._started = False
        self.limiting = False

    def _channel(self, i: int, u: float) -> tuple[float, float, float, bool]:
        """One step (one sub-step of a long one) of channel i towards u."""
        y, v, A, k = self._y[i], self._v[i], self.acc[i], self.k
        e = u - y
        lin = A / (k * k)
        if e > lin:
            want = (2.0 * A * e - A * lin) ** 0.5
        elif e < -lin:
            want = -((-2.0 * A * e - A * lin) ** 0.5)
        else:
            want = k * e
        limited = False
        r = self.max_rate
        if want > r:
            want, limited = r, True
        elif want < -r:
            want, limited = -r, True
        a = self.k2 * (want - v)
        if a > A:
            a, limited = A, True
        elif a < -A:
            a, limited = -A, True
        h = self._h
        v += a * h
        y += v * h
        self._y[i], self._v[i] = y, v
        return y, v, a, limited or e > lin or e < -lin

    def _long_step(self, i: int, u: float) -> tuple[float, float, float, bool]:
        """A step longer than the one built for (set_dt): its sub-steps, the law evaluated afresh each."""
        y, v, a, limited = self._channel(i, u)
        for _ in range(self._sub - 1):
            y, v, a, lim = self._channel(i, u)
            limited = limited or lim
        return y, v, a, limited

    def update(self, phi_d: float, theta_d: float) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
        """Shape (phi_d, theta_d) as a whole."""
        return self._shape(phi_d, theta_d, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    def update_planned(self, phi_d: float, theta_d: float, a: tuple, j: tuple, yaw: float, yaw_rate: float):
        """Shape only what the feedback and the estimate add to the planned attitude: the attitude that
        realises the planned acceleration a_d (with its rate along the planned jerk, its acceleration the
        backward difference of that rate) is passed through exactly, so a planned flight is not delayed by
        the shaping; the rest (feedback, -f_hat/m, all that can jump) is shaped as in `update`."""
        p0, t0, rp, rt = planned_attitude(a, j, yaw, yaw_rate, self.mass, self.g)
        prev = self._ff_rate
        if prev is None:
            ap = at = 0.0
        else:
            inv = 1.0 / self.dt
            ap, at = (rp - prev[0]) * inv, (rt - prev[1]) * inv
        self._ff_rate = (rp, rt)
        return self._shape(phi_d - p0, theta_d - t0, p0, t0, rp, rt, ap, at)

    def _shape(self, u1: float, u2: float, p0: float, t0: float, rp: float, rt: float, ap: float, at: float):
        if not self._started:
            self._started = True
            self._y = [u1, u2]
            self._v = [0.0, 0.0]
            return (p0 + u1, t0 + u2), (rp, rt), (ap, at)
        step = self._channel if self._sub == 1 else self._long_step
        y1, v1, a1, l1 = step(0, u1)
        y2, v2, a2, l2 = step(1, u2)
        self.limiting = l1 or l2
        if self.limiting:
            self.clipped += 1
        return (p0 + y1, t0 + y2), (rp + v1, rt + v2), (ap + a1, at + a2)
