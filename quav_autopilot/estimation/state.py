"""The vehicle state as the controller consumes it, whatever produced it (mocap, truth, an EKF)."""
from __future__ import annotations

from dataclasses import dataclass
from math import isfinite

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class VehicleState:
    """One state estimate: t [s] (the run's clock), p [m] and v [m/s] in world NED,
    q (w, x, y, z) body->NED, omega body rates [rad/s] (FRD)."""

    t: float
    p: Vec3
    v: Vec3
    q: tuple[float, float, float, float]
    omega: Vec3

    def is_finite(self) -> bool:
        # a sum is finite only if every term is (NaN and inf propagate; overflow errs on the safe side)
        p, v, q, w = self.p, self.v, self.q, self.omega
        return isfinite(self.t + p[0] + p[1] + p[2] + v[0] + v[1] + v[2] + q[0] + q[1] + q[2] + q[3]
                        + w[0] + w[1] + w[2])

