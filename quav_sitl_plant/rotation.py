"""R(q)^T v: a world (NED) vector seen in the body frame (FRD), for a unit quaternion (w, x, y, z) body→NED;
and R(q) v, back.

One expression shared by the accelerometer, the magnetometer, the body-frame odometry velocity and
the plant's truth; written out in plain floats because it runs on every physics step.
"""
from __future__ import annotations

__all__ = ["to_body", "to_world"]


def to_body(w: float, x: float, y: float, z: float, a: float, b: float, c: float) -> tuple[float, float, float]:
    """R(q)^T (a, b, c) for the unit quaternion q = (w, x, y, z) body→NED."""
    return ((1.0 - 2.0 * (y * y + z * z)) * a + 2.0 * (x * y + w * z) * b + 2.0 * (x * z - w * y) * c,
            2.0 * (x * y - w * z) * a + (1.0 - 2.0 * (x * x + z * z)) * b + 2.0 * (y * z + w * x) * c,
            2.0 * (x * z + w * y) * a + 2.0 * (y * z - w * x) * b + (1.0 - 2.0 * (x * x + y * y)) * c)


def to_world(w: float, x: float, y: float, z: float, a: float, b: float, c: float) -> tuple[float, float, float]:
    """R(q) (a, b, c): a body (FRD) vector in the world frame (NED)."""
    return ((1.0 - 2.0 * (y * y + z * z)) * a + 2.0 * (x * y - w * z) * b + 2.0 * (x * z + w * y) * c,
            2.0 * (x * y + w * z) * a + (1.0 - 2.0 * (x * x + z * z)) * b + 2.0 * (y * z - w * x) * c,
            2.0 * (x * z - w * y) * a + 2.0 * (y * z + w * x) * b + (1.0 - 2.0 * (x * x + y * y)) * c)
