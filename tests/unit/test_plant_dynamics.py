"""Unit tests of the plant's numeric core: vehicle parameters, rotors, wrench and rigid body."""
from __future__ import annotations

import math

import numpy as np
import pytest

from quav_config import ConfigError
from quav_sitl_plant.dynamics import Plant, euler_from_quat, quat_from_euler
from quav_sitl_plant.rotors import RotorModel, command_from_omega, omega_from_command, rotor_wrench
from quav_sitl_plant.vehicle import VehicleParams, load_vehicle, vehicle_from_table
from quav_sitl_plant.wrench import ExternalWrench, body_torque_from_euler_torque, euler_rate_matrix

G = 9.81


@pytest.fixture(scope="module")
def paper():
    return load_vehicle()


def hover_cmd(v: VehicleParams, scale: float = 1.0):
    w = v.hover_omega * scale
    return (w, w, w, w)


# ---------------------------------------------------------------- vehicle and configuration

def test_paper_vehicle_values():
    sim = load_vehicle(inertia="as-simulated")
    tab = load_vehicle(inertia="table")
    assert (tab.ixx, tab.iyy, tab.izz) == (7.5e-3, 7.5e-3, 1.3e-2)
    assert (sim.ixx, sim.iyy, sim.izz) == (7.5e-3, 7.5e-2, 1.3e-2)
    assert sim.inertia_set == "as-simulated" and tab.inertia_set == "table"
    for v in (sim, tab):
        assert (v.mass, v.c_t, v.c_q, v.arm, v.g) == (0.65, 3.13e-5, 7.5e-7, 0.23, 9.81)
        assert v.motor_tau == 0.0
        assert v.omega_max > 314.0          # the paper's sims never saturate
    assert load_vehicle().inertia_set == "as-simulated"   # the file's default: what the results used
    assert sim.hover_omega == pytest.approx(225.68, abs=0.005)
    assert sim.hover_thrust == pytest.approx(6.3765, abs=1e-4)


def test_overrides_scenario_s2_and_inertia():
    v = load_vehicle(overrides={"mass": 0.975})
    assert v.mass == 0.975 and v.iyy == 7.5e-2
    v = load_vehicle(inertia="table", overrides={"iyy": 0.02, "motor_tau": 0.03})
    assert v.iyy == 0.02 and v.motor_tau == 0.03 and v.inertia_set == "table"
    v = load_vehicle(overrides={"inertia_set": "table"})
    assert v.iyy == 7.5e-3


VALID = """
mass = 0.65
c_t = 3.13e-5
c_q = 7.5e-7
arm = 0.23
[inertia.table]
ixx = 7.5e-3
iyy = 7.5e-3
izz = 1.3e-2
[inertia.as-simulated]
ixx = 7.5e-3
iyy = 7.5e-2
izz = 1.3e-2
"""


def _write(tmp_path, text):
    path = tmp_path / "bad_vehicle.toml"
    path.write_text(text)
    return path


def test_valid_minimal_file(tmp_path):
    v = load_vehicle(_write(tmp_path, VALID))
    assert v.mass == 0.65 and v.g == 9.81 and v.inertia_set == "as-simulated"


@pytest.mark.parametrize("text, field", [
    (VALID.replace("mass = 0.65\n", ""), "mass"),                       # missing
    (VALID.replace("mass = 0.65", "mass = -0.65"), "mass"),             # negative
    (VALID.replace("mass = 0.65", "mass = 0.0"), "mass"),               # zero
    (VALID.replace("mass = 0.65", "mass = nan"), "mass"),               # NaN
    (VALID.replace("mass = 0.65", "mass = inf"), "mass"),               # infinite
    (VALID.replace("mass = 0.65", 'mass = "heavy"'), "mass"),           # wrong type
    (VALID.replace("mass = 0.65", "mass = 0.65\nmas = 0.7"), "mas"),    # unknown
    (VALID.replace("iyy = 7.5e-2", "iyy = -1.0"), "inertia.as-simulated.iyy"),
    (VALID.replace("iyy = 7.5e-2", "iyy = nan"), "inertia.as-simulated.iyy"),
    (VALID.replace("izz = 1.3e-2\n[inertia.as", "izzz = 1.3e-2\n[inertia.as"), "inertia.table.izzz"),
    ('inertia_set = "wrong"\n' + VALID, "inertia_set"),
    (VALID.replace("[inertia.as-simulated]", "[inertia.other]"), "inertia.as-simulated"),
    (VALID.replace("arm = 0.23", "arm = 0.23\nomega_max = 10.0\nomega_min = 20.0"), "omega_max"),
])
def test_bad_config_names_file_and_field(tmp_path, text, field):
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_vehicle(path)
    assert info.value.field == field
    assert str(path) in info.value.source and str(path) in str(info.value)
    assert field in str(info.value)


