"""The IMU-aided state (estimation/inertial.py): exact IMU + quantised absolute fixes."""
import math

import pytest

from quav_autopilot.estimation.inertial import InertialAided, _integrate, _rotate
from quav_autopilot.estimation.state import VehicleState

G = 9.81


def test_rotation_and_gyro_integration():
    yaw90 = (math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4))
    assert _rotate(yaw90, (1.0, 0.0, 0.0)) == pytest.approx((0.0, 1.0, 0.0), abs=1e-12)
    q = (1.0, 0.0, 0.0, 0.0)
    for _ in range(1000):                      # 1 s at 1 kHz of pi/2 rad/s about z
        q = _integrate(q, (0.0, 0.0, math.pi / 2), 1e-3)
    assert q == pytest.approx(yaw90, abs=1e-9)


def quantised(v: float, step: float) -> float:
    return round(v / step) * step


def test_smooth_and_close_through_a_quantised_fix():
    """A vehicle accelerating gently north: fixes quantised to 1.1 cm / 1 cm/s at 200 Hz, IMU exact at
    1 kHz. The estimate stays within a quantum of the truth and moves without steps."""
    est = InertialAided()
    q = (1.0, 0.0, 0.0, 0.0)
    a = 0.02                                  # m/s^2 north
    worst_err, worst_jump, prev = 0.0, 0.0, None
    for k in range(0, 20001):
        t = k * 1e-3
        p, v = 0.5 * a * t * t, a * t
        if k % 5 == 0:
            est.absolute(VehicleState(t, (quantised(p, 0.0111), 0.0, -2.0), (quantised(v, 0.01), 0.0, 0.0), q,
                                      (0.0, 0.0, 0.0)))
        s = est.imu(t, (a, 0.0, -G), (0.0, 0.0, 0.0))
        if k > 5000:
            worst_err = max(worst_err, abs(s.p[0] - p))
        if prev is not None:
            # beyond the exact motion (v dt) a step moves the estimate by micrometres at most
            worst_jump = max(worst_jump, abs(s.p[0] - prev - s.v[0] * 1e-3))
        prev = s.p[0]
    assert worst_err < 0.0111                 # within one quantum (the fix's own resolution)
    assert worst_jump < 2e-5


def test_a_gap_restarts_from_the_fix():
    est = InertialAided()
    q = (1.0, 0.0, 0.0, 0.0)
    assert est.imu(0.0, (0.0, 0.0, -G), (0.0, 0.0, 0.0)) is None       # nothing before the first fix
    est.absolute(VehicleState(0.0, (1.0, 2.0, -3.0), (0.0, 0.0, 0.0), q, (0.0, 0.0, 0.0)))
    s = est.imu(0.001, (0.0, 0.0, -G), (0.0, 0.0, 0.0))
    assert s.p == pytest.approx((1.0, 2.0, -3.0))
    est.absolute(VehicleState(5.0, (4.0, 5.0, -6.0), (0.0, 0.0, 0.0), q, (0.0, 0.0, 0.0)))
    s = est.imu(5.0, (0.0, 0.0, -G), (0.0, 0.0, 0.0))                  # 5 s later: restart
    assert s.p == (4.0, 5.0, -6.0)


def test_a_non_finite_imu_sample_is_not_integrated():
    """math.sin(inf) used to raise out of _integrate; NaN used to poison the estimate for good."""
    est = InertialAided()
    q = (1.0, 0.0, 0.0, 0.0)
    est.absolute(VehicleState(0.0, (1.0, 2.0, -3.0), (0.0, 0.0, 0.0), q, (0.0, 0.0, 0.0)))
    good = est.imu(0.001, (0.0, 0.0, -G), (0.0, 0.0, 0.0))
    for f, w in (((0.0, 0.0, -G), (math.inf, 0.0, 0.0)), ((math.nan, 0.0, -G), (0.0, 0.0, 0.0))):
        assert est.imu(0.002, f, w) is None
    s = est.imu(0.002, (0.0, 0.0, -G), (0.0, 0.0, 0.0))
    assert s.is_finite() and s.p == pytest.approx(good.p, abs=1e-6)
