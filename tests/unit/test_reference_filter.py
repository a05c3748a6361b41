"""Reference filters for the desired roll/pitch derivatives."""
import math

import pytest

from gcs_tools.offline import build_run, fly
from quav_autopilot.control.reference_filter import AttitudeReferenceFilter, FeedforwardAttitudeReference


def test_second_order_filter_matches_the_analytic_step_response():
    wn, dt = 300.0, 1e-3
    f = AttitudeReferenceFilter("filter", dt, wn, 1.0)
    f.update(0.0, 0.0)
    for k in range(1, 40):
        (y, _), (v, _), (a, _) = f.update(1.0, -2.0)
        t = k * dt
        e = math.exp(-wn * t)
        assert y == pytest.approx(1 - (1 + wn * t) * e, abs=1e-12)
        assert v == pytest.approx(wn * wn * t * e, rel=1e-9, abs=1e-12)
        assert a == pytest.approx(wn * wn * (1 - wn * t) * e, rel=1e-9, abs=1e-9)


def test_backward_differences():
    f = AttitudeReferenceFilter("difference", 1e-3)
    f.update(0.0, 0.0)
    f.update(1e-3, 0.0)
    (y, _), (v, _), (a, _) = f.update(3e-3, 0.0)
    assert (y, v, a) == pytest.approx((3e-3, 2.0, 1000.0))


def test_feedforward_rates_follow_the_planned_jerk():
    """With no feedback (phi_d equal to the feedforward attitude) the rate is the chain rule along j_d."""
    m, g, dt = 0.65, 9.81, 1e-3
    ff = FeedforwardAttitudeReference(dt, m, g, 300.0, 1.0)
    a, j = (0.0, 0.3, 0.0), (0.0, 0.2, 0.0)
    phi = math.asin(0.3 / math.hypot(0.3, g))
    _, rates, _ = ff.update(phi, 0.0, a, j, 0.0, 0.0, (0.0, 0.0, 0.0))
    dphi = (g / (0.3 ** 2 + g ** 2)) * 0.2        # d/dt asin(ay / sqrt(ay^2 + g^2))
    assert rates[0] == pytest.approx(dphi, rel=1e-5)


@pytest.mark.parametrize("kind", ["feedforward", "filter"])
def test_other_reference_kinds_fly_the_first_helix(kind):
    s = fly(build_run("S1", controller_overrides={"reference_filter.kind": kind}), duration=20.0)
    assert max(s["peak"]["pos"]) < 1e-4
