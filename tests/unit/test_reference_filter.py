"""Reference filters for the desired roll/pitch derivatives."""
import math

import pytest

from gcs_tools.offline import build_run, fly
from quav_autopilot.control.reference_filter import (AttitudeReferenceFilter, FeedforwardAttitudeReference,
                                                    ShapedAttitudeReference)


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



def _run(f, steps, u=(0.2, -0.1)):
    out = [f.update(*u) for _ in range(steps)][-1]
    return [*out[0], *out[1]]           # values and rates


@pytest.mark.parametrize("make", [
    lambda dt: AttitudeReferenceFilter("filter", dt, omega_n=60.0),
    lambda dt: ShapedAttitudeReference(dt, 300.0, 3.0, (98.0, 9.8)),     # sub-steps of exactly dt
])
def test_a_step_set_to_three_periods_covers_three_periods(make):
    """set_dt(3 dt): one update advances the reference as three updates of dt do (real time, when the
    states in between were passed over); back at dt, as before."""
    dt = 1e-3
    one, three = make(dt), make(dt)
    _run(one, 1, (0.0, 0.0)), _run(three, 1, (0.0, 0.0))
    one.set_dt(3 * dt)
    moved = 0.0
    for k in range(40):
        u = (0.3 * math.sin(0.2 * k), 0.01 * k)
        a, b = _run(one, 1, u), _run(three, 3, u)
        assert a == pytest.approx(b, rel=1e-9, abs=1e-12), k
        moved = max(moved, abs(a[0]))
    assert moved > 0.1
    one.set_dt(dt)
    for k in range(7):
        assert _run(one, 1, (0.1, 0.2)) == pytest.approx(_run(three, 1, (0.1, 0.2)), rel=1e-9, abs=1e-12)


def test_a_long_shaped_step_is_sub_stepped_and_stays_damped():
    """60 rad/s, steps of 40 ms (a 40 ms pause of the autopilot): one semi-implicit step would diverge
    (2 omega_n dt = 4.8); in sub-steps it follows what 40 steps of 1 ms do, within a few per cent."""
    fine, coarse = (ShapedAttitudeReference(1e-3, 60.0, 3.0, (98.0, 9.8)) for _ in range(2))
    _run(fine, 1, (0.0, 0.0)), _run(coarse, 1, (0.0, 0.0))
    coarse.set_dt(0.04)
    for k in range(10):
        y_f = _run(fine, 40, (0.05, 0.02))
        y_c = _run(coarse, 1, (0.05, 0.02))
        assert y_c[:2] == pytest.approx(y_f[:2], rel=0.05, abs=2e-3), k
    assert y_c[:2] == pytest.approx([0.05, 0.02], rel=0.02)      # settled on its input
