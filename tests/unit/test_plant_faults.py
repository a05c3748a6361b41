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


def test_a_rotor_stuck_at_a_given_speed_holds_it_whatever_the_command():
    """speed_frac used to be ignored: the 'stuck' rotor followed its command (the fault matrix showed no
    effect at all)."""
    plant, pf = flying({"kind": "rotor_stuck", "target": "rotor1", "params": {"speed_frac": 0.15}})
    for cmd in ((300.0,) * 4, (W,) * 4):
        run(plant, pf, 1, cmd=cmd)
        assert plant.rotor_speeds[0] == pytest.approx(0.15 * V.omega_max) and plant.rotor_speeds[1] == cmd[1]
    assert plant.rotor_faults_active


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


# ---------------------------------------------------------------------- sensor faults in the sensor suite

def _sensors(*faults):
    from quav_sitl_plant.sensors import SensorSuite, sensor_config
    quiet = {"imu": {"accel_noise": 0.0, "gyro_noise": 0.0, "accel_bias": [0, 0, 0], "gyro_bias": [0, 0, 0]},
             "mag": {"noise": 0.0}, "baro": {"noise_hpa": 0.0}, "gps": {"pos_noise_m": 0.0, "alt_noise_m": 0.0,
                                                                        "vel_noise_ms": 0.0}}
    suite = SensorSuite(sensor_config(quiet))
    sch = FaultSchedule([parse_fault(f) for f in faults])
    sch.advance(0.0, 0.0)
    suite.channels = sch.sensors
    return suite


X = (0.0, 0.0, -5.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.01, 0.02, 0.03)
SF = (0.0, 0.0, -9.81)


def test_imu_and_baro_faults_change_the_hil_sensor_values_and_flags():
    clean = _sensors().hil_sensor(0, X, SF)
    s = _sensors({"kind": "sensor_bias", "target": "accel", "params": {"bias": [0.5, 0, 0]}},
                 {"kind": "sensor_off", "target": "gyro"},
                 {"kind": "sensor_bias", "target": "baro", "params": {"bias": [-2.0, 0, 0]}})
    v = s.hil_sensor(0, X, SF)
    assert v[0] == pytest.approx(clean[0] + 0.5) and v[1:3] == clean[1:3]
    assert v[13] & 0x038 == 0 and clean[13] & 0x038 == 0x038          # gyro fields not updated
    assert v[9] == pytest.approx(clean[9] - 2.0) and v[11] > clean[11]  # lower pressure: higher altitude


def test_gps_faults_jump_degrade_lose_the_fix_or_silence_it():
    clean = _sensors().gps(0, X)
    jumped = _sensors({"kind": "gps_jump", "params": {"offset_ned": [111.0, 0.0, 0.0]}}).gps(0, X)
    assert jumped[1] - clean[1] == pytest.approx(111.0 / 6371000.0 * 180 / math.pi * 1e7, abs=1)
    degraded = _sensors({"kind": "gps_degrade", "params": {"fix_type": 2, "satellites": 4}}).gps(0, X)
    assert (degraded[0], degraded[-1]) == (2, 4)
    assert _sensors({"kind": "gps_fix_loss"}).gps(0, X)[0] == 0
    assert _sensors({"kind": "sensor_off", "target": "gps"}).gps(0, X) is None


def test_a_fault_cleared_between_steps_leaves_the_plant_nominal_from_the_next_step():
    plant, pf = flying({"kind": "rotor_loss", "target": "rotor1", "params": {"loss": 0.5}})
    run(plant, pf, 3)
    assert plant.rotor_faults_active
    pf.schedule.clear("rotor_loss.rotor1.1", plant.t)          # a live request, outside advance()
    assert pf.before_step(plant) and not plant.rotor_faults_active
    assert [e["event"] for e in pf.schedule.drain_events()] == ["injected", "cleared"]


