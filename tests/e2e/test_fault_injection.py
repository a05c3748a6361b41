"""Faults injected into a flying vehicle, two processes in lockstep, checked in the plant's own log.

One flight carries a timeline of every group (rotor, wind, sensor, both link directions); another takes
faults live over Zenoh while it flies. Each fault must act from the requested step (timeline: the first
step at or after release + onset; live: the step after the request's arrival) and be gone when it
expires or is cleared; the vehicle flies on (a held-back sample or command never stalls the lockstep)."""
import numpy as np
import pytest

from gcs_tools.sitl import SitlOptions, fly
from quav_sitl_plant.faults.service import request
from quav_telemetry import read_log
from quav_wire.transport import free_port

pytestmark = pytest.mark.e2e

MISSION = """
name = "short"
start = [0.0, 0.0, -2.0]
start_yaw = 0.0
[[item]]
kind = "line"
to = [1.0, 0.0, -2.0]
duration = 6.0
hold = 2.0
yaw = 0.0
"""

TIMELINE = """
name = "faulty"
description = "a timeline of every fault group"
start = "paper"
[autopilot]
"estimator.feedback" = true
[[faults]]
kind = "sensor_noise"
target = "gyro"
onset_s = 0.5
duration_s = 1.0
params = { sigma = 0.01 }
[[faults]]
id = "loss"
kind = "rotor_loss"
target = "rotor2"
onset_s = 1.0005
duration_s = 2.0
params = { loss = 0.3 }
[[faults]]
kind = "wind"
onset_s = 3.5
params = { mean_ned = [0.0, 3.0, 0.0], gust_sigma = 1.0 }
[[faults]]
kind = "link_drop"
target = "actuator"
onset_s = 4.0
duration_s = 1.0
params = { p = 0.3 }
[[faults]]
kind = "link_delay"
target = "sensor"
onset_s = 5.0
duration_s = 0.5
params = { samples = 3 }
"""


def _events(log):
    return [m for _, m in log.messages("/plant/faults")]


def _release(log):
    return next(t for t, m in log.messages("/plant/events") if m["kind"] == "release")


def test_a_timeline_of_every_fault_group_acts_at_its_steps_and_the_flight_goes_on(tmp_path):
    (tmp_path / "m.toml").write_text(MISSION)
    (tmp_path / "s.toml").write_text(TIMELINE)
    status, s = fly(SitlOptions(scenario=str(tmp_path / "s.toml"), mission=str(tmp_path / "m.toml"),
                                out=str(tmp_path), free_ports=True, quiet=True))
    assert status == 0 and s["completed"], s.get("outcome")
    log = read_log(tmp_path / "plant.mcap")
    rel = _release(log)
    ev = {(e["id"] if e["id"] == "loss" else e["kind"], e["event"]): e["t"] for e in _events(log)}
    # from the release, on the first step at or after the onset (1.0005 s -> the step at 1.001 s)
    assert ev[("sensor_noise", "injected")] == pytest.approx(rel + 0.5, abs=1e-9)
    assert ev[("sensor_noise", "expired")] == pytest.approx(rel + 1.5, abs=1e-9)
    assert ev[("loss", "injected")] == pytest.approx(rel + 1.001, abs=1e-9)
    assert ev[("loss", "expired")] == pytest.approx(rel + 3.001, abs=1e-9)
    assert ev[("wind", "injected")] == pytest.approx(rel + 3.5, abs=1e-9) and ("wind", "expired") not in ev
    assert ev[("link_drop", "expired")] - ev[("link_drop", "injected")] == pytest.approx(1.0, abs=1e-9)
    assert ev[("link_delay", "injected")] == pytest.approx(rel + 5.0, abs=1e-9)
    # the rotor withholds 30 % of its thrust exactly over the steps the fault acts on (a sample at t
    # is the state after the step that ended at t: the steps from 1.001 s to 3.001 s end in (1.001, 3.001])
    w = log.series("/plant/wrench")
    t, deficit = np.asarray(w["t"]), np.asarray(w["deficit_thrust"])
    on = (t > rel + 1.001 + 1e-9) & (t <= rel + 3.001 + 1e-9)
    assert on.sum() > 150 and (deficit[on] > 0.1).all() and (deficit[~on] == 0.0).all()
    # wind: a drag force that varies, from its onset on
    f_y = np.asarray(w["f_ext"])[:, 1]
    windy = t > rel + 3.5 + 1e-9
    assert (f_y[~windy] == 0.0).all() and f_y[windy].mean() > 0.2 and f_y[windy].std() > 0.01
    ps = s["plant_stats"]
    assert ps["faults"]["active"] == ["wind.body.2"]
    # the truth never left the short mission's path by more than a few centimetres
    assert s["truth_check"]["judged"] and s["truth_check"]["max_position_error_m"] < 0.05
    # scored at the full rate over the mission the autopilot's own numbers cover: one truth sample per
    # control step, and in lockstep the estimate-based peaks are the truth's to the wire's resolution
    tr = s["truth"]
    assert tr["source"] == "full rate" and tr["rate_hz"] == pytest.approx(1000.0)
    assert tr["samples"] == s["samples"]
    assert tr["peak"]["pos"] == pytest.approx(s["peak"]["pos"], abs=1e-5)
    assert tr["rms"]["pos"] == pytest.approx(s["rms"]["pos"], abs=1e-5)
    # per fault: the truth after its onset, and the estimator against the true wrench while it acts
    by_id = {f["id"]: f for f in s["faults"]["faults"]}
    assert len(by_id) == 5 and all(f["truth_after_onset"]["peak_m"] <= tr["peak_m"] + 1e-12
                                   for f in by_id.values())
    force = by_id["loss"]["estimator"]["force"]
    # the withheld thrust (30 % of rotor 2, about 0.5-0.7 N) is found within a few estimator time constants
    assert 0.4 < force["true_peak"] < 1.0 and force["settle_s"] is not None and 0.05 < force["settle_s"] < 0.4


