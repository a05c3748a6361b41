"""The reference a guidance law hands to the controller at one instant."""
from __future__ import annotations

from dataclasses import dataclass

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class Reference:
    """Desired flat outputs at time t (world NED, SI units).

    p [m], v [m/s], a [m/s^2], j [m/s^3]; yaw [rad] (unwrapped: may leave (-pi, pi]),
    yaw_rate [rad/s], yaw_acc [rad/s^2]; segment: index of the mission item in force
    (-1 before the first, len(items) after the last).
    """

    p: Vec3
    v: Vec3
    a: Vec3
    j: Vec3
    yaw: float
    yaw_rate: float
    yaw_acc: float
    segment: int = 0