def test_the_accelerometer_under_physical_faults_reads_the_plants_own_specific_force():
    """The HIL link's cheap specific force (delivered thrust, current mass, fault forces) is the plant's."""
    from quav_sitl_plant.sensors import specific_force_body
    plant, pf = flying({"kind": "rotor_loss", "target": "rotor2", "params": {"loss": 0.4}},
                       {"kind": "payload", "params": {"mass_kg": 0.1, "com_body": [0.02, 0.0, 0.0]}},
                       {"kind": "wind", "params": {"mean_ned": [4.0, 1.0, 0.0], "gust_sigma": 1.0}},
                       {"kind": "wrench_sine", "params": {"force_world": [0.2, -0.1, 0.3], "freq_hz": 2.0}})
    run(plant, pf, 300, (W * 1.05, W * 0.95, W, W * 1.02))
    assert plant.rotor_faults_active and plant.mass == pytest.approx(V.mass + 0.1)
    fast = specific_force_body(plant.state, plant.effective_rotor_speeds, False, plant.external_force_world,
                               V.c_t, plant.mass, V.g)
    assert fast == pytest.approx(plant.specific_force_body, rel=1e-12, abs=1e-12)
    assert abs(fast[2] - specific_force_body(plant.state, plant.rotor_speeds, False, plant.external_force_world,
                                             V.c_t, plant.mass, V.g)[2]) > 0.1     # the loss is in it


def test_the_faults_gaussian_stream_draws_exactly_what_rng_gauss_would():
    import random
    from quav_sitl_plant.faults.wind import gauss_stream
    a, b = random.Random(3), random.Random(3)
    a.gauss(0.0, 1.0)
    b.gauss(0.0, 1.0)                    # an odd number drawn: the pair's second one is cached
    normal = gauss_stream(b).__next__
    assert [a.gauss(0.0, 1.0) for _ in range(1001)] == [normal() for _ in range(1001)]


def test_the_winds_step_is_its_dryden_axes_driven_by_rng_gauss():
    import random
    from quav_sitl_plant.faults.wind import Wind
    fast, ref = Wind((5, 1, 0), 2.0, 3.0, 0.001, seed=11), Wind((5, 1, 0), 2.0, 3.0, 0.001, seed=11)
    rng = ref.rng
    for _ in range(2000):
        u, v, w = (ax.step(rng) for ax in ref.axes)
        g = (ref.cu * u - ref.su * v, ref.su * u + ref.cu * v, w)
        assert fast.step() == (5.0 + g[0], 1.0 + g[1], 0.0 + g[2])


def test_a_gps_fix_loss_flags_the_position_it_still_carries_unknown():
    """HIL_GPS eph / epv UINT16_MAX (unknown) with fix_type 0, as the catalogue says ("flagged invalid"):
    the plant used to send them at their healthy 100 cm."""
    clean = _sensors().gps(0, X)
    lost = _sensors({"kind": "gps_fix_loss"}).gps(0, X)
    assert (lost[0], lost[4], lost[5], lost[-1]) == (0, 65535, 65535, 0) and clean[4:6] == (100, 100)
    assert lost[1:4] == clean[1:4]


def test_faulted_sensor_samples_are_noted_clean_and_as_sent_only_when_asked():
    s = _sensors({"kind": "sensor_bias", "target": "accel", "params": {"bias": [0.5, 0, 0]}},
                 {"kind": "sensor_off", "target": "gyro"}, {"kind": "gps_degrade", "params": {"fix_type": 2}})
    s.hil_sensor(0, X, SF)
    assert s.fault_samples is None                       # not asked: nothing kept
    s.fault_samples = []
    s.hil_sensor(1000, X, SF)
    s.gps(100000, X)
    (t, unit, clean, sent, fresh, *_), gyro, gps = s.fault_samples
    assert (t, unit, fresh) == (0.001, "accel", True) and sent[0] == pytest.approx(clean[0] + 0.5)
    assert gyro[1] == "gyro" and gyro[4] is False
    assert gps[1] == "gps" and gps[4] is True and gps[5:] == (2, 10) and gps[2] == gps[3]


def test_a_stuck_or_delayed_gps_repeats_its_whole_fix_velocity_included():
    """The plant used to hold only the position: a 'stuck' GPS went on reporting the vehicle's velocity."""
    moving = X[:3] + (2.0, -1.0, 0.5) + X[6:]
    faster = X[:3] + (4.0, 1.0, -0.5) + X[6:]
    s = _sensors({"kind": "sensor_stuck", "target": "gps"})
    first = s.gps(0, moving)
    later = s.gps(100000, faster)
    assert later[6:11] == first[6:11] and first[7:10] == (200, -100, 50)      # vel, vn, ve, vd, cog held
    d = _sensors({"kind": "sensor_delay", "target": "gps", "params": {"samples": 1}})
    d.gps(0, moving)
    d.gps(100000, faster)
    assert d.gps(200000, X)[7:10] == (400, 100, -50)                          # one sample late
    b = _sensors({"kind": "sensor_bias", "target": "gps", "params": {"bias": [1.0, 0.0, 0.0]}})
    assert b.gps(0, moving)[7:10] == (200, -100, 50)                           # a bias moves the position only
