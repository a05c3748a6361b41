"""A jump in the ODOMETRY position: a sample farther from where the last accepted one predicts the
vehicle to be than the vehicle can have moved (a motion-capture system that swapped markers, a
position fault, garbage values that are finite and in range).

Prediction from the last accepted sample (t_a, p_a, v_a): p_a + v_a·dt, dt = t − t_a. The sample is
refused when it lies farther from it than r = gate + ½·A_MAX·min(dt, DT_CAP)²: `gate` (FS_ODOM_GATE) is
what the source may be off by between two samples, the second term what an unknown acceleration of up
to A_MAX adds while samples are refused (capped: r ≤ gate + 3.75 m). After a refusal a sample is taken
again only when it is, besides, within `gate` of the sample received just before it, so the source is
consistent again: random positions, which the grown radius might let through once, pass both tests with
negligible probability. A refused sample is not a state: the estimate ages, and the state-loss failsafe
(FS_STATE_TO, FS_STATE_ACT, runtime/failsafe.py) takes over if refusals last.

PX4's EKF2 gates an external-vision position by its innovation in standard deviations (EKF2_EVP_GATE)
and, after a timeout, resets to it; here there is no filter covariance, and no reset: a source that
jumped for good stays refused (the vehicle descends on what is left), which is safer than flying to
where a broken source says the vehicle is.
"""
from __future__ import annotations

A_MAX = 30.0        # m/s^2: three g, beyond what the vehicle's rotors can give it sideways
DT_CAP = 0.5        # s: the radius grows no further after this long without an accepted sample


class PositionGate:
    """See the module doc. gate [m] > 0."""

    __slots__ = ("gate", "refusing", "_t", "_p", "_v", "_last")

    def __init__(self, gate: float):
        if not gate > 0.0:
            raise ValueError(f"position gate must be > 0 m, got {gate!r}")
        self.gate = gate
        self.refusing = False       # the last sample was refused (the owner counts them: source_stats.jumped)
        self._t = 0.0
        self._p = self._v = None    # the last accepted sample's position and velocity
        self._last = None           # the position of the sample received just before

    def update(self, t: float, p: tuple, v: tuple) -> bool:
        """A sample at t [s], position p [m], velocity v [m/s] (finite): True when it may be used."""
        last, self._last = self._last, p
        pa = self._p
        if pa is not None:
            dt = t - self._t
            va = self._v
            ex = p[0] - pa[0] - va[0] * dt
            ey = p[1] - pa[1] - va[1] * dt
            ez = p[2] - pa[2] - va[2] * dt
            h = dt if dt < DT_CAP else DT_CAP
            r = self.gate + 0.5 * A_MAX * h * h
            ok = ex * ex + ey * ey + ez * ez <= r * r
            if ok and self.refusing:
                dx, dy, dz = p[0] - last[0], p[1] - last[1], p[2] - last[2]
                ok = dx * dx + dy * dy + dz * dz <= self.gate * self.gate
            if not ok:
                self.refusing = True
                return False
        self._t, self._p, self._v = t, p, v
        self.refusing = False
        return True