def test_bad_override_is_named(tmp_path):
    path = _write(tmp_path, VALID)
    with pytest.raises(ConfigError) as info:
        load_vehicle(path, overrides={"mass": float("nan")})
    assert info.value.field == "mass" and str(path) in info.value.source and "override" in info.value.source
    with pytest.raises(ConfigError) as info:
        load_vehicle(path, inertia="nope")
    assert info.value.field == "inertia_set"


def test_unreadable_file_is_config_error(tmp_path):
    with pytest.raises(ConfigError) as info:
        load_vehicle(tmp_path / "absent.toml")
    assert "absent.toml" in str(info.value)
    path = _write(tmp_path, "mass = = 1")
    with pytest.raises(ConfigError):
        load_vehicle(path)


def test_vehicle_params_validates():
    with pytest.raises(ConfigError) as info:
        VehicleParams(mass=-1.0, ixx=1, iyy=1, izz=1, c_t=1, c_q=1, arm=1)
    assert info.value.field == "mass"
    with pytest.raises(ConfigError) as info:
        VehicleParams(mass=1.0, ixx=1, iyy=math.nan, izz=1, c_t=1, c_q=1, arm=1)
    assert info.value.field == "iyy"
    with pytest.raises(ConfigError):
        vehicle_from_table({"mass": 1.0}, "x.toml")


# ---------------------------------------------------------------- rotors

def test_rotor_wrench_formulas():
    T, tx, ty, tz = rotor_wrench(200.0, 210.0, 220.0, 230.0, 3.13e-5, 7.5e-7, 0.23)
    s = [200.0 ** 2, 210.0 ** 2, 220.0 ** 2, 230.0 ** 2]
    assert T == pytest.approx(3.13e-5 * sum(s), rel=1e-15)
    assert tx == pytest.approx(0.23 * 3.13e-5 * (s[3] - s[1]), rel=1e-15)
    assert ty == pytest.approx(0.23 * 3.13e-5 * (s[0] - s[2]), rel=1e-15)
    assert tz == pytest.approx(7.5e-7 * (-s[0] + s[1] - s[2] + s[3]), rel=1e-15)


def test_wire_command_map():
    assert omega_from_command(0.5, 1000.0) == 500.0
    assert omega_from_command(1.7, 1000.0) == 1000.0
    assert omega_from_command(-0.2, 1000.0) == 0.0
    assert command_from_omega(225.68, 1000.0) == pytest.approx(0.22568)
    assert command_from_omega(2000.0, 1000.0) == 1.0
    rm = RotorModel(3.13e-5, 7.5e-7, 0.23, omega_max=800.0)
    for w in (0.0, 203.0, 314.0, 800.0):
        assert rm.omega_from_command(rm.command_from_omega(w)) == pytest.approx(w, rel=1e-15)
    assert rm.omegas_from_commands((0.25, 0.5, 0.75, 1.0)) == (200.0, 400.0, 600.0, 800.0)
    with pytest.raises(ValueError):
        omega_from_command(math.nan, 1000.0)


