"""An inertially aided state from a coarse absolute source: HIL_SENSOR propagates, HIL_STATE_QUATERNION
corrects (state source "ground_truth_imu"). Pure numbers, no I/O.

HIL_STATE_QUATERNION resolves position to 1e-7 deg (1.1 cm north) and 1 mm in altitude, velocity to
1 cm/s, and comes at 200 Hz: the paper's cascade, fed with it directly, shakes itself apart. Here every
HIL_SENSOR sample (1 kHz, float32 specific force and body rates) propagates attitude (gyro), velocity
(specific force rotated to NED, plus gravity) and position; every step also pulls p and v towards the
latest absolute measurement carried forward to the step's time (p_m + v_m (t - t_m)), with gains per
second `k_p`, `k_v` (time constants 1/k). The correction is spread over every step, so the quantised
measurement never shows up as a step. Attitude is reset to the measured one whenever one arrives
(float32 quaternion: already fine).
"""
from __future__ import annotations

import math

from .state import VehicleState

Vec3 = tuple[float, float, float]


def _rotate(q, v: Vec3) -> Vec3:
    """Body -> NED with the unit quaternion q = (w, x, y, z)."""
    w, x, y, z = q
    vx, vy, vz = v
    # t = 2 q_vec x v ; v' = v + w t + q_vec x t
    tx, ty, tz = 2.0 * (y * vz - z * vy), 2.0 * (z * vx - x * vz), 2.0 * (x * vy - y * vx)
    return (vx + w * tx + (y * tz - z * ty), vy + w * ty + (z * tx - x * tz), vz + w * tz + (x * ty - y * tx))


def _integrate(q, w: Vec3, dt: float):
    """q advanced by the body rates w over dt (exact for constant w)."""
    wx, wy, wz = w
    n = math.sqrt(wx * wx + wy * wy + wz * wz)
    if n * dt < 1e-12:
        return q
    h = 0.5 * n * dt
    s = math.sin(h) / n
    dw, dx, dy, dz = math.cos(h), wx * s, wy * s, wz * s
    a, b, c, d = q
    out = (a * dw - b * dx - c * dy - d * dz, a * dx + b * dw + c * dz - d * dy,
           a * dy - b * dz + c * dw + d * dx, a * dz + b * dy - c * dx + d * dw)
    k = 1.0 / math.sqrt(sum(x * x for x in out))
    return tuple(x * k for x in out)


class InertialAided:
    __slots__ = ("k_p", "k_v", "g", "_p", "_v", "_q", "_t", "_m")

    def __init__(self, k_p: float = 1.4, k_v: float = 1.0, g: float = 9.81):
        self.k_p, self.k_v, self.g = k_p, k_v, g
        self._p = self._v = self._q = self._t = None
        self._m: VehicleState | None = None          # the latest absolute measurement

    def absolute(self, s: VehicleState) -> None:
        """A coarse absolute state (p, v, q, omega at s.t)."""
        if self._p is None or s.t < (self._t or 0.0) - 0.5:
            self._p, self._v, self._q, self._t = s.p, s.v, s.q, s.t      # start (or restart) from it
        else:
            self._q = s.q
        self._m = s

    @property
    def fix_t(self) -> float | None:
        """Time of the latest absolute measurement (how fresh the estimate really is), None before one."""
        return None if self._m is None else self._m.t

    def imu(self, t: float, f_body: Vec3, gyro: Vec3) -> VehicleState | None:
        """One IMU sample at t (specific force [m/s^2], body rates [rad/s]); the state, once started. A
        non-finite sample gives None and leaves the estimate as it was (callers bound the range too)."""
        if self._p is None or not math.isfinite(f_body[0] + f_body[1] + f_body[2] + gyro[0] + gyro[1] + gyro[2]):
            return None                          # not started, or a non-finite sample (never integrated)
        dt = t - self._t
        if dt <= 0.0 or dt > 0.1:                # a repeat, or a gap: restart from the measurement
            m = self._m
            self._p, self._v, self._q, self._t = m.p, m.v, m.q, t
            return VehicleState(t, self._p, self._v, self._q, gyro)
        q = _integrate(self._q, gyro, dt)
        ax, ay, az = _rotate(q, f_body)
        az += self.g
        (px, py, pz), (vx, vy, vz) = self._p, self._v
        px += dt * (vx + 0.5 * dt * ax)
        py += dt * (vy + 0.5 * dt * ay)
        pz += dt * (vz + 0.5 * dt * az)
        vx, vy, vz = vx + dt * ax, vy + dt * ay, vz + dt * az
        m = self._m
        kp, kv = min(1.0, self.k_p * dt), self.k_v * dt
        ex, ey, ez = m.p[0] - px, m.p[1] - py, m.p[2] - pz
        px += kp * ex
        py += kp * ey
        pz += kp * ez
        vx += kv * ex
        vy += kv * ey
        vz += kv * ez
        self._p, self._v, self._q, self._t = (px, py, pz), (vx, vy, vz), q, t
        return VehicleState(t, self._p, self._v, q, gyro)
