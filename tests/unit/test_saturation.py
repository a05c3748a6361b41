"""Saturation: the mixer's order of giving way, the delivered wrench, conditional integration of the ISMC
integrals, the tilt limit and the shaped attitude reference."""
import math
import random

import pytest

from quav_autopilot.control.cascade import FlightController, attitude_authority
from quav_autopilot.control.config import controller_config, load_profile
from quav_autopilot.control.mixer import COLLECTIVE_SHIFT, Mixer, allocate
from quav_autopilot.control.reference_filter import ShapedAttitudeReference
from quav_autopilot.estimation.state import VehicleState
from quav_autopilot.guidance.reference import Reference

CT, CQ, ARM, WMAX = 3.13e-5, 7.5e-7, 0.23, 1000.0
HOVER = 0.65 * 9.81


def test_reachable_demands_are_allocated_exactly_and_reported_as_delivered():
    mx = Mixer(CT, CQ, ARM, 0.0, WMAX)
    rng = random.Random(3)
    for _ in range(2000):
        thrust = rng.uniform(2.0, 20.0)
        tau = (rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(-0.01, 0.01))
        w2 = mx.squared_speeds(thrust, tau)
        if mx.saturated:
            continue
        assert mx.delivered == (thrust, tau)           # the demand itself, not a recomputation
        u, t = allocate(CT, CQ, ARM, w2)
        assert u == pytest.approx(thrust, rel=1e-12) and t == pytest.approx(tau, rel=1e-9, abs=1e-15)


def roll_pitch_reachable_in_band(thrust, tau):
    """Whether some collective within the band (and the rotors' range) fits roll and pitch with no yaw."""
    lo, hi = 0.0, WMAX ** 2
    B, C = tau[0] / (ARM * CT), tau[1] / (ARM * CT)
    r = (C / 2, -B / 2, -C / 2, B / 2)
    A = thrust / CT
    a_lo, a_hi = 4 * (lo - min(r)), 4 * (hi - max(r))
    band_lo, band_hi = max(4 * lo, A * (1 - COLLECTIVE_SHIFT)), min(4 * hi, A * (1 + COLLECTIVE_SHIFT))
    return max(a_lo, band_lo) <= min(a_hi, band_hi)


def test_unreachable_demands_keep_roll_and_pitch_exact_whenever_the_band_allows_giving_yaw_then_collective():
    mx = Mixer(CT, CQ, ARM, 0.0, WMAX)
    rng = random.Random(4)
    kept = yaw_first = collective = 0
    for _ in range(20000):
        thrust = rng.uniform(1.0, 60.0)
        tau = (rng.uniform(-2.0, 2.0), rng.uniform(-2.0, 2.0), rng.uniform(-0.3, 0.3))
        mx.squared_speeds(thrust, tau)
        if not mx.saturated:
            continue
        u, t = mx.delivered
        if roll_pitch_reachable_in_band(thrust, tau):
            kept += 1
            assert t[0] == pytest.approx(tau[0], rel=1e-9, abs=1e-12)
            assert t[1] == pytest.approx(tau[1], rel=1e-9, abs=1e-12)
            assert abs(t[2]) <= abs(tau[2]) + 1e-12 and t[2] * tau[2] >= -1e-15    # yaw only gives way
            if u == pytest.approx(thrust, rel=1e-9):
                yaw_first += 1                  # yaw alone gave way, the collective is the demand's
            else:
                collective += 1                 # then the collective moved, within the band, yaw at 0
                assert t[2] == pytest.approx(0.0, abs=1e-12)
                assert (1 - COLLECTIVE_SHIFT) * thrust - 1e-9 <= u <= (1 + COLLECTIVE_SHIFT) * thrust + 1e-9
        else:                                   # roll and pitch scaled together: their ratio is kept
            if abs(tau[0]) > 1e-3 and abs(tau[1]) > 1e-3 and abs(t[0]) > 1e-9:
                assert t[1] / t[0] == pytest.approx(tau[1] / tau[0], rel=1e-6)
    assert kept > 500 and yaw_first > 100 and collective > 100


def hover_state(t=0.0, p=(0.0, 0.0, -2.0), q=(1.0, 0.0, 0.0, 0.0), omega=(0.0, 0.0, 0.0)):
    return VehicleState(t, p, (0.0, 0.0, 0.0), q, omega)


def hold_ref(p=(0.0, 0.0, -2.0)):
    return Reference(p, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0, 0.0)


def test_a_saturated_pitch_axis_stops_integrating_while_delivered_axes_go_on():
    c = FlightController(controller_config())
    # pitched 0.3 rad nose-down and spinning nose-down: the pitch demand is far beyond the rotors
    s = hover_state(q=(math.cos(-0.15), 0.0, math.sin(-0.15), 0.0), omega=(0.0, -3.0, 0.0))
    c.step(hover_state(), hold_ref())
    before = (c.inner.i_phi, c.inner.i_theta, c.inner.i_psi, c.outer.ix, c.outer.iy, c.outer.iz)
    c.step(VehicleState(0.001, (0.0, 0.0, -2.0), (0.0, 0.0, 0.0), s.q, s.omega), hold_ref())
    assert c.mixer.saturated and abs(c.mixer.delivered[1][1]) < abs(c.tau_demand[1])
    # the pitch torque asked for was not delivered, and integrating e_theta (< 0) would ask for more
    assert c.inner.error[1] < 0.0
    assert c.inner.i_theta == before[1]                       # held
    assert c.outer.ix == before[3] and c.outer.iy == before[4]   # the tilt that acts on x, y is out of reach
    with_aw = c.inner.i_theta
    c2 = FlightController(controller_config(overrides={"mixer.anti_windup": False}))
    c2.step(hover_state(), hold_ref())
    c2.step(VehicleState(0.001, (0.0, 0.0, -2.0), (0.0, 0.0, 0.0), s.q, s.omega), hold_ref())
    assert c2.inner.i_theta == pytest.approx(c2.inner.error[1] * 0.001) and c2.inner.i_theta != with_aw