def test_rotor_limits_clamp(paper):
    v = paper.replaced(omega_min=100.0, omega_max=400.0)
    plant = Plant(v, position=(0, 0, -5), ground=False)
    plant.step((5000.0, -10.0, 250.0, 400.5))
    assert plant.rotor_speeds == (400.0, 100.0, 250.0, 400.0)
    assert plant.rotor_command == (400.0, 100.0, 250.0, 400.0)
    # with lag the speeds approach the clamped command, never beyond it
    lagged = Plant(v.replaced(motor_tau=0.01), position=(0, 0, -5), ground=False, rotor_speeds=(200,) * 4)
    for _ in range(2000):
        lagged.step((1e6, -1e6, 1e6, -1e6))
        assert all(100.0 <= w <= 400.0 for w in lagged.rotor_speeds)
    assert lagged.rotor_speeds == pytest.approx((400.0, 100.0, 400.0, 100.0), abs=1e-9)


def test_nan_command_refused_and_state_kept(paper):
    plant = Plant(paper, position=(0, 0, -2))
    plant.step(hover_cmd(paper))
    before = (plant.state, plant.rotor_speeds, plant.t)
    with pytest.raises(ValueError):
        plant.step((math.nan, 200.0, 200.0, 200.0))
    assert (plant.state, plant.rotor_speeds, plant.t) == before


def test_motor_lag_reaches_63_percent_at_tau(paper):
    tau = 0.02
    plant = Plant(paper.replaced(motor_tau=tau), position=(0, 0, -5), ground=False,
                  rotor_speeds=(200.0,) * 4)
    n = round(tau / plant.dt)
    plant.steps((300.0,) * 4, n)
    frac = (plant.rotor_speeds[0] - 200.0) / 100.0
    assert frac == pytest.approx(1.0 - math.exp(-1.0), abs=1e-12)
    assert 0.63 < frac < 0.64
    assert plant.thrust == pytest.approx(rotor_wrench(*plant.rotor_speeds, paper.c_t, paper.c_q, paper.arm)[0])
    # without lag the speed is the command at once
    fast = Plant(paper, position=(0, 0, -5), ground=False, rotor_speeds=(200.0,) * 4)
    fast.step((300.0,) * 4)
    assert fast.rotor_speeds == (300.0,) * 4


def test_lagged_plant_at_steady_speed_matches_unlagged(paper):
    """With the rotors already at the command, lag changes nothing: same trajectory, all axes."""
    cmd = (230.0, 221.0, 226.0, 228.5)
    kw = dict(position=(0, 0, -50), ground=False, rotor_speeds=cmd, body_rates=(0.1, -0.2, 0.05),
              wrench=ExternalWrench(torque_body=(0.001, 0.0, -0.002), torque_euler=(0.01, 0.02, 0.03)))
    lagged = Plant(paper.replaced(motor_tau=0.05), **kw)
    plain = Plant(paper, **kw)
    lagged.steps(cmd, 500)
    plain.steps(cmd, 500)
    assert lagged.state == pytest.approx(plain.state, rel=1e-12, abs=1e-12)
    assert max(abs(a) for a in plain.euler) > 0.05


def test_lagged_thrust_is_integrated_exactly(paper):
    """Vertical velocity under a lagged spin-up matches the analytic integral of the thrust
    (checks that the exact rotor solution is used at the RK4 stage times)."""
    tau, w0, c = 0.03, 150.0, 300.0
    v = paper.replaced(motor_tau=tau)
    plant = Plant(v, position=(0, 0, -50), ground=False, rotor_speeds=(w0,) * 4)
    t = 0.1
    plant.steps((c,) * 4, round(t / plant.dt))
    d = w0 - c
    integral = c * c * t + 2 * c * d * tau * (1 - math.exp(-t / tau)) + d * d * tau / 2 * (1 - math.exp(-2 * t / tau))
    vz = v.g * t - 4 * v.c_t / v.mass * integral
    assert plant.velocity[2] == pytest.approx(vz, rel=1e-9)
    assert abs(vz) > 0.2  # the check is not trivial


# ---------------------------------------------------------------- translation