def test_faults_injected_and_cleared_live_over_zenoh_act_from_the_next_step(tmp_path):
    (tmp_path / "m.toml").write_text(MISSION)
    ep = f"tcp/127.0.0.1:{free_port('tcp')}"
    answers = []

    def during(v, pids):
        v.wait(lambda: False, 1.0)
        answers.append(request(ep, 1, {"op": "inject", "fault": {"kind": "rotor_loss", "target": "rotor4",
                                                                 "params": {"loss": 0.2}}}))
        answers.append(request(ep, 1, {"op": "inject", "fault": {"kind": "rotor_loss", "target": "rotor9",
                                                                 "params": {"loss": 0.2}}}))
        v.wait(lambda: False, 1.0)
        answers.append(request(ep, 1, {"op": "clear", "id": answers[0]["fault"]["id"]}))
        answers.append(request(ep, 1, {"op": "list"}))

    status, s = fly(SitlOptions(scenario="S1", mission=str(tmp_path / "m.toml"), out=str(tmp_path),
                                free_ports=True, quiet=True, plant_args=["--fault-endpoint", ep],
                                during_flight=during))
    assert status == 0 and s["completed"]
    inj, bad, cleared, listed = answers
    assert inj["ok"] and not bad["ok"] and "rotor9" in bad["error"] and cleared["ok"] and listed["faults"] == []
    ev = _events(read_log(tmp_path / "plant.mcap"))
    assert [e["event"] for e in ev] == ["injected", "cleared"]
    # answered between two steps at plant time arrived_s: it acts on the step that begins then, the next
    assert ev[0]["t"] == pytest.approx(inj["arrived_s"], abs=1e-9)
    # cleared after the 1 s wait (plus what each request's own Zenoh session took: lockstep flies on meanwhile)
    assert ev[1]["t"] - ev[0]["t"] > 0.9
    w = read_log(tmp_path / "plant.mcap").series("/plant/wrench")
    t, deficit = np.asarray(w["t"]), np.asarray(w["deficit_thrust"])
    on = (t > ev[0]["t"] + 1e-9) & (t <= ev[1]["t"] + 1e-9)
    assert (deficit[on] > 0.05).all() and (deficit[~on] == 0.0).all()
    assert s["plant_stats"]["faults"]["requests"] == {"accepted": 3, "refused": 1}


INJECT_FAILURE, MOTOR, GYRO, OK, WRONG, OFF = 420, 101, 0, 0, 4, 1
SHORTER = MISSION.replace("duration = 6.0", "duration = 3.0").replace("hold = 2.0", "hold = 1.0")


