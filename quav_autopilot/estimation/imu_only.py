"""What is left when the state source is gone: attitude from the IMU, height and climb rate from the
barometer. Pure numbers, no I/O; used by the state-loss failsafe (runtime/failsafe.py).

`AttitudeFilter` is a complementary filter (Mahony's, proportional only): the gyro propagates the
attitude, and while the specific force is close to 1 g (the vehicle not accelerating) its direction
pulls roll and pitch towards "the accelerometer's down" with gain `k_acc` [1/s]. Yaw is gyro only (the
magnetometer is not used). Both start from the last good state, so there is nothing to converge.

`BaroVertical` is a second-order complementary filter on the NED down axis: the IMU's vertical
acceleration (specific force rotated by the filter's attitude, plus g) propagates (z, vz), the barometer's
pressure altitude corrects it (gains 2w and w^2: critically damped at `omega` [rad/s]). The barometer's
offset is taken at the start so that z continues from the last good state (only changes are used).
Without a barometer sample the filter dead-reckons on the accelerometer.
"""
from __future__ import annotations

import math

from .inertial import _integrate, _rotate

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

MAX_DT = 0.05          # s: a longer gap between samples is integrated as this long (no leap)


class AttitudeFilter:
    __slots__ = ("q", "t", "k_acc", "g", "gate")

    def __init__(self, q0: Quat, t0: float, k_acc: float = 0.5, g: float = 9.81, gate: float = 0.1):
        self.q, self.t = tuple(q0), t0
        self.k_acc, self.g, self.gate = k_acc, g, gate

    def update(self, t: float, gyro: Vec3, accel: Vec3 | None) -> Quat:
        """The attitude at t from body rates [rad/s] and the specific force [m/s^2] (None: gyro only)."""
        dt = min(t - self.t, MAX_DT)
        if dt <= 0.0:
            return self.q
        self.t = t
        wx, wy, wz = gyro
        if accel is not None:
            fx, fy, fz = accel
            n = math.sqrt(fx * fx + fy * fy + fz * fz)
            if abs(n - self.g) < self.gate * self.g:
                w, x, y, z = self.q
                # estimated world-down in the body, R^T e3, against the measured one, -f / |f|
                dx, dy, dz = 2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)
                ax, ay, az = -fx / n, -fy / n, -fz / n
                k = self.k_acc
                wx += k * (ay * dz - az * dy)
                wy += k * (az * dx - ax * dz)
                wz += k * (ax * dy - ay * dx)
        self.q = _integrate(self.q, (wx, wy, wz), dt)
        return self.q


class BaroVertical:
    __slots__ = ("z", "vz", "t", "offset", "alt", "k1", "k2", "g")

    def __init__(self, z0: float, vz0: float, baro_alt0: float | None, t0: float, omega: float = 2.0,
                 g: float = 9.81):
        self.z, self.vz, self.t = z0, vz0, t0
        self.offset = None if baro_alt0 is None else baro_alt0 + z0     # z = offset - altitude
        self.alt = baro_alt0
        self.k1, self.k2, self.g = 2.0 * omega, omega * omega, g

    def update(self, t: float, q: Quat, accel: Vec3 | None, baro_alt: float | None) -> tuple[float, float]:
        """(z, vz) NED at t, from the attitude q, the specific force (None: none) and the pressure
        altitude [m AMSL] (None: no new one this sample)."""
        dt = min(t - self.t, MAX_DT)
        if dt <= 0.0:
            return self.z, self.vz
        self.t = t
        a = (_rotate(q, accel)[2] + self.g) if accel is not None else 0.0
        if baro_alt is not None and math.isfinite(baro_alt):
            if self.offset is None:
                self.offset = baro_alt + self.z
            self.alt = baro_alt
        # the latest barometer sample corrects every step (held between its 50 Hz samples)
        e = 0.0 if self.alt is None else self.offset - self.alt - self.z
        self.z += dt * (self.vz + 0.5 * dt * a) + self.k1 * dt * e
        self.vz += dt * a + self.k2 * dt * e
        return self.z, self.vz