@pytest.mark.parametrize("integrator", ["rk4"])
def test_free_fall(paper, integrator):
    plant = Plant(paper, position=(0, 0, -10), ground=False, integrator=integrator)
    for k in range(1, 3001):
        plant.step((0.0,) * 4)
        if k % 250 == 0:
            t = plant.t
            assert t == pytest.approx(k * 1e-3, rel=1e-15)
            assert plant.position[2] == pytest.approx(-10 + 0.5 * G * t * t, rel=1e-9)
            assert plant.velocity[2] == pytest.approx(G * t, rel=1e-9)
            assert plant.position[:2] == (0.0, 0.0) and plant.velocity[:2] == (0.0, 0.0)
    assert plant.specific_force_body == pytest.approx((0, 0, 0), abs=1e-12)


def test_euler_integrator_is_forward_euler(paper):
    plant = Plant(paper, position=(0, 0, -10), ground=False, integrator="euler")
    n, h = 1000, 1e-3
    plant.steps((0.0,) * 4, n)
    # forward Euler: v exact, p lags by g h t / 2
    assert plant.velocity[2] == pytest.approx(G * n * h, rel=1e-12)
    assert plant.position[2] == pytest.approx(-10 + 0.5 * G * (n * h) ** 2 - 0.5 * G * h * n * h, rel=1e-12)


def test_hover_stays_put(paper):
    plant = Plant(paper, position=(0, 0, -2))
    plant.steps(hover_cmd(paper), 10000)
    assert plant.t == pytest.approx(10.0)
    assert math.dist(plant.position, (0, 0, -2)) < 1e-6
    assert max(abs(x) for x in plant.velocity) < 1e-7
    assert plant.euler == pytest.approx((0, 0, 0), abs=1e-12)
    assert plant.specific_force_body == pytest.approx((0, 0, -G), abs=1e-9)
    assert plant.force_world == pytest.approx((0, 0, 0), abs=1e-9)
    # and 1 % less thrust does not hover
    low = Plant(paper, position=(0, 0, -20))
    low.steps(hover_cmd(paper, 0.99), 1000)
    assert low.position[2] > -20 + 0.05


def test_world_force_wrench_s4(paper):
    plant = Plant(paper, position=(0, 0, -20), wrench=ExternalWrench(force_world=(0.3, -0.2, 2.0)))
    plant.steps(hover_cmd(paper), 1000)
    a = np.array([0.3, -0.2, 2.0]) / paper.mass
    assert plant.velocity == pytest.approx(tuple(a * 1.0), rel=1e-9)
    assert plant.position == pytest.approx(tuple(np.array([0, 0, -20]) + 0.5 * a), rel=1e-9)
    assert plant.force_world == pytest.approx((0.3, -0.2, 2.0), rel=1e-9)


# ---------------------------------------------------------------- rotation

def _world_momentum_and_energy(plant, inertia):
    w, x, y, z = plant.quaternion
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    om = np.array(plant.body_rates)
    Iw = np.array(inertia) * om
    return R @ Iw, 0.5 * om @ Iw


@pytest.mark.parametrize("inertia", [(0.01, 0.02, 0.03), (7.5e-3, 7.5e-2, 1.3e-2)])
def test_torque_free_rotation_conserves_momentum_and_energy(paper, inertia):
    v = paper.replaced(ixx=inertia[0], iyy=inertia[1], izz=inertia[2])
    w0 = (1.0, 2.0, -0.8)
    plant = Plant(v, position=(0, 0, -1000), ground=False, body_rates=w0,
                  quaternion=quat_from_euler(0.2, -0.3, 0.5))
    L0, E0 = _world_momentum_and_energy(plant, inertia)
    worst_L = worst_E = 0.0
    for _ in range(10):
        plant.steps((0.0,) * 4, 1000)
        L, E = _world_momentum_and_energy(plant, inertia)
        worst_L = max(worst_L, np.linalg.norm(L - L0) / np.linalg.norm(L0))
        worst_E = max(worst_E, abs(E - E0) / E0)
    assert worst_L < 1e-6 and worst_E < 1e-6
    # the motion is not trivial: the body rates changed a lot (tumbling about the middle axis)
    assert np.linalg.norm(np.array(plant.body_rates) - w0) > 0.1
    q = plant.quaternion
    assert math.fsum(c * c for c in q) == pytest.approx(1.0, abs=1e-15)