def test_failures_injected_over_mavlink_reach_the_plant_and_act_within_one_step(tmp_path):
    """MAV_CMD_INJECT_FAILURE from a ground station: DENIED while SYS_FAILURE_EN = 0; set to 1 (live), a
    motor fault (WRONG: rotor 1 loses half its thrust) and a sensor fault (gyro WRONG: +0.1 rad/s on x)
    travel to the plant with the next actuator reply and act from the step that begins at their arrival
    there; FAILURE_TYPE_OK removes each; a motor the vehicle does not have is refused with the reason."""
    (tmp_path / "m.toml").write_text(SHORTER)
    got, imu = {}, []

    def during(v, pids):
        v._listeners.append(lambda m: imu.append((v.vehicle_time, m.xgyro)) if m.get_type() == "HIGHRES_IMU" else None)
        assert v.command(511, (105, 20000)) == 0                       # HIGHRES_IMU at 50 Hz: the gyro
        v.wait(lambda: False, 0.5)
        n = len(v.texts)
        got["denied"] = v.command(INJECT_FAILURE, (MOTOR, WRONG, 1))
        v.wait(lambda: len(v.texts) > n, 0.5)
        got["denied_text"] = [t for _, _, t in v.texts[n:]]
        got["param"] = v.set_param("SYS_FAILURE_EN", 1)[0]
        got["motor"] = v.command(INJECT_FAILURE, (MOTOR, WRONG, 1))
        got["gyro"] = v.command(INJECT_FAILURE, (GYRO, WRONG, 0))
        n = len(v.texts)
        got["motor7"] = v.command(INJECT_FAILURE, (MOTOR, OFF, 7))
        v.wait(lambda: len(v.texts) > n, 0.5)
        got["motor7_text"] = [t for _, _, t in v.texts[n:]]
        v.wait(lambda: False, 1.0)
        got["gyro_on"] = v.vehicle_time
        got["motor_ok"] = v.command(INJECT_FAILURE, (MOTOR, OK, 1))
        got["gyro_ok"] = v.command(INJECT_FAILURE, (GYRO, OK, 0))
        got["gyro_off"] = v.vehicle_time
        v.wait(lambda: False, 0.5)

    status, s = fly(SitlOptions(scenario="S1", mission=str(tmp_path / "m.toml"), out=str(tmp_path),
                                free_ports=True, quiet=True, during_flight=during))
    assert status == 0 and s["completed"], s.get("outcome")
    assert got["denied"] == 2 and any("SYS_FAILURE_EN" in t for t in got["denied_text"]), got
    assert got["param"] and (got["motor"], got["gyro"], got["motor_ok"], got["gyro_ok"]) == (0, 0, 0, 0), got
    assert got["motor7"] == 2 and any("not 7" in t for t in got["motor7_text"]), got
    plant = read_log(tmp_path / "plant.mcap")
    commands = [(t, m) for t, m in plant.messages("/plant/events") if m["kind"] == "fault_command"]
    assert [(m["unit"], m["type"], m["result"]) for _, m in commands] == [
        ("SYSTEM_MOTOR", "WRONG", "ACCEPTED"), ("SENSOR_GYRO", "WRONG", "ACCEPTED"),
        ("SYSTEM_MOTOR", "OFF", "DENIED"), ("SYSTEM_MOTOR", "OK", "ACCEPTED"), ("SENSOR_GYRO", "OK", "ACCEPTED")]
    ev = {(e["id"], e["event"]): e["t"] for e in _events(plant)}
    assert set(ev) == {("mavlink.motor.1", "injected"), ("mavlink.motor.1", "cleared"),
                       ("mavlink.gyro.1", "injected"), ("mavlink.gyro.1", "cleared")}
    arrived = [t for t, _ in commands]
    # each acts on (or is gone from) the step that begins at its arrival at the plant
    assert ev[("mavlink.motor.1", "injected")] == pytest.approx(arrived[0], abs=1e-9)
    assert ev[("mavlink.gyro.1", "injected")] == pytest.approx(arrived[1], abs=1e-9)
    assert ev[("mavlink.motor.1", "cleared")] == pytest.approx(arrived[3], abs=1e-9)
    assert ev[("mavlink.gyro.1", "cleared")] == pytest.approx(arrived[4], abs=1e-9)
    # the rotor withholds thrust over exactly those steps (a logged state ends the step before it)
    w = plant.series("/plant/wrench")
    t, deficit = np.asarray(w["t"]), np.asarray(w["deficit_thrust"])
    on = (t > ev[("mavlink.motor.1", "injected")] + 1e-9) & (t <= ev[("mavlink.motor.1", "cleared")] + 1e-9)
    assert on.sum() > 50 and (deficit[on] > 0.3).all() and (deficit[~on] == 0.0).all()
    # the gyro the vehicle received read 0.1 rad/s more on x while the fault acted, and not after
    rates = np.asarray([x for tv, x in imu if ev[("mavlink.gyro.1", "injected")] + 0.05 < tv < got["gyro_on"]])
    after = np.asarray([x for tv, x in imu if tv > got["gyro_off"] + 0.05])
    assert len(rates) > 20 and len(after) > 10 and abs(rates.mean() - 0.1) < 0.02 and abs(after.mean()) < 0.02
    # how long from the vehicle taking the command (its log) to the plant step the fault acts at
    ap = read_log(tmp_path / "autopilot.mcap")
    taken = [t for t, m in ap.messages("/autopilot/events")
             if m.get("kind") == "failure_injection" and m["stage"] == "requested"]
    lat = [ev[("mavlink.motor.1", "injected")] - taken[0], ev[("mavlink.gyro.1", "injected")] - taken[1]]
    print(f"INJECT_FAILURE latency, vehicle took it -> plant step it acts at: {[round(x * 1e3, 3) for x in lat]} ms")
    assert all(0.0 < x <= 0.002 + 1e-9 for x in lat), lat
