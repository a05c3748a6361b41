"""The momentum-based estimator: first- and second-order responses, and the C^T bias of the paper's form."""
import math

import pytest

from quav_autopilot.control.euler_model import euler_from_quaternion, euler_rates
from quav_autopilot.control.wrench_estimator import WrenchEstimator, chain_gains
from quav_sitl_plant.dynamics import Plant
from quav_sitl_plant.vehicle import load_vehicle

M, G = 0.65, 9.81
INERTIA = (7.5e-3, 7.5e-2, 1.3e-2)


def hold_against(est, wrench_f, wrench_tau, steps):
    """The vehicle held at rest by its own thrust and torque against a constant external wrench."""
    out = []
    for _ in range(steps):
        f, tau = est.estimate((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        out.append((f, tau))
        est.integrate(M * G + wrench_f, (-wrench_tau[0], -wrench_tau[1], -wrench_tau[2]))
    return out


def test_chain_gains_products():
    assert chain_gains((100.0,)) == (100.0,)
    k = chain_gains((400.0, 40.0))
    assert k[1] == 40.0 and k[0] * k[1] == pytest.approx(400.0)
    k = chain_gains((6.0, 11.0, 6.0))   # (s+1)(s+2)(s+3)
    assert k[2] == 6.0 and k[1] * k[2] == pytest.approx(11.0) and k[0] * k[1] * k[2] == pytest.approx(6.0)
    with pytest.raises(ValueError):
        chain_gains((100.0, -1.0))


def test_first_order_step_response_has_time_constant_one_over_c0():
    dt, c0 = 1e-4, 100.0
    est = WrenchEstimator(M, INERTIA, G, dt, (c0,))
    out = hold_against(est, 2.0, (0.05, -0.03, 0.02), 1001)
    for k in (100, 300, 1000):                      # t = 1/c0, 3/c0, 10/c0
        t = k * dt
        want = 1.0 - math.exp(-c0 * t)
        f, tau = out[k]
        assert f[2] / 2.0 == pytest.approx(want, abs=6e-3)
        assert tau[0] / 0.05 == pytest.approx(want, abs=6e-3)
        assert tau[1] / -0.03 == pytest.approx(want, abs=6e-3)
        assert abs(f[0]) < 1e-12 and abs(f[1]) < 1e-12


@pytest.mark.parametrize("coefficients", [(50.0,), (900.0, 42.0)])
def test_force_scale_speeds_up_the_force_channel_only(coefficients):
    """force_scale k: the force channel responds as G(s/k) (k times faster), the torque channel as G(s)."""
    dt, k, n = 1e-4, 2.0, 1201
    base = hold_against(WrenchEstimator(M, INERTIA, G, dt, coefficients), 2.0, (0.05, -0.03, 0.02), 2 * n)
    fast = hold_against(WrenchEstimator(M, INERTIA, G, dt, coefficients, force_scale=k), 2.0,
                        (0.05, -0.03, 0.02), n)
    for i in range(0, n, 2):
        # G(s/k): the response at t is the base response at k t (same discretisation, to its error)
        assert fast[i][0][2] == pytest.approx(base[int(k * i)][0][2], abs=2e-2)
    assert [o[1] for o in fast] == [o[1] for o in base[:n]]         # torque: the same filter, bit for bit
    assert fast[100][0][2] > base[100][0][2] + 0.1                   # and the force is really faster
    with pytest.raises(ValueError):
        WrenchEstimator(M, INERTIA, G, dt, coefficients, force_scale=0.0)


def test_second_order_step_response():
    dt, wn, zeta = 1e-4, 60.0, 0.7
    est = WrenchEstimator(M, INERTIA, G, dt, (wn * wn, 2.0 * zeta * wn))
    out = hold_against(est, 2.0, (0.05, 0.0, 0.0), 2001)
    wd = wn * math.sqrt(1 - zeta * zeta)
    phase = math.acos(zeta)
    peak = 0.0
    for k in range(0, 2001, 50):
        t = k * dt
        want = 1.0 - math.exp(-zeta * wn * t) * math.sin(wd * t + phase) / math.sqrt(1 - zeta * zeta)
        assert out[k][0][2] / 2.0 == pytest.approx(want, abs=1e-2)
        peak = max(peak, out[k][0][2] / 2.0)
    assert peak > 1.03            # a second-order response overshoots; a first-order one would not


def _tumbling_plant():
    veh = load_vehicle(inertia="as-simulated")
    # no thrust: free fall and torque-free tumbling; the true external wrench is zero
    return Plant(veh, 1e-3, position=(0.0, 0.0, -100.0), body_rates=(1.0, 0.6, -0.8), ground=False), veh


@pytest.mark.parametrize("model, biased", [("corrected", False), ("paper", True)])
def test_torque_model_bias_on_a_tumbling_body(model, biased):
    plant, veh = _tumbling_plant()
    est = WrenchEstimator(veh.mass, veh.inertia, veh.g, 1e-3, (100.0,), torque_model=model)
    worst = 0.0
    for k in range(1000):
        eta = euler_from_quaternion(*plant.quaternion)
        w = plant.body_rates
        f, tau = est.estimate(plant.velocity, eta, euler_rates(eta[0], eta[1], *w), w)
        est.integrate(0.0, (0.0, 0.0, 0.0))
        plant.step((0.0, 0.0, 0.0, 0.0))
        if k > 100:
            worst = max(worst, max(abs(x) for x in tau))
            assert max(abs(x) for x in f) < 1e-6
    if biased:
        assert worst > 1e-3        # the paper's C^T form sees a torque that is not there
    else:
        assert worst < 1e-6         # trapezoidal model rate: ~5e-8 N m on this tumble