def test_without_saturation_anti_windup_changes_nothing_bit_for_bit():
    rng = random.Random(5)
    a = FlightController(controller_config())
    b = FlightController(controller_config(overrides={"mixer.anti_windup": False}))
    for k in range(300):
        s = hover_state(k * 1e-3, p=(1e-7 * math.sin(k / 40), 1e-7 * math.sin(k / 30), -2.0 + 1e-7 * math.sin(k / 20)))
        assert a.step(s, hold_ref()) == b.step(s, hold_ref())
        assert not a.mixer.saturated
    assert (a.outer.ix, a.outer.iy, a.inner.i_theta) == (b.outer.ix, b.outer.iy, b.inner.i_theta)


def test_the_tilt_limit_bounds_the_attitude_and_holds_the_horizontal_integrals():
    cfg = controller_config(overrides={"outer.max_tilt": 0.3})
    c = FlightController(cfg)
    far = hover_state(p=(-5.0, 3.0, -2.0))        # 5.8 m away: the position loop asks for a large tilt
    c.step(far, hold_ref())
    ix = c.outer.ix
    c.step(VehicleState(0.001, far.p, far.v, far.q, far.omega), hold_ref())
    assert c.outer.tilt_limited
    tilt = math.acos(math.cos(c.phi_d) * math.cos(c.theta_d))
    assert tilt == pytest.approx(0.3, abs=1e-9)
    assert c.outer.ix == ix                        # x and y integrals held while the tilt is limited
    assert c.outer.iz != 0.0 or c.outer.error[2] == 0.0


def test_shaped_reference_is_a_critically_damped_second_order_system_inside_its_limits():
    wn, dt = 40.0, 1e-3
    f = ShapedAttitudeReference(dt, wn, max_rate=10.0, max_acc=(1e6, 1e6))
    f.update(0.0, 0.0)
    y = 0.0
    for k in range(1, 400):
        (y, _), (v, _), (a, _) = f.update(0.01, 0.0)
    t = 399 * dt
    assert y == pytest.approx(0.01 * (1 - (1 + wn * t) * math.exp(-wn * t)), abs=2e-5)
    assert not f.limiting


def test_shaped_reference_respects_its_limits_and_stops_at_the_target():
    dt, A, R = 1e-3, 5.0, 1.0
    f = ShapedAttitudeReference(dt, 60.0, max_rate=R, max_acc=(A, 2 * A))
    f.update(0.0, 0.0)
    ys, vs, acc = [0.0], [0.0], []
    for _ in range(3000):
        (y, _), (v, _), (a, _) = f.update(0.5, 0.0)
        assert abs(a) <= A + 1e-12 and abs(v) <= R + A * dt
        assert y == pytest.approx(ys[-1] + v * dt, abs=1e-15)    # consistent (y, v) from step to step
        ys.append(y)
        vs.append(v)
        acc.append(a)
    assert max(ys) <= 0.5 * 1.01          # overshoot below 1 % of the step (the rate loop lags by 1/(2 wn))
    assert ys[-1] == pytest.approx(0.5, abs=1e-6)
    # the time-optimal rest-to-rest move of 0.5 rad at A takes 2 sqrt(0.5 / A) = 0.63 s; the shaper's
    # square-root law with its linear end stays within 40 % of it
    t_reach = next(i for i, y in enumerate(ys) if y > 0.495) * dt
    assert 0.63 <= t_reach < 0.9


def test_shaped_limits_are_the_hover_authority_of_each_axis():
    cfg = controller_config(overrides={"model.inertia": "as-simulated", "reference_filter.kind": "shaped"})
    roll, pitch = attitude_authority(cfg, 1.0)
    assert roll == pytest.approx(0.5 * 0.23 * 0.65 * 9.81 / 7.5e-3)
    assert pitch == pytest.approx(roll / 10.0)


def test_default_profile_survives_a_sideways_step_that_loses_the_paper_gains():
    from gcs_tools.offline import build_run, fly
    from quav_sitl_plant.scenario import Scenario
    from quav_sitl_plant.wrench import ExternalWrench

    push = Scenario("push", "", "paper", None, ExternalWrench(force_world=(0.1, 0.0, 0.0)),
                    {"estimator.feedback": True})
    paper = fly(build_run(push, controller_overrides=load_profile("paper")), duration=3.0)
    default = fly(build_run(push, controller_overrides=load_profile("default")), duration=3.0)
    assert paper["peak"]["pos"][0] > 1.0
    assert default["peak"]["pos"][0] < 0.005 and default["after_2s_peak"]["pos"][0] < 0.002
