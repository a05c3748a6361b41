"""A level descent at a set rate on the IMU and barometer alone (the state-loss failsafe's controller).
Pure numbers, no I/O.

Attitude: roll and pitch to zero, yaw held where it was, by a PD law on the quaternion error
tau = -J (w_n^2 * 2 vec(q_e) + 2 zeta w_n * omega) per body axis (q_e = q_d^-1 q, the error in the body).
Vertical: NED down speed vz towards `rate` with the collective
u_T = m (g + k_v (vz - rate)) / cos(tilt), m the last mass estimate. There is no horizontal loop: the
vehicle keeps whatever horizontal speed it had (no position is left to hold), as PX4's Descend does.
"""
from __future__ import annotations

import math

Vec3 = tuple[float, float, float]


class LevelDescent:
    __slots__ = ("inertia", "mass", "g", "yaw", "rate", "k_v", "kp", "kd", "thrust_lo", "thrust_hi")

    def __init__(self, inertia: Vec3, mass: float, g: float, yaw: float, rate: float, k_v: float = 2.0,
                 omega_n: Vec3 = (10.0, 10.0, 3.0), zeta: float = 0.8):
        self.inertia, self.mass, self.g, self.yaw, self.rate, self.k_v = inertia, mass, g, yaw, rate, k_v
        self.kp = tuple(w * w for w in omega_n)
        self.kd = tuple(2.0 * zeta * w for w in omega_n)
        self.thrust_lo, self.thrust_hi = 0.3 * mass * g, 2.0 * mass * g

    def step(self, q, omega: Vec3, vz: float) -> tuple[float, Vec3]:
        """(collective thrust [N], body torques [N m]) for attitude q (w, x, y, z) body->NED, body rates
        omega [rad/s] and the down speed vz [m/s]."""
        w, x, y, z = q
        h = 0.5 * self.yaw
        cw, sz = math.cos(h), math.sin(h)          # q_d = (cw, 0, 0, sz); q_e = conj(q_d) q
        ew, ex, ey, ez = cw * w + sz * z, cw * x + sz * y, cw * y - sz * x, cw * z - sz * w
        if ew < 0.0:
            ex, ey, ez = -ex, -ey, -ez
        J, kp, kd = self.inertia, self.kp, self.kd
        tau = (-J[0] * (kp[0] * 2.0 * ex + kd[0] * omega[0]),
               -J[1] * (kp[1] * 2.0 * ey + kd[1] * omega[1]),
               -J[2] * (kp[2] * 2.0 * ez + kd[2] * omega[2]))
        tilt_cos = max(1.0 - 2.0 * (x * x + y * y), 0.5)
        thrust = self.mass * (self.g + self.k_v * (vz - self.rate)) / tilt_cos
        return min(max(thrust, self.thrust_lo), self.thrust_hi), tau
