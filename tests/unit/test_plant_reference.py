"""Plant.step (the unrolled fast RK4) held to the plain reference derivative dynamics.state_derivative.

The reference is integrated here with the step's own scheme: classical RK4 (or forward Euler) over
one dt, rotor speeds at the stage times from the exact lag solution (rotors.py), the quaternion
renormalised after the step. The two must agree to rounding at random states, so a wrong term on
either side shows up many orders of magnitude above the tolerance.
"""
from __future__ import annotations

import math
import random

import pytest

from quav_sitl_plant.dynamics import Plant, state_derivative
from quav_sitl_plant.vehicle import load_vehicle
from quav_sitl_plant.wrench import ExternalWrench

DT = 0.001
ONE_STEP_ABS = 1e-13     # per state component after one step (states are O(1..10))
MANY_STEPS_ABS = 1e-12   # after 200 steps under one command


def rotor_speed_at(vehicle, r0, cmd, s):
    """Exact first-order lag: cmd + (r0 - cmd) exp(-s / tau) (the command at once without lag)."""
    if vehicle.motor_tau <= 0.0:
        return tuple(cmd)
    e = math.exp(-s / vehicle.motor_tau)
    return tuple(c + (r - c) * e for r, c in zip(r0, cmd))


def reference_step(vehicle, x, r0, cmd, wrench, integrator="rk4", h=DT):
    """One step of the reference derivative with the plant's integration scheme."""
    def f(state, s):
        return state_derivative(vehicle, state, rotor_speed_at(vehicle, r0, cmd, s), cmd, wrench)[0]

    def plus(a, k, c):
        return tuple(ai + c * ki for ai, ki in zip(a, k))

    if integrator == "euler":
        y = plus(x, f(x, 0.0), h)
    else:
        k1 = f(x, 0.0)
        k2 = f(plus(x, k1, h / 2), h / 2)
        k3 = f(plus(x, k2, h / 2), h / 2)
        k4 = f(plus(x, k3, h), h)
        y = tuple(xi + h / 6 * (a + 2 * b + 2 * c + d) for xi, a, b, c, d in zip(x, k1, k2, k3, k4))
    n = math.sqrt(sum(c * c for c in y[6:10]))
    return y[:6] + tuple(c / n for c in y[6:10]) + y[10:], rotor_speed_at(vehicle, r0, cmd, h)


def random_case(rng, vehicle):
    q = [rng.gauss(0.0, 1.0) for _ in range(4)]
    n = math.sqrt(sum(c * c for c in q))
    x = ((rng.uniform(-20, 20), rng.uniform(-20, 20), rng.uniform(-30, -5))
         + tuple(rng.uniform(-5, 5) for _ in range(3))
         + tuple(c / n for c in q)
         + tuple(rng.uniform(-3, 3) for _ in range(3)))
    lo, hi = vehicle.omega_min, min(vehicle.omega_max, 1.6 * vehicle.hover_omega)
    r0 = tuple(rng.uniform(lo, hi) for _ in range(4))
    cmd = tuple(rng.uniform(lo, hi) for _ in range(4))
    return x, r0, cmd


VEHICLES = {
    "paper": {},
    "table-inertia-lag": {"inertia_set": "table", "motor_tau": 0.03},
    "asymmetric-lag": {"ixx": 0.011, "iyy": 0.017, "izz": 0.023, "motor_tau": 0.005, "mass": 1.1},
}
WRENCHES = {
    "none": ExternalWrench(),
    "paper-s4": ExternalWrench(force_world=(0.0, 0.0, 2.0), torque_euler=(0.05, 0.05, 0.05), from_release=False),
    "all-parts": ExternalWrench(force_world=(0.3, -0.4, 1.5), torque_body=(0.02, -0.01, 0.03),
                                torque_euler=(-0.04, 0.06, 0.02), from_release=False),
}


def plant_at(vehicle, x, r0, wrench, integrator):
    return Plant(vehicle, DT, integrator, position=x[0:3], velocity=x[3:6], quaternion=x[6:10],
                 body_rates=x[10:13], rotor_speeds=r0, ground=False, wrench=wrench)


def max_diff(a, b):
    return max(abs(p - q) for p, q in zip(a, b))


@pytest.mark.parametrize("integrator", ["rk4", "euler"])
@pytest.mark.parametrize("wrench", list(WRENCHES))
@pytest.mark.parametrize("vehicle", list(VEHICLES))
def test_one_step_matches_the_reference_at_random_states(vehicle, wrench, integrator):
    v = load_vehicle(overrides=VEHICLES[vehicle])
    w = WRENCHES[wrench]
    rng = random.Random(f"{vehicle}/{wrench}/{integrator}")
    for _ in range(50):
        x, r0, cmd = random_case(rng, v)
        plant = plant_at(v, x, r0, w, integrator)
        assert plant.state == pytest.approx(x, abs=1e-15)      # the plant starts where we do
        plant.step(cmd)
        ref, r1 = reference_step(v, plant_at(v, x, r0, w, integrator).state, r0, cmd, w, integrator)
        assert max_diff(plant.state, ref) < ONE_STEP_ABS, (x, r0, cmd)
        assert max_diff(plant.rotor_speeds, r1) < 1e-9


def test_a_trajectory_matches_the_reference():
    v = load_vehicle(overrides=VEHICLES["table-inertia-lag"])
    w = WRENCHES["all-parts"]
    x, r0, cmd = random_case(random.Random(7), v)
    plant = plant_at(v, x, r0, w, "rk4")
    y, r = plant.state, r0
    for _ in range(200):
        plant.step(cmd)
        y, r = reference_step(v, y, r, cmd, w)
    assert max_diff(plant.state, y) < MANY_STEPS_ABS
    assert max_diff(plant.state, x) > 0.1      # it did move


def test_the_comparison_detects_a_one_ppm_change_of_one_term():
    """The tolerance is tight: a reference with Ixx off by 1e-6 (relative) already fails it."""
    v = load_vehicle(overrides=VEHICLES["asymmetric-lag"])
    off = v.replaced(ixx=v.ixx * (1.0 + 1e-6))
    w = WRENCHES["all-parts"]
    x, r0, cmd = random_case(random.Random(3), v)
    plant = plant_at(v, x, r0, w, "rk4")
    plant.step(cmd)
    good, _ = reference_step(v, x, r0, cmd, w)
    bad, _ = reference_step(off, x, r0, cmd, w)
    assert max_diff(plant.state, good) < ONE_STEP_ABS
    assert max_diff(plant.state, bad) > 100 * ONE_STEP_ABS


def test_rotor_derivative_is_the_lag_of_the_exact_solution():
    v = load_vehicle(overrides={"motor_tau": 0.03})
    rng = random.Random(11)
    x, r0, cmd = random_case(rng, v)
    _, rotor_dot = state_derivative(v, x, r0, cmd)
    d = 1e-6
    ahead = rotor_speed_at(v, r0, cmd, d)
    behind = rotor_speed_at(v, r0, cmd, -d)
    for k in range(4):
        assert rotor_dot[k] == pytest.approx((ahead[k] - behind[k]) / (2 * d), rel=1e-6)
    assert state_derivative(load_vehicle(), x, r0, cmd)[1] is None     # no lag: no rotor state


def test_hover_is_an_equilibrium_of_the_reference():
    v = load_vehicle()
    x = (0.0, 0.0, -10.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    w = v.hover_omega
    x_dot, _ = state_derivative(v, x, (w, w, w, w))
    assert max(abs(c) for c in x_dot) < 1e-12