# (rotor index raised, expected sign of (phi, theta, psi)); 0 = unchanged
SIGNS = [
    (0, (0, +1, -1)),   # rotor 1 (front): nose up; CW rotor → yaw left
    (1, (-1, 0, +1)),   # rotor 2 (right): roll left; CCW rotor → yaw right
    (2, (0, -1, -1)),   # rotor 3 (back): nose down
    (3, (+1, 0, +1)),   # rotor 4 (left): roll right
]


@pytest.mark.parametrize("rotor, signs", SIGNS)
def test_torque_signs(paper, rotor, signs):
    cmd = list(hover_cmd(paper))
    cmd[rotor] *= 1.01
    plant = Plant(paper, position=(0, 0, -10), ground=False)
    tq = plant.rotors.wrench(cmd)[1:]
    for val, sign in zip(tq, signs):
        assert (val == 0.0) if sign == 0 else (val * sign > 0)
    # first step from rest: the body rates follow the torque, axis by axis
    plant.step(cmd)
    assert plant.torque_body == tq
    rates = plant.body_rates
    top = max(abs(r) for r in rates)
    for val, sign in zip(rates, signs):
        assert (abs(val) < 1e-6 * top) if sign == 0 else (val * sign > 0.01 * top)
    # after 0.2 s the Euler angles have moved the same way (the untouched axis only by coupling)
    plant.steps(cmd, 199)
    eta = plant.euler
    big = max(abs(a) for a in eta)
    assert big > 1e-3
    for angle, sign in zip(eta, signs):
        if sign == 0:
            assert abs(angle) < 0.02 * big
        else:
            assert angle * sign > 0.05 * big


def test_attitude_tilts_thrust_the_right_way(paper):
    cmd = list(hover_cmd(paper))
    cmd[0] *= 1.01          # nose up → thrust tilts back → -x
    plant = Plant(paper, position=(0, 0, -10), ground=False)
    plant.steps(cmd, 300)
    assert plant.velocity[0] < -1e-4
    cmd = list(hover_cmd(paper))
    cmd[3] *= 1.01          # roll right → thrust tilts right → +y
    plant = Plant(paper, position=(0, 0, -10), ground=False)
    plant.steps(cmd, 300)
    assert plant.velocity[1] > 1e-4


def test_pure_yaw_command(paper):
    w = paper.hover_omega
    up, down = w * 1.01, math.sqrt(2 * w * w - (w * 1.01) ** 2)
    plant = Plant(paper, position=(0, 0, -10), ground=False)
    plant.steps((down, up, down, up), 300)
    phi, theta, psi = plant.euler
    assert psi > 1e-3 and abs(phi) < 1e-12 and abs(theta) < 1e-12
    assert abs(plant.position[2] + 10) < 1e-9


def _paper_model_euler_acc(eta, eta_d, inertia, tau_b, tau_e):
    """eta_dd = M^-1 (-C eta_d + Q^T tau_b + tau_e), the paper's Euler-angle model (numpy)."""
    phi, th, _ = eta
    dphi, dth, _ = eta_d
    sp, cp, st, ct = math.sin(phi), math.cos(phi), math.sin(th), math.cos(th)
    Q = np.array([[1, 0, -st], [0, cp, ct * sp], [0, -sp, ct * cp]])
    Qd = np.array([[0, 0, -ct * dth],
                   [0, -sp * dphi, -st * sp * dth + ct * cp * dphi],
                   [0, -cp * dphi, -st * cp * dth - ct * sp * dphi]])
    I = np.diag(inertia)
    om = Q @ eta_d
    S = np.array([[0, -om[2], om[1]], [om[2], 0, -om[0]], [-om[1], om[0], 0]])
    M = Q.T @ I @ Q
    C = Q.T @ S @ I @ Q + Q.T @ I @ Qd
    return np.linalg.solve(M, -C @ eta_d + Q.T @ tau_b + tau_e), M


