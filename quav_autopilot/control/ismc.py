"""Integral sliding mode control laws of the paper: outer (position) and inner (attitude) loops.

Per axis, with e = actual - desired:  sigma = e_dot + K1 e + K2 int(e),  and the reaching law
sigma_dot = -lambda1 tanh(sigma / eps) - lambda2 sigma  (tanh replaces sgn to attenuate chattering;
the paper's eps is 1). The integral starts at 0 when the law is reset.
"""
from __future__ import annotations

from dataclasses import dataclass
from math import asin, atan, cos, sin, sqrt, tan, tanh

from .euler_model import body_rates, qdot_times, solve_qt, wrap_pi

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class SlidingGains:
    """Diagonal gains of one loop, each a 3-tuple over the loop's axes."""

    lambda1: Vec3
    lambda2: Vec3
    k1: Vec3
    k2: Vec3
    epsilon: Vec3 = (1.0, 1.0, 1.0)


class OuterISMC:
    """Position loop (eq. 26-32): virtual acceleration mu, thrust u_T and desired roll/pitch.

    mu = a_d - K2 e - K1 e_dot - lambda1 tanh(sigma/eps) - lambda2 sigma - f_hat/m
    u_T = m |mu - g e3|,  phi_d = asin(m/u_T (mu_y c_psi - mu_x s_psi)),
    theta_d = atan((mu_x c_psi + mu_y s_psi)/(mu_z - g))  (psi_d where the paper's eq. 32 has phi_d).
    """

    __slots__ = ("gains", "mass", "g", "dt", "ix", "iy", "iz", "sigma", "error", "error_rate", "mu", "prev_i",
                 "max_tilt", "max_feedback_acc", "tilt_limited")

    def __init__(self, gains: SlidingGains, mass: float, g: float, dt: float, max_tilt: float = float("inf"),
                 max_feedback_acc: float = float("inf")):
        self.gains = gains
        self.mass = mass
        self.g = g
        self.dt = dt
        self.max_tilt = max_tilt
        self.max_feedback_acc = max_feedback_acc
        self.reset()

    def reset(self) -> None:
        self.ix = self.iy = self.iz = 0.0
        self.prev_i: Vec3 = (0.0, 0.0, 0.0)
        self.tilt_limited = False
        self.sigma: Vec3 = (0.0, 0.0, 0.0)
        self.error: Vec3 = (0.0, 0.0, 0.0)
        self.error_rate: Vec3 = (0.0, 0.0, 0.0)
        self.mu: Vec3 = (0.0, 0.0, 0.0)

    def update(self, p: Vec3, v: Vec3, p_d: Vec3, v_d: Vec3, a_d: Vec3, yaw_d: float,
               f_hat: Vec3) -> tuple[float, float, float]:
        """One step; returns (u_T [N], phi_d [rad], theta_d [rad])."""
        gn = self.gains
        l1, l2, k1, k2, ep = gn.lambda1, gn.lambda2, gn.k1, gn.k2, gn.epsilon
        dt, m = self.dt, self.mass
        ex, ey, ez = p[0] - p_d[0], p[1] - p_d[1], p[2] - p_d[2]
        dx, dy, dz = v[0] - v_d[0], v[1] - v_d[1], v[2] - v_d[2]
        self.prev_i = (self.ix, self.iy, self.iz)
        self.ix += ex * dt
        self.iy += ey * dt
        self.iz += ez * dt
        sx = dx + k1[0] * ex + k2[0] * self.ix
        sy = dy + k1[1] * ey + k2[1] * self.iy
        sz = dz + k1[2] * ez + k2[2] * self.iz
        mx = a_d[0] - k2[0] * ex - k1[0] * dx - l1[0] * tanh(sx / ep[0]) - l2[0] * sx - f_hat[0] / m
        my = a_d[1] - k2[1] * ey - k1[1] * dy - l1[1] * tanh(sy / ep[1]) - l2[1] * sy - f_hat[1] / m
        mz = a_d[2] - k2[2] * ez - k1[2] * dz - l1[2] * tanh(sz / ep[2]) - l2[2] * sz - f_hat[2] / m
        self.sigma = (sx, sy, sz)
        self.error = (ex, ey, ez)
        self.error_rate = (dx, dy, dz)
        self.tilt_limited = False
        if self.max_feedback_acc < 1e6:
            # the horizontal feedback part (all but the planned a_d and the estimate -f_hat/m) is bounded:
            # large errors then meet a low-gain loop the attitude can follow (see the module doc)
            bx, by = mx - a_d[0] + f_hat[0] / m, my - a_d[1] + f_hat[1] / m
            b = sqrt(bx * bx + by * by)
            if b > self.max_feedback_acc:
                self.tilt_limited = True
                k = self.max_feedback_acc / b - 1.0
                mx, my = mx + k * bx, my + k * by
        self.mu = (mx, my, mz)
        if self.max_tilt < 1.5:
            return self._tilt_limited(mx, my, mz, yaw_d)
        return thrust_attitude(mx, my, mz, yaw_d, m, self.g)

    def _tilt_limited(self, mx: float, my: float, mz: float, yaw: float) -> tuple[float, float, float]:
        """Eq. (31-32) with the horizontal part of mu scaled down so that the thrust axis stays within
        max_tilt of the vertical (the vertical part, which holds the vehicle up, is kept)."""
        mzg = mz - self.g
        if mzg > -1e-3:
            mzg = -1e-3
        h = sqrt(mx * mx + my * my)
        limit = -mzg * tan(self.max_tilt)
        if h > limit:
            self.tilt_limited = True
            k = limit / h
            mx, my = mx * k, my * k
        return thrust_attitude(mx, my, mzg + self.g, yaw, self.mass, self.g)

    def hold_integrals(self, axes: tuple[bool, bool, bool]) -> None:
        """Undo this step's integration on the axes given (conditional integration, see cascade.py)."""
        if axes[0]:
            self.ix = self.prev_i[0]
        if axes[1]:
            self.iy = self.prev_i[1]
        if axes[2]:
            self.iz = self.prev_i[2]


