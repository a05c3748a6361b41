"""The autopilot's own rotational model: the paper's ZYX Euler-angle dynamics.

M(eta) eta_dd = -C(eta, eta_d) eta_d + Q(eta)^T tau_b + tau_e, with M = Q^T I Q and
C eta_d = Q^T I Qdot eta_d + Q^T (omega x I omega), omega = Q eta_d (body rates).

Q maps Euler rates to body rates (rows [1, 0, -s_theta], [0, c_phi, c_theta s_phi],
[0, -s_phi, c_theta c_phi]; the paper prints +s_phi at (3,2), a typo). Everything here is
plain-float maths on 3-tuples: the 1 kHz loop calls it, and numpy's small-array overhead
would cost more than the arithmetic.
"""
from __future__ import annotations

from math import atan2, asin, cos, sin, pi

Vec3 = tuple[float, float, float]


def euler_from_quaternion(w: float, x: float, y: float, z: float) -> Vec3:
    """ZYX Euler angles (roll, pitch, yaw) of a body->NED unit quaternion (w, x, y, z)."""
    s = 2.0 * (w * y - x * z)
    s = 1.0 if s > 1.0 else (-1.0 if s < -1.0 else s)
    return (
        atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)),
        asin(s),
        atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)),
    )


def quaternion_from_euler(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """Body->NED quaternion (w, x, y, z) of ZYX Euler angles."""
    cr, sr = cos(0.5 * roll), sin(0.5 * roll)
    cp, sp = cos(0.5 * pitch), sin(0.5 * pitch)
    cy, sy = cos(0.5 * yaw), sin(0.5 * yaw)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def euler_rates(phi: float, theta: float, p: float, q: float, r: float) -> Vec3:
    """Euler rates Q^-1 omega from body rates (singular at theta = +-pi/2)."""
    sp, cp = sin(phi), cos(phi)
    ct = cos(theta)
    tt = sin(theta) / ct
    return (p + sp * tt * q + cp * tt * r, cp * q - sp * r, (sp * q + cp * r) / ct)


def body_rates(phi: float, theta: float, dphi: float, dtheta: float, dpsi: float) -> Vec3:
    """Body rates Q eta_dot from Euler rates."""
    sp, cp = sin(phi), cos(phi)
    st, ct = sin(theta), cos(theta)
    return (dphi - st * dpsi, cp * dtheta + ct * sp * dpsi, -sp * dtheta + ct * cp * dpsi)


def wrap_pi(a: float) -> float:
    """Angle folded into [-pi, pi)."""
    return (a + pi) % (2.0 * pi) - pi


def solve_qt(phi: float, theta: float, g1: float, g2: float, g3: float) -> Vec3:
    """x with Q^T x = g: a generalised (Euler-coordinate) torque expressed as a body torque."""
    sp, cp = sin(phi), cos(phi)
    b = (g3 + sin(theta) * g1) / cos(theta)
    return (g1, cp * g2 + sp * b, -sp * g2 + cp * b)


def qt_times(phi: float, theta: float, x1: float, x2: float, x3: float) -> Vec3:
    """Q^T x: a body torque expressed as a generalised torque."""
    sp, cp = sin(phi), cos(phi)
    st, ct = sin(theta), cos(theta)
    # Q^T rows: [1, 0, 0], [0, c_phi, -s_phi], [-s_theta, c_theta s_phi, c_theta c_phi]
    return (x1, cp * x2 - sp * x3, -st * x1 + ct * sp * x2 + ct * cp * x3)


def qdot_times(phi: float, theta: float, dphi: float, dtheta: float, v1: float, v2: float, v3: float) -> Vec3:
    """Qdot v, with Qdot the time derivative of Q along (dphi, dtheta)."""
    sp, cp = sin(phi), cos(phi)
    st, ct = sin(theta), cos(theta)
    return (
        -ct * dtheta * v3,
        -sp * dphi * v2 + (-st * sp * dtheta + ct * cp * dphi) * v3,
        -cp * dphi * v2 + (-st * cp * dtheta - ct * sp * dphi) * v3,
    )


def qdot_t_times(phi: float, theta: float, dphi: float, dtheta: float, x1: float, x2: float, x3: float) -> Vec3:
    """Qdot^T x."""
    sp, cp = sin(phi), cos(phi)
    st, ct = sin(theta), cos(theta)
    return (
        0.0,
        -sp * dphi * x2 - cp * dphi * x3,
        -ct * dtheta * x1 + (-st * sp * dtheta + ct * cp * dphi) * x2 + (-st * cp * dtheta - ct * sp * dphi) * x3,
    )