def test_generalised_euler_torque_matches_paper_model(paper):
    """tau_e gives eta_dd = M^-1 (... + tau_e): finite differences of the plant's Euler angles at a
    non-trivial attitude and rate match the paper's model, and their change equals M^-1 tau_e."""
    tau_e = np.array([0.05, -0.03, 0.04])
    inertia = (paper.ixx, paper.iyy, paper.izz)
    eta0 = (0.3, -0.4, 1.1)
    eta_d0 = np.array([0.2, -0.1, 0.3])
    Q0 = np.array(euler_rate_matrix(eta0[0], eta0[1]))
    w0 = tuple(Q0 @ eta_d0)
    cmd = (230.0, 220.0, 226.0, 228.0)    # some rotor torque too
    tau_b = np.array(rotor_wrench(*cmd, paper.c_t, paper.c_q, paper.arm)[1:])
    h = 1e-3

    def run(wrench):
        plant = Plant(paper, dt=h, position=(0, 0, -10), ground=False, quaternion=quat_from_euler(*eta0),
                      body_rates=w0, rotor_speeds=cmd, wrench=wrench)
        etas, mids = [np.array(plant.euler)], None
        for k in range(2):
            plant.step(cmd)
            etas.append(np.array(plant.euler))
            if k == 0:
                mids = (np.array(plant.euler), np.array(plant.euler_rates))
        fd = (etas[2] - 2 * etas[1] + etas[0]) / (h * h)       # eta_dd at t = h
        return fd, mids

    fd_e, (eta_h, eta_d_h) = run(ExternalWrench(torque_euler=tuple(tau_e)))
    ref, M = _paper_model_euler_acc(eta_h, eta_d_h, inertia, tau_b, tau_e)
    assert np.allclose(fd_e, ref, rtol=1e-4, atol=1e-4 * np.abs(ref).max())

    fd_0, (eta_h0, eta_d_h0) = run(None)
    ref0, _ = _paper_model_euler_acc(eta_h0, eta_d_h0, inertia, tau_b, np.zeros(3))
    assert np.allclose(fd_0, ref0, rtol=1e-4, atol=1e-4 * np.abs(ref0).max())
    # the difference is M^-1 tau_e, and it is large compared with the tolerance
    delta = np.linalg.solve(M, tau_e)
    assert np.allclose(fd_e - fd_0, delta, rtol=1e-3, atol=1e-3 * np.abs(delta).max())
    assert np.abs(delta).max() > 1.0


def test_body_torque_from_euler_torque_is_power_consistent():
    phi, th = 0.4, -0.7
    Q = np.array(euler_rate_matrix(phi, th))
    tau_e = np.array([0.05, 0.05, 0.05])
    tau = np.array(body_torque_from_euler_torque(tau_e, phi, th))
    assert np.allclose(Q.T @ tau, tau_e, rtol=1e-14, atol=1e-16)
    eta_d = np.array([0.3, -0.2, 0.9])
    assert tau @ (Q @ eta_d) == pytest.approx(tau_e @ eta_d, rel=1e-13)


def test_plant_reports_wrench_torque(paper):
    eta = (0.4, -0.7, 0.2)
    plant = Plant(paper, position=(0, 0, -5), ground=False, quaternion=quat_from_euler(*eta),
                  wrench=ExternalWrench(torque_body=(0.01, 0.0, 0.0), torque_euler=(0.05, 0.05, 0.05)))
    expect = np.array(body_torque_from_euler_torque((0.05, 0.05, 0.05), eta[0], eta[1])) + [0.01, 0, 0]
    assert plant.external_torque_body == pytest.approx(tuple(expect), rel=1e-12)


def test_body_torque_wrench_spins_up(paper):
    plant = Plant(paper, position=(0, 0, -5), ground=False, wrench=ExternalWrench(torque_body=(0.0, 0.0, 0.013)))
    plant.steps((0.0,) * 4, 100)
    assert plant.body_rates == pytest.approx((0.0, 0.0, 0.1), rel=1e-12)


# ---------------------------------------------------------------- ground, hold, time

