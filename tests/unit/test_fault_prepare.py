"""HilLink.prepare sets a step's fault terms while the autopilot computes, before its reply has come: the
plant must fly exactly as if they were set on the reply's arrival (advance without prepare), through
everything that can come between the two: the release, a MAV_CMD_INJECT_FAILURE riding with the reply
(while wind blows, so a step whose terms are set twice must not draw its gusts twice), a Zenoh-style
request, link faults that start on a command never sent, and sensor noise drawn ahead."""
from __future__ import annotations

from quav_sitl_plant.dynamics import Plant
from quav_sitl_plant.faults import FaultSchedule, parse_fault
from quav_sitl_plant.faults.apply import PlantFaults
from quav_sitl_plant.hil import HilLink
from quav_sitl_plant.sensors import SensorSuite, load_sensor_config
from quav_sitl_plant.vehicle import load_vehicle
from quav_wire import Encoder
from quav_wire import hil_commands as hc

V = load_vehicle()
AP = Encoder(1, 1)
U = V.hover_omega / V.omega_max

FAULTS = [
    {"kind": "rotor_loss", "target": "rotor1", "onset_s": 0.02, "duration_s": 0.1, "params": {"loss": 0.2}},
    {"kind": "motor_lag", "target": "rotor4", "onset_s": 0.0, "params": {"tau_s": 0.01}},
    {"kind": "rotor_stuck", "target": "rotor2", "onset_s": 0.15, "duration_s": 0.03},
    {"kind": "wrench_sine", "onset_s": 0.01, "params": {"torque_body": [0.001, 0.0, 0.0], "freq_hz": 2.0}},
    {"kind": "wind", "onset_s": 0.0, "params": {"mean_ned": [3.0, 1.0, 0.0], "gust_sigma": 1.0, "altitude_m": 2.0}},
    {"kind": "payload", "onset_s": 0.05, "params": {"mass_kg": 0.05, "com_body": [0.01, 0.0, 0.02]}},
    {"kind": "sensor_noise", "target": "gyro", "onset_s": 0.0, "params": {"sigma": 0.01}},
    {"kind": "sensor_bias", "target": "gyro", "onset_s": 0.06, "duration_s": 0.04, "params": {"bias": [0.01, 0, 0]}},
    {"kind": "sensor_stuck", "target": "gyro", "onset_s": 0.12, "duration_s": 0.01},
    {"kind": "sensor_noise", "target": "mag", "onset_s": 0.0, "params": {"sigma": 0.01}},
    {"kind": "sensor_noise", "target": "odometry", "onset_s": 0.03, "params": {"sigma": 0.01}},
    {"kind": "link_drop", "target": "actuator", "onset_s": 0.04, "duration_s": 0.1, "params": {"p": 0.3}},
    {"kind": "link_delay", "target": "actuator", "onset_s": 0.16, "duration_s": 0.02, "params": {"samples": 2}},
    {"kind": "wrench_step", "onset_s": 0.0, "from_release": False, "params": {"force_world": [0.0, 0.05, 0.0]}},
]


def fly(prepared: bool, steps: int = 220) -> tuple[list[bytes], tuple]:
    """The datagrams a lockstep plant sends and its final state. Disarmed for 20 replies, then armed
    and auto (the release); a MAVLink 'motor 3 off' rides with reply 90 and 'motor 3 ok' with 140; a
    request (as the Zenoh service makes) is injected between a prepare and its reply at step 110. The
    command changes every step, so a link fault's first held command must be this step's."""
    plant = Plant(V, 0.001, position=(0.0, 0.0, -2.0), held=True)
    sensors = SensorSuite(load_sensor_config())
    link = HilLink(plant, sensors)
    sch = FaultSchedule([parse_fault(f) for f in FAULTS], seed=7, dt=plant.dt)
    link.attach_faults(PlantFaults(sch, V))
    sent = [link.sample()]
    for k in range(steps):
        if prepared:
            link.prepare()
        if k == 110:
            sch.inject(parse_fault({"kind": "link_drop", "target": "actuator", "duration_s": 0.01,
                                     "params": {"p": 0.5}}), plant.t)
        t = link.time_us
        u = U * (1.0 + 0.01 * (k % 3 - 1))
        reply = AP.hil_actuator_controls(t, (u, U, U, U), 0 if k < 20 else 128 | 4, 1)
        if k in (90, 140):
            reply += AP.frame(76, hc.pack_command_long(420, (101, 1 if k == 90 else 0, 3), 1, 200, 0), 152)
        assert link.feed(reply, None, t)
        link.advance()
        sent.append(link.sample())
    return sent, plant.state


def test_fault_terms_set_ahead_fly_the_same_plant_to_the_bit():
    ahead, x_ahead = fly(prepared=True)
    on_reply, x_on_reply = fly(prepared=False)
    assert x_ahead == x_on_reply
    first = next((k for k, (a, b) in enumerate(zip(ahead, on_reply)) if a != b), None)
    assert first is None, f"sample {first} differs"


def test_the_flight_is_faulted_at_all():
    """The comparison above would pass on a plant the faults never reached: they do reach it."""
    faulted, x = fly(prepared=True)
    plant = Plant(V, 0.001, position=(0.0, 0.0, -2.0), held=True)
    link = HilLink(plant, SensorSuite(load_sensor_config()))
    clean = [link.sample()]
    for k in range(220):
        t = link.time_us
        u = U * (1.0 + 0.01 * (k % 3 - 1))
        link.feed(AP.hil_actuator_controls(t, (u, U, U, U), 0 if k < 20 else 128 | 4, 1), None, t)
        link.advance()
        clean.append(link.sample())
    assert x != plant.state
    assert all(a != b for a, b in zip(faulted[21:], clean[21:]))      # every sample after the release