def thrust_attitude(mx: float, my: float, mz: float, yaw: float, m: float, g: float) -> tuple[float, float, float]:
    """Eq. (31-32): the thrust [N] and roll, pitch [rad] that realise the acceleration mu at yaw psi_d.

    The extraction needs net upward thrust: a demand for downward acceleration beyond free fall is
    limited to (almost) zero thrust."""
    mzg = mz - g
    if mzg > -1e-3:
        mzg = -1e-3
    u_t = m * sqrt(mx * mx + my * my + mzg * mzg)
    cy, sy = cos(yaw), sin(yaw)
    arg = m / u_t * (my * cy - mx * sy)
    arg = 1.0 if arg > 1.0 else (-1.0 if arg < -1.0 else arg)
    return u_t, asin(arg), atan((mx * cy + my * sy) / mzg)


class InnerISMC:
    """Attitude loop (eq. 13-16) on the Euler model.

    tau_b = Q^-T [ M (eta_dd_d - K2 e - K1 e_dot - lambda1 tanh(sigma/eps) - lambda2 sigma) + C eta_dot - tau_hat ]
    which, with M = Q^T I Q and C eta_dot = Q^T (I Qdot eta_dot + omega x I omega), is evaluated as
    tau_b = I (Q nu + Qdot eta_dot) + omega x I omega - Q^-T tau_hat: no matrix inverse but Q^-T tau_hat.
    The yaw error is the shortest angle, so an unwrapped yaw reference (up to 3 pi / 2 in the paper's
    mission) and a wrapped measured yaw agree.
    """

    __slots__ = ("gains", "inertia", "dt", "i_phi", "i_theta", "i_psi", "sigma", "error", "error_rate", "prev_i")

    def __init__(self, gains: SlidingGains, inertia: Vec3, dt: float):
        self.gains = gains
        self.inertia = inertia
        self.dt = dt
        self.reset()

    def reset(self) -> None:
        self.i_phi = self.i_theta = self.i_psi = 0.0
        self.prev_i: Vec3 = (0.0, 0.0, 0.0)
        self.sigma: Vec3 = (0.0, 0.0, 0.0)
        self.error: Vec3 = (0.0, 0.0, 0.0)
        self.error_rate: Vec3 = (0.0, 0.0, 0.0)

    def update(self, eta: Vec3, eta_dot: Vec3, omega: Vec3, eta_d: Vec3, eta_dot_d: Vec3,
               eta_dd_d: Vec3, tau_hat: Vec3) -> Vec3:
        """One step; eta, eta_dot measured Euler angles and rates, omega measured body rates.
        Returns the body torque tau_b [N m]."""
        gn = self.gains
        l1, l2, k1, k2, ep = gn.lambda1, gn.lambda2, gn.k1, gn.k2, gn.epsilon
        dt = self.dt
        phi, theta = eta[0], eta[1]
        e1, e2, e3 = phi - eta_d[0], theta - eta_d[1], wrap_pi(eta[2] - eta_d[2])
        d1, d2, d3 = eta_dot[0] - eta_dot_d[0], eta_dot[1] - eta_dot_d[1], eta_dot[2] - eta_dot_d[2]
        self.prev_i = (self.i_phi, self.i_theta, self.i_psi)
        self.i_phi += e1 * dt
        self.i_theta += e2 * dt
        self.i_psi += e3 * dt
        s1 = d1 + k1[0] * e1 + k2[0] * self.i_phi
        s2 = d2 + k1[1] * e2 + k2[1] * self.i_theta
        s3 = d3 + k1[2] * e3 + k2[2] * self.i_psi
        n1 = eta_dd_d[0] - k2[0] * e1 - k1[0] * d1 - l1[0] * tanh(s1 / ep[0]) - l2[0] * s1
        n2 = eta_dd_d[1] - k2[1] * e2 - k1[1] * d2 - l1[1] * tanh(s2 / ep[1]) - l2[1] * s2
        n3 = eta_dd_d[2] - k2[2] * e3 - k1[2] * d3 - l1[2] * tanh(s3 / ep[2]) - l2[2] * s3
        self.sigma = (s1, s2, s3)
        self.error = (e1, e2, e3)
        self.error_rate = (d1, d2, d3)
        # body angular acceleration wanted: Q nu + Qdot eta_dot
        a1, a2, a3 = body_rates(phi, theta, n1, n2, n3)
        b1, b2, b3 = qdot_times(phi, theta, eta_dot[0], eta_dot[1], eta_dot[0], eta_dot[1], eta_dot[2])
        ixx, iyy, izz = self.inertia
        w1, w2, w3 = omega
        h1, h2, h3 = ixx * w1, iyy * w2, izz * w3
        t1 = ixx * (a1 + b1) + (w2 * h3 - w3 * h2)
        t2 = iyy * (a2 + b2) + (w3 * h1 - w1 * h3)
        t3 = izz * (a3 + b3) + (w1 * h2 - w2 * h1)
        if tau_hat[0] or tau_hat[1] or tau_hat[2]:
            c1, c2, c3 = solve_qt(phi, theta, tau_hat[0], tau_hat[1], tau_hat[2])
            t1 -= c1
            t2 -= c2
            t3 -= c3
        return (t1, t2, t3)

    def hold_integrals(self, axes: tuple[bool, bool, bool]) -> None:
        """Undo this step's integration on the axes given (conditional integration, see cascade.py)."""
        if axes[0]:
            self.i_phi = self.prev_i[0]
        if axes[1]:
            self.i_theta = self.prev_i[1]
        if axes[2]:
            self.i_psi = self.prev_i[2]