def test_resting_on_ground_with_zero_thrust(paper):
    plant = Plant(paper)
    assert plant.on_ground
    for _ in range(10):
        plant.steps((0.0,) * 4, 1000)
        assert plant.position == (0.0, 0.0, 0.0) and plant.velocity == (0.0, 0.0, 0.0)
        assert plant.body_rates == (0.0, 0.0, 0.0) and plant.on_ground
    assert plant.t == pytest.approx(10.0)
    assert plant.specific_force_body == pytest.approx((0, 0, -G))


def test_on_ground_below_weight_and_tilted_does_not_drift(paper):
    cmd = list(hover_cmd(paper, 0.99))
    cmd[1] *= 1.005  # a little roll torque too
    plant = Plant(paper, position=(1.0, 2.0, 0.0), quaternion=quat_from_euler(0.05, -0.03, 0.7))
    q0 = plant.quaternion
    plant.steps(cmd, 5000)
    assert plant.position == (1.0, 2.0, 0.0) and plant.velocity == (0.0, 0.0, 0.0)
    assert plant.quaternion == q0 and plant.on_ground
    # exactly the weight: still resting
    plant = Plant(paper)
    plant.steps(hover_cmd(paper), 1000)
    assert plant.on_ground and plant.position == (0.0, 0.0, 0.0)


def test_lift_off_when_thrust_exceeds_weight(paper):
    plant = Plant(paper)
    plant.step(hover_cmd(paper, 1.001))
    assert not plant.on_ground and plant.position[2] < 0.0      # at once
    plant.steps(hover_cmd(paper, 1.001), 999)
    a = G * (1.001 ** 2 - 1.0)
    assert plant.position[2] == pytest.approx(-0.5 * a * 1.0 ** 2, rel=1e-9)


def test_dropped_from_half_a_metre_comes_to_rest(paper):
    plant = Plant(paper, position=(0.3, -0.4, -0.5), velocity=(0.2, 0.1, 0.0))
    touchdown = None
    for k in range(2000):
        plant.step((0.0,) * 4)
        assert plant.position[2] <= 0.0
        if plant.on_ground and touchdown is None:
            touchdown = plant.t
    assert touchdown == pytest.approx(math.sqrt(2 * 0.5 / G), abs=2e-3)
    assert plant.position[2] == 0.0 and plant.velocity == (0.0, 0.0, 0.0) and plant.on_ground
    x, y = plant.position[:2]
    assert x == pytest.approx(0.3 + 0.2 * touchdown, abs=1e-3)     # no sliding after touchdown
    assert y == pytest.approx(-0.4 + 0.1 * touchdown, abs=1e-3)
    # takes off again from there
    plant.steps(hover_cmd(paper, 1.05), 100)
    assert plant.position[2] < 0.0


def test_held_vehicle_does_not_move(paper):
    v = paper.replaced(motor_tau=0.02)
    plant = Plant(v, position=(0, 0, -2), held=True, rotor_speeds=(0,) * 4, wrench=ExternalWrench.paper_s4())
    plant.steps((400.0, 100.0, 400.0, 100.0), 1000)
    assert plant.held and plant.position == (0.0, 0.0, -2.0) and plant.velocity == (0.0, 0.0, 0.0)
    assert plant.quaternion == (1.0, 0.0, 0.0, 0.0) and plant.body_rates == (0.0, 0.0, 0.0)
    assert plant.t == pytest.approx(1.0)
    assert plant.rotor_speeds == pytest.approx((400.0, 100.0, 400.0, 100.0), rel=1e-9)  # motors spun up
    assert not plant.wrench_active and plant.release_time is None
    assert plant.specific_force_body == pytest.approx((0, 0, -G))
    plant.release()
    assert plant.release_time == pytest.approx(1.0)
    plant.step(hover_cmd(v))
    assert plant.position != (0.0, 0.0, -2.0) and plant.wrench_active


