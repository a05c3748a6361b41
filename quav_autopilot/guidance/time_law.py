"""The paper's seventh-order rest-to-rest time law (section III-1).

s(tau) = 35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7, tau = (t - t0) / T, goes from 0 to 1 with its
first three derivatives zero at both ends, so velocity, acceleration and jerk of any path driven by
it start and end at zero (snap jumps at the ends). Outside [t0, t0 + T] s is clamped (0 before,
1 after) and its derivatives are 0.
"""
from __future__ import annotations

#: max ds/dtau, reached at tau = 1/2 (so max ds/dt = S_DOT_PEAK / T).
S_DOT_PEAK = 2.1875


def septic(tau: float) -> tuple[float, float, float, float]:
    """s and its first three derivatives with respect to tau (dimensionless), clamped outside [0, 1]."""
    if tau <= 0.0:
        return 0.0, 0.0, 0.0, 0.0
    if tau >= 1.0:
        return 1.0, 0.0, 0.0, 0.0
    r = 1.0 - tau
    t2 = tau * tau
    if tau <= 0.5:
        s = t2 * t2 * (35.0 + tau * (-84.0 + tau * (70.0 - 20.0 * tau)))
    else:  # s(tau) = 1 - s(1 - tau): exact near the end, where the direct form loses ~1e-14
        r2 = r * r
        s = 1.0 - r2 * r2 * (35.0 + r * (-84.0 + r * (70.0 - 20.0 * r)))
    ds = 140.0 * t2 * tau * r * r * r
    dds = 420.0 * t2 * r * r * (1.0 - 2.0 * tau)
    ddds = 840.0 * tau * r * (1.0 + 5.0 * tau * (tau - 1.0))
    return s, ds, dds, ddds


def time_law(t: float, t0: float, duration: float) -> tuple[float, float, float, float]:
    """s, ds/dt [1/s], d2s/dt2 [1/s^2], d3s/dt3 [1/s^3] at time t [s].

    The law starts at t0 [s] and lasts duration [s] (> 0).
    """
    k = 1.0 / duration
    s, ds, dds, ddds = septic((t - t0) * k)
    return s, ds * k, dds * k * k, ddds * k * k * k
