"""The control laws against the paper's equations, on the autopilot's own Euler model."""
import math
import random

import pytest

from quav_autopilot.control.euler_model import (body_rates, euler_from_quaternion, euler_rates,
                                                qdot_times, quaternion_from_euler, qt_times, solve_qt)
from quav_autopilot.control.ismc import InnerISMC, OuterISMC, SlidingGains
from quav_autopilot.control.mixer import Mixer, allocate

INERTIA = (7.5e-3, 7.5e-2, 1.3e-2)
INNER = SlidingGains((1.0, 1.0, 1.0), (5.0, 5.0, 5.0), (220.0, 200.0, 250.0), (100.0, 100.0, 100.0))


def euler_accel(eta, eta_dot, tau_b, tau_e=(0.0, 0.0, 0.0), inertia=INERTIA):
    """eta_dd from M eta_dd = -C eta_dot + Q^T tau_b + tau_e, built from explicit matrices."""
    phi, theta, _ = eta
    sp, cp, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    Q = [[1, 0, -st], [0, cp, ct * sp], [0, -sp, ct * cp]]
    I = [[inertia[0], 0, 0], [0, inertia[1], 0], [0, 0, inertia[2]]]
    mm = lambda A, B: [[sum(A[i][k] * B[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
    tr = lambda A: [list(r) for r in zip(*A)]
    mv = lambda A, v: [sum(A[i][k] * v[k] for k in range(3)) for i in range(3)]
    M = mm(mm(tr(Q), I), Q)
    w = mv(Q, eta_dot)
    Iw = mv(I, w)
    cross = [w[1] * Iw[2] - w[2] * Iw[1], w[2] * Iw[0] - w[0] * Iw[2], w[0] * Iw[1] - w[1] * Iw[0]]
    Cd = [a + b for a, b in zip(mv(tr(Q), mv(I, qdot_times(phi, theta, eta_dot[0], eta_dot[1], *eta_dot))),
                                mv(tr(Q), cross))]
    rhs = [-Cd[i] + mv(tr(Q), tau_b)[i] + tau_e[i] for i in range(3)]
    # solve M x = rhs (Cramer)
    det = lambda A: (A[0][0] * (A[1][1] * A[2][2] - A[1][2] * A[2][1]) - A[0][1] * (A[1][0] * A[2][2] - A[1][2] * A[2][0])
                     + A[0][2] * (A[1][0] * A[2][1] - A[1][1] * A[2][0]))
    d = det(M)
    out = []
    for c in range(3):
        Mc = [row[:] for row in M]
        for r in range(3):
            Mc[r][c] = rhs[r]
        out.append(det(Mc) / d)
    return out


def test_euler_rates_roundtrip_and_quaternion():
    rng = random.Random(3)
    for _ in range(50):
        eta = (rng.uniform(-1, 1), rng.uniform(-1.2, 1.2), rng.uniform(-3, 3))
        assert euler_from_quaternion(*quaternion_from_euler(*eta)) == pytest.approx(eta, abs=1e-12)
        rates = tuple(rng.uniform(-2, 2) for _ in range(3))
        w = body_rates(eta[0], eta[1], *rates)
        assert euler_rates(eta[0], eta[1], *w) == pytest.approx(rates, abs=1e-12)
        g = tuple(rng.uniform(-1, 1) for _ in range(3))
        assert qt_times(eta[0], eta[1], *solve_qt(eta[0], eta[1], *g)) == pytest.approx(g, abs=1e-12)


def test_inner_law_gives_the_reaching_dynamics_on_the_euler_model():
    """Applying tau_b of eq. (16) to the Euler model gives sigma_dot = -l1 tanh(sigma) - l2 sigma (eq. 14)."""
    rng = random.Random(7)
    for _ in range(20):
        law = InnerISMC(INNER, INERTIA, dt=1e-3)
        eta = (rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-3, 3))
        eta_dot = tuple(rng.uniform(-1, 1) for _ in range(3))
        eta_d = tuple(e + rng.uniform(-0.01, 0.01) for e in eta)
        eta_dot_d = tuple(rng.uniform(-1, 1) for _ in range(3))
        eta_dd_d = tuple(rng.uniform(-1, 1) for _ in range(3))
        tau_e = tuple(rng.uniform(-0.05, 0.05) for _ in range(3))
        omega = body_rates(eta[0], eta[1], *eta_dot)
        tau = law.update(eta, eta_dot, omega, eta_d, eta_dot_d, eta_dd_d, tau_hat=tau_e)
        acc = euler_accel(eta, eta_dot, tau, tau_e)
        e, ed, s = law.error, law.error_rate, law.sigma
        for i in range(3):
            sigma_dot = (acc[i] - eta_dd_d[i]) + INNER.k1[i] * ed[i] + INNER.k2[i] * e[i]
            want = -INNER.lambda1[i] * math.tanh(s[i]) - INNER.lambda2[i] * s[i]
            assert sigma_dot == pytest.approx(want, rel=1e-9, abs=1e-9)


def test_inner_law_without_compensation_leaves_m_inverse_tau_e_in_sigma_dot():
    """With tau_hat = 0 the unmatched generalised torque shows up as sigma_dot - reaching = M^-1 tau_e."""
    law = InnerISMC(INNER, INERTIA, dt=1e-3)
    eta, eta_dot, tau_e = (0.2, -0.1, 1.0), (0.1, 0.2, -0.3), (0.05, 0.05, 0.05)
    tau = law.update(eta, eta_dot, body_rates(0.2, -0.1, *eta_dot), (0.19, -0.1, 1.0), eta_dot, (0, 0, 0), (0, 0, 0))
    acc = euler_accel(eta, eta_dot, tau, tau_e)
    minv_tau = euler_accel(eta, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), tau_e)
    for i in range(3):
        sigma_dot = acc[i] + INNER.k1[i] * law.error_rate[i] + INNER.k2[i] * law.error[i]
        reach = -INNER.lambda1[i] * math.tanh(law.sigma[i]) - INNER.lambda2[i] * law.sigma[i]
        assert sigma_dot - reach == pytest.approx(minv_tau[i], rel=1e-9)
    assert abs(minv_tau[0]) > 1.0


def test_outer_law_attitude_extraction_reproduces_mu():
    """u_T, phi_d, theta_d of eq. (31-32) realise mu: -u_T/m R(eta_d) e3 + g e3 = mu."""
    g = 9.81
    gains = SlidingGains((1, 1, 1), (5, 5, 5), (200, 200, 200), (100, 100, 150))
    rng = random.Random(1)
    for _ in range(20):
        law = OuterISMC(gains, 0.65, g, 1e-3)
        yaw = rng.uniform(-3, 3)
        u, phi, theta = law.update(tuple(rng.uniform(-0.002, 0.002) for _ in range(3)),
                                   tuple(rng.uniform(-0.01, 0.01) for _ in range(3)),
                                   (0, 0, 0), (0, 0, 0), tuple(rng.uniform(-2, 2) for _ in range(3)), yaw,
                                   f_hat=(0.1, -0.2, 0.3))
        cp, sp, ct, st, cy, sy = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta), math.cos(yaw), math.sin(yaw)
        re3 = (cp * st * cy + sp * sy, cp * st * sy - sp * cy, cp * ct)
        mu = tuple(-u / 0.65 * re3[i] + (g if i == 2 else 0.0) for i in range(3))
        assert mu == pytest.approx(law.mu, abs=1e-9)


def test_mixer_inverts_allocation_when_unsaturated():
    mx = Mixer(3.13e-5, 7.5e-7, 0.23, 0.0, 500.0)
    rng = random.Random(2)
    for _ in range(100):
        thrust = rng.uniform(3.0, 12.0)
        tau = (rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(-0.005, 0.005))
        w2 = mx.squared_speeds(thrust, tau)
        assert not mx.saturated
        u, t = allocate(3.13e-5, 7.5e-7, 0.23, w2)
        assert u == pytest.approx(thrust, rel=1e-12)
        assert t == pytest.approx(tau, rel=1e-9, abs=1e-15)


def test_mixer_saturation_sacrifices_yaw_first_then_keeps_roll_pitch():
    mx = Mixer(3.13e-5, 7.5e-7, 0.23, 0.0, 500.0)
    # hover thrust with a yaw torque far beyond what the rotors can give
    w2 = mx.squared_speeds(6.3765, (0.0, 0.0, 0.5))
    assert mx.saturated
    u, t = allocate(3.13e-5, 7.5e-7, 0.23, w2)
    assert u == pytest.approx(6.3765, rel=1e-9)
    assert 0.0 < t[2] < 0.5 and min(w2) >= -1e-9
    # thrust beyond the top with a roll torque: roll kept, thrust reduced
    w2 = mx.squared_speeds(40.0, (0.2, 0.0, 0.0))
    u, t = allocate(3.13e-5, 7.5e-7, 0.23, w2)
    assert t[0] == pytest.approx(0.2, rel=1e-9) and u < 40.0 and max(w2) <= 500.0 ** 2 * (1 + 1e-12)
    # roll beyond authority: scaled, all within limits
    w2 = mx.squared_speeds(6.0, (100.0, 0.0, 0.0))
    assert all(-1e-9 <= x <= 500.0 ** 2 * (1 + 1e-12) for x in w2)
    assert allocate(3.13e-5, 7.5e-7, 0.23, w2)[1][0] > 0.0


def test_mixer_saturated_speeds_stay_within_the_limits_exactly():
    """Regression: the yaw-scaling and collective-shift paths left w^2 a rounding error outside
    [w_min^2, w_max^2] (e.g. -4e-13 with w_min = 0): the cascade's w2 ** 0.5 then gave a complex rotor
    speed, and packing the actuator message raised."""
    mx = Mixer(3.13e-5, 7.5e-7, 0.23, 0.0, 1000.0)
    w2 = mx.squared_speeds(3.4572337981174606, (-0.048652494774788835, 0.006893421138869371,
                                                0.14808877290972705))
    assert mx.saturated and min(w2) == 0.0
    rng = random.Random(1)
    for _ in range(20000):
        w2 = mx.squared_speeds(rng.uniform(0.0, 40.0), (rng.uniform(-3.0, 3.0), rng.uniform(-3.0, 3.0),
                                                         rng.uniform(-0.2, 0.2)))
        assert all(0.0 <= x <= 1000.0 ** 2 for x in w2), w2
        assert all(isinstance(x ** 0.5, float) for x in w2)