def test_wrench_starts_at_release(paper):
    wrench = ExternalWrench(force_world=(0.0, 0.0, 2.0), t_start=0.5)
    plant = Plant(paper, position=(0, 0, -10), held=True, wrench=wrench)
    cmd = hover_cmd(paper)
    plant.steps(cmd, 300)
    plant.release()
    plant.steps(cmd, 500)
    assert not plant.wrench_active and plant.velocity[2] == pytest.approx(0.0, abs=1e-12)
    plant.step(cmd)
    assert plant.wrench_active
    plant.steps(cmd, 999)
    assert plant.velocity[2] == pytest.approx(2.0 / paper.mass * 1.0, rel=1e-9)
    # plant-time start
    plant = Plant(paper, position=(0, 0, -10), held=True,
                  wrench=ExternalWrench(force_world=(0.0, 0.0, 2.0), t_start=0.2, from_release=False))
    plant.steps(cmd, 300)
    plant.release()
    plant.step(cmd)
    assert plant.wrench_active


def test_hold_freezes_a_flying_vehicle(paper):
    plant = Plant(paper, position=(0, 0, -10), body_rates=(0.1, 0, 0), ground=False)
    plant.steps((0.0,) * 4, 100)
    plant.hold()
    p = plant.position
    plant.steps((0.0,) * 4, 100)
    assert plant.position == p and plant.velocity == (0.0, 0.0, 0.0) and plant.body_rates == (0.0, 0.0, 0.0)


def test_state_tuple_and_accessors(paper):
    plant = Plant(paper, position=(1, 2, -3), velocity=(0.1, 0.2, 0.3),
                  quaternion=quat_from_euler(0.1, 0.2, 0.3), body_rates=(0.01, 0.02, 0.03))
    s = plant.state
    assert isinstance(s, tuple) and len(s) == 13 and all(type(x) is float for x in s)
    assert s[0:3] == plant.position and s[3:6] == plant.velocity
    assert s[6:10] == plant.quaternion and s[10:13] == plant.body_rates
    assert plant.euler == pytest.approx((0.1, 0.2, 0.3), abs=1e-14)
    Q = np.array(euler_rate_matrix(0.1, 0.2))
    assert tuple(Q @ np.array(plant.euler_rates)) == pytest.approx((0.01, 0.02, 0.03), rel=1e-12)


def test_quaternion_euler_round_trip():
    for eta in [(0.1, -0.2, 0.3), (-2.5, 1.2, 3.0), (0.0, 0.0, -3.1)]:
        assert euler_from_quat(quat_from_euler(*eta)) == pytest.approx(eta, abs=1e-13)
    w, x, y, z = quat_from_euler(0.0, 0.3, 0.0)     # pure pitch: rotation about +y
    assert x == 0.0 and z == 0.0 and y == pytest.approx(math.sin(0.15))


def test_bad_constructor_arguments(paper):
    with pytest.raises(ValueError):
        Plant(paper, integrator="rk45")
    with pytest.raises(ValueError):
        Plant(paper, dt=0.0)
    with pytest.raises(ValueError):
        Plant(paper, position=(0, 0, math.nan))
    with pytest.raises(TypeError):
        Plant({"mass": 1})


@pytest.mark.parametrize("integrator, order", [("rk4", 4), ("euler", 1)])
def test_convergence_order(paper, integrator, order):
    """Halving dt divides the error by 2^order: every stage of RK4 is right (lag, tau_e included)."""
    v = paper.replaced(motor_tau=0.03)
    cmd = (240.0, 215.0, 226.0, 231.0)

    def final(dt, integ):
        plant = Plant(v, dt=dt, integrator=integ, position=(0, 0, -50), ground=False,
                      quaternion=quat_from_euler(0.2, -0.1, 0.4), body_rates=(1.0, -0.5, 0.8),
                      rotor_speeds=(200.0,) * 4, wrench=ExternalWrench(torque_euler=(0.05, 0.05, 0.05)))
        plant.steps(cmd, round(0.4 / dt))
        return np.array(plant.state)

    ref = final(1e-4, "rk4")
    errs = [np.abs(final(dt, integrator) - ref).max() for dt in (8e-3, 4e-3, 2e-3)]
    for coarse, fine in zip(errs, errs[1:]):
        assert 2 ** order * 0.7 < coarse / fine < 2 ** order * 1.4
