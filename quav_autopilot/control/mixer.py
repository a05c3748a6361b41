"""Control allocation: (u_T, tau_b) -> rotor speeds, the inverse of the paper's eq. (5).

"+" layout: rotor 1 on +x_b, 2 on +y_b, 3 on -x_b, 4 on -y_b; rotors 1 and 3 spin clockwise.
u_T = cT sum(w_i^2), tau_x = l cT (w4^2 - w2^2), tau_y = l cT (w1^2 - w3^2),
tau_z = cQ (-w1^2 + w2^2 - w3^2 + w4^2).

When a demand needs some w_i^2 outside [w_min^2, w_max^2] the mixer gives up authority in this order,
each only as far as needed: (1) yaw torque is scaled towards zero; (2) collective thrust is shifted, by
at most COLLECTIVE_SHIFT (30 %) of the demand, so that roll and pitch torques still fit; (3) with the
collective at the nearest value in that band, roll and pitch are scaled down together; what is left is
clipped. A brief spike of attitude demand thus costs attitude authority, never the thrust that keeps the
vehicle up (dropping the collective to zero to serve a torque spike makes the vehicle fall out of
control). `saturated` tells whether any of this happened, `delivered` is the (u_T, tau_b) the limited
speeds give (the demand itself when nothing saturated). The wire command is u_i = w_i / w_max.
"""
from __future__ import annotations

from math import sqrt

Vec3 = tuple[float, float, float]
Vec4 = tuple[float, float, float, float]
COLLECTIVE_SHIFT = 0.3      # how far (fraction of the demand) the collective may move to keep roll/pitch


def allocate(c_t: float, c_q: float, arm: float, w2: Vec4) -> tuple[float, Vec3]:
    """Eq. (5): squared rotor speeds -> (u_T, tau_b)."""
    a, b, c, d = w2
    lct = arm * c_t
    return c_t * (a + b + c + d), (lct * (d - b), lct * (a - c), c_q * (-a + b - c + d))


class Mixer:
    __slots__ = ("c_t", "c_q", "arm", "w_min", "w_max", "lo", "hi", "saturated", "delivered")

    def __init__(self, c_t: float, c_q: float, arm: float, omega_min: float, omega_max: float):
        if not 0.0 <= omega_min < omega_max:
            raise ValueError("need 0 <= omega_min < omega_max")
        self.c_t, self.c_q, self.arm = c_t, c_q, arm
        self.w_min, self.w_max = omega_min, omega_max
        self.lo, self.hi = omega_min * omega_min, omega_max * omega_max
        self.saturated = False
        self.delivered: tuple[float, Vec3] = (0.0, (0.0, 0.0, 0.0))

    def squared_speeds(self, thrust: float, tau: Vec3) -> Vec4:
        """Squared rotor speeds for (u_T [N], tau_b [N m]), limited as the module docstring says."""
        w = self._limited(thrust, tau)
        self.delivered = allocate(self.c_t, self.c_q, self.arm, w) if self.saturated else (thrust, tau)
        return w

    def _limited(self, thrust: float, tau: Vec3) -> Vec4:
        ct, lct = self.c_t, self.arm * self.c_t
        A = thrust / ct           # sum of w^2
        B = tau[0] / lct          # w4^2 - w2^2
        C = tau[1] / lct          # w1^2 - w3^2
        D = tau[2] / self.c_q     # -w1^2 + w2^2 - w3^2 + w4^2
        lo, hi = self.lo, self.hi
        w = _solve(A, B, C, D)
        if min(w) >= lo and max(w) <= hi:
            self.saturated = False
            return w
        self.saturated = True
        # (1) yaw: every w_i is linear in D; find the largest fraction of D that fits
        base = _solve(A, B, C, 0.0)
        if min(base) >= lo and max(base) <= hi:
            k = 1.0
            for wi, bi in zip(w, base):
                dw = wi - bi          # the yaw part of w_i (= +-D/4)
                if wi > hi:
                    k = min(k, (hi - bi) / dw)
                elif wi < lo:
                    k = min(k, (lo - bi) / dw)
            return _clip(_solve(A, B, C, k * D), lo, hi)     # (rounding can leave w^2 just outside)
        # (2) collective: w_i = A/4 + r_i with r_i the roll/pitch part
        r = (C / 2.0, -B / 2.0, -C / 2.0, B / 2.0)
        a_lo, a_hi = 4.0 * (lo - min(r)), 4.0 * (hi - max(r))
        band_lo = max(4.0 * lo, A * (1.0 - COLLECTIVE_SHIFT))
        band_hi = min(4.0 * hi, A * (1.0 + COLLECTIVE_SHIFT))
        if band_lo > band_hi:                      # the demand itself is outside the rotors' range
            band_lo = band_hi = min(max(A, 4.0 * lo), 4.0 * hi)
        if max(a_lo, band_lo) <= min(a_hi, band_hi):
            A = min(max(A, a_lo, band_lo), a_hi, band_hi)
            return _clip(_solve(A, B, C, 0.0), lo, hi)
        # (3) collective as close as the band allows, roll and pitch scaled to what is left around it
        A = band_lo if a_lo > band_hi else band_hi
        q = A / 4.0
        k = 1.0
        for ri in r:
            if ri > 0.0:
                k = min(k, (hi - q) / ri)
            elif ri < 0.0:
                k = min(k, (q - lo) / -ri)
        k = max(k, 0.0)
        return _clip(_solve(A, B * k, C * k, 0.0), lo, hi)

    def speeds(self, thrust: float, tau: Vec3) -> Vec4:
        """Rotor speed magnitudes [rad/s]."""
        a, b, c, d = self.squared_speeds(thrust, tau)
        return (sqrt(a), sqrt(b), sqrt(c), sqrt(d))

    def commands(self, thrust: float, tau: Vec3) -> Vec4:
        """Normalised wire commands u_i = w_i / w_max in [0, 1]."""
        a, b, c, d = self.squared_speeds(thrust, tau)
        inv = 1.0 / self.w_max
        return (sqrt(a) * inv, sqrt(b) * inv, sqrt(c) * inv, sqrt(d) * inv)


def _solve(A: float, B: float, C: float, D: float) -> Vec4:
    s13 = 0.5 * (A - D)  # w1^2 + w3^2
    s24 = 0.5 * (A + D)  # w2^2 + w4^2
    return (0.5 * (s13 + C), 0.5 * (s24 - B), 0.5 * (s13 - C), 0.5 * (s24 + B))


def _clip(w: Vec4, lo: float, hi: float) -> Vec4:
    return tuple(min(max(x, lo), hi) for x in w)  # type: ignore[return-value]
