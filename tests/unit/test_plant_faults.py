"""Faults acting on the plant's physics (quav_sitl_plant.faults.apply + Plant.set_rotor_faults /
set_fault_wrench), each checked against the physics it should produce."""
import math

import pytest

from quav_sitl_plant.dynamics import Plant
from quav_sitl_plant.faults import FaultSchedule, parse_fault
from quav_sitl_plant.faults.apply import PlantFaults
from quav_sitl_plant.vehicle import load_vehicle
from quav_sitl_plant.wrench import ExternalWrench

V = load_vehicle()
W = V.hover_omega
HOVER = (W,) * 4


def flying(*faults, vehicle=V, velocity=(0.0, 0.0, 0.0)):
    plant = Plant(vehicle, position=(0.0, 0.0, -5.0), velocity=velocity, rotor_speeds=HOVER)
    pf = PlantFaults(FaultSchedule([parse_fault(f) for f in faults], dt=plant.dt), vehicle)
    return plant, pf


def run(plant, pf, n, cmd=HOVER):
    for _ in range(n):
        pf.before_step(plant)
        plant.step(cmd)


def test_no_fault_is_the_nominal_plant_to_the_bit():
    a, pf = flying()
    b = Plant(V, position=(0.0, 0.0, -5.0), rotor_speeds=HOVER)
    cmd = (W * 1.01, W * 0.99, W, W * 1.02)
    run(a, pf, 500, cmd)
    b.steps(cmd, 500)
    assert a.state == b.state


def test_a_rotor_loss_takes_its_share_of_thrust_and_drag_torque_from_its_onset():
    plant, pf = flying({"kind": "rotor_loss", "target": "rotor1", "onset_s": 0.1, "params": {"loss": 0.5}})
    run(plant, pf, 100)
    assert plant.velocity == pytest.approx((0, 0, 0), abs=1e-12)        # hovering until the onset
    run(plant, pf, 1)
    t1 = V.c_t * W * W
    assert plant.thrust == pytest.approx(3.5 * t1)
    thrust, tau = plant.rotor_deficit
    assert thrust == pytest.approx(0.5 * t1)
    assert tau == pytest.approx((0.0, V.arm * 0.5 * t1, -V.c_q * 0.5 * W * W))
    # one step of 0.5 T1 / m downwards (RK4 of a constant acceleration while still level)
    assert plant.velocity[2] == pytest.approx(0.5 * t1 / V.mass * plant.dt, rel=1e-3)


def test_rotor_off_stuck_and_capped_change_what_the_motors_are_driven_to():
    plant, pf = flying({"kind": "rotor_off", "target": "rotor2"},
                       {"kind": "rotor_stuck", "target": "rotor3"},
                       {"kind": "rotor_max_speed", "target": "rotor4", "params": {"frac": 0.2}})
    run(plant, pf, 1, cmd=(300.0, 300.0, 300.0, 300.0))
    assert plant.rotor_speeds == pytest.approx((300.0, V.omega_min, W, 0.2 * V.omega_max))


def test_a_motor_lag_fault_slows_one_rotor_only():
    plant, pf = flying({"kind": "motor_lag", "target": "rotor2", "params": {"tau_s": 0.05}})
    run(plant, pf, 50, cmd=(W + 50,) * 4)
    r = plant.rotor_speeds
    assert r[0] == r[2] == r[3] == pytest.approx(W + 50)
    assert r[1] == pytest.approx(W + 50 - 50 * math.exp(-0.05 / 0.05), rel=1e-9)


def test_a_wrench_step_fault_flies_like_the_scenario_wrench():
    force, torque = (0.3, -0.2, 0.5), (0.01, -0.02, 0.005)
    a, pf = flying({"kind": "wrench_step", "params": {"force_world": list(force), "torque_body": list(torque)}})
    b = Plant(V, position=(0.0, 0.0, -5.0), rotor_speeds=HOVER,
              wrench=ExternalWrench(force_world=force, torque_body=torque))
    run(a, pf, 300)
    b.steps(HOVER, 300)
    assert a.state == pytest.approx(b.state, abs=1e-12)
    assert a.external_force_world == pytest.approx(force) and a.external_torque_body == pytest.approx(torque)


def test_a_payload_adds_weight_and_its_lever_pitches_the_vehicle():
    plant, pf = flying({"kind": "payload", "params": {"mass_kg": 0.1, "com_body": [0.05, 0.0, 0.0]}})
    run(plant, pf, 10)
    m = V.mass + 0.1
    assert plant.velocity[2] == pytest.approx(0.1 * V.g / m * 10 * plant.dt, rel=1e-3)
    # 0.1 kg, 5 cm ahead of the centre: nose-down (negative pitch) torque of 0.1 g 0.05
    assert pf.torque_body == pytest.approx((0.0, -0.1 * V.g * 0.05, 0.0), rel=1e-3)
    assert plant.body_rates[1] < 0


def test_wind_pushes_a_still_vehicle_downwind_through_the_drag_model():
    plant, pf = flying({"kind": "wind", "params": {"mean_ned": [5.0, 0.0, 0.0]}})
    run(plant, pf, 1)
    expected = (V.drag_linear[0] + V.drag_quadratic[0] * 5.0) * 5.0
    assert pf.force_world == pytest.approx((expected, 0.0, 0.0), rel=1e-6)
    assert plant.external_force_world == pytest.approx(pf.force_world)
    assert expected > 0.5                          # 0.66 N: a real push for this vehicle


def test_in_still_air_drag_opposes_the_vehicles_own_motion():
    plant, pf = flying({"kind": "wind"}, velocity=(0.0, -3.0, 0.0))
    run(plant, pf, 1)
    assert pf.force_world[1] == pytest.approx((V.drag_linear[1] + V.drag_quadratic[1] * 3.0) * 3.0, rel=1e-3)


def test_gusts_make_the_drag_vary_and_the_fault_expiring_restores_the_vehicle():
    plant, pf = flying({"kind": "wind", "duration_s": 0.5, "params": {"mean_ned": [5.0, 0, 0], "gust_sigma": 2.0}},
                       {"kind": "rotor_loss", "target": "rotor2", "duration_s": 0.5, "params": {"loss": 0.3}})
    forces = []
    for _ in range(500):
        pf.before_step(plant)
        forces.append(pf.force_world[0])
        plant.step(HOVER)
    assert max(forces) - min(forces) > 0.05
    pf.before_step(plant)
    plant.step(HOVER)
    assert plant.external_force_world == (0.0, 0.0, 0.0) and plant.rotor_deficit[0] == 0.0
    assert [e["event"] for e in pf.schedule.drain_events()] == ["injected", "injected", "expired", "expired"]


def test_a_loss_on_every_rotor_of_a_lagging_vehicle_is_that_vehicle_with_weaker_rotors():
    lagging = V.replaced(motor_tau=0.02)
    faults = [{"kind": "rotor_loss", "target": f"rotor{i}", "params": {"loss": 0.4}} for i in range(1, 5)]
    a, pf = flying(*faults, vehicle=lagging)
    b = Plant(lagging.replaced(c_t=0.6 * V.c_t, c_q=0.6 * V.c_q), position=(0.0, 0.0, -5.0), rotor_speeds=HOVER)
    cmd = (W * 1.3, W * 1.1, W * 1.2, W * 1.25)
    run(a, pf, 200, cmd)
    b.steps(cmd, 200)
    assert a.state == pytest.approx(b.state, rel=1e-12, abs=1e-12)
