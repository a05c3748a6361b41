"""Every fault kind injected into a flying vehicle, by every way in, two processes in lockstep, each checked
in the plant's own log (fault_checks.py: one check per kind of the catalogue).

Three short flights: a scenario timeline of every kind (the sensor kinds on every unit), every kind live
over Zenoh (batched requests), and every (unit, type) pair of the MAVLink mapping table over
MAV_CMD_INJECT_FAILURE (the others refused with the plant's reason). Each fault must act from the requested
step (timeline: the first step at or after release + onset; live: the step that begins at the request's
arrival), show its effect there, and be gone when it expires or is cleared; the vehicle flies on."""
import math

import numpy as np
import pytest

from gcs_tools.sitl import SitlOptions, fly
from quav_sitl_plant.faults import mavlink_map
from quav_sitl_plant.faults.catalogue import KINDS, SENSORS
from quav_sitl_plant.faults.schedule import MAX_FAULTS
from quav_sitl_plant.faults.service import FaultClient
from quav_telemetry import read_log
from quav_wire.transport import free_port

import fault_checks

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

SHORTER = MISSION.replace("duration = 6.0", "duration = 3.0").replace("hold = 2.0", "hold = 1.0")
PLANT_LOG = ["--log-rate", "1000"]      # the plant's /plant/wrench at every step: each effect from its step

# Every kind, each with a representative target (the sensor kinds on every unit) and parameters small
# enough, and windows short enough, that the short mission completes. Faults of one lane follow each other
# (non-overlapping where their effects would mix: rotors and wrenches, the battery, the link, each sensor
# unit); the lanes run side by side. The rotor loss "loss" stays long enough for the estimator's score.
PHYSICAL = [  # (kind, target, params, duration_s)
    ("rotor_loss", "rotor2", {"loss": 0.3}, 0.6),
    ("rotor_off", "rotor1", {}, 0.03),
    ("rotor_stuck", "rotor3", {}, 0.03),
    ("rotor_max_speed", "rotor4", {"frac": 0.2}, 0.05),
    ("motor_lag", "rotor1", {"tau_s": 0.05}, 0.3),
    ("wrench_step", "body", {"force_world": [0.3, 0.0, 0.0], "torque_body": [0.0, 0.0, 0.005]}, 0.3),
    ("wrench_ramp", "body", {"force_world": [0.0, 0.4, 0.0], "torque_body": [0.002, 0.0, 0.0], "ramp_s": 0.2}, 0.3),
    ("wrench_sine", "body", {"force_world": [0.0, 0.0, 0.3], "torque_body": [0.0, 0.003, 0.0], "freq_hz": 5.0,
                             "phase_deg": 30.0}, 0.3),
    ("wind", "body", {"mean_ned": [0.0, 3.0, 0.0], "gust_sigma": 1.0}, 0.3),
    ("payload", "body", {"mass_kg": 0.05, "com_body": [0.02, 0.0, 0.0]}, 0.3),
]
BATTERY = [("battery_capacity_loss", "battery", {"loss": 0.5}, 0.6),
           ("battery_cell_fail", "battery", {"cells": 1}, 0.4),
           ("battery_drain", "battery", {"factor": 50.0}, 0.6)]
LINK = [("link_delay", "sensor", {"samples": 3}, 0.2), ("link_drop", "actuator", {"p": 0.3}, 0.3),
        ("link_duplicate", "sensor", {"p": 0.3}, 0.2), ("link_reorder", "actuator", {"p": 0.3}, 0.2)]
# per unit: noise sigma, bias, drift rate, garbage, delay samples, window; in the unit's own units
UNIT = {"accel": (0.5, [0.3, -0.2, 0.1], [1.0, 0.0, -1.0], {"values": "random", "scale": 50.0}, 5, 0.1),
        "gyro": (0.05, [0.05, 0.0, -0.02], [0.5, 0.2, 0.0], {"values": "nan"}, 5, 0.1),
        "mag": (0.01, [0.05, 0.0, 0.01], [0.2, 0.0, 0.0], {"values": "random", "scale": 2.0}, 3, 0.12),
        "baro": (0.5, [-1.0, 0.0, 0.0], [2.0, 0.0, 0.0], {"values": "random", "scale": 100.0}, 3, 0.25),
        "gps": (0.5, [1.0, 0.0, 0.0], [1.0, 0.5, 0.0], {"values": "random", "scale": 1000.0}, 1, 0.25),
        "odometry": (0.002, [0.01, 0.0, 0.0], [0.1, 0.0, 0.0], {"values": "nan"}, 5, 0.03)}
GPS_ONLY = [("gps_fix_loss", "gps", {}, 0.25), ("gps_jump", "gps", {"offset_ned": [5.0, -2.0, 1.0]}, 0.25),
            ("gps_degrade", "gps", {"fix_type": 2, "satellites": 4}, 0.25)]


def _sensor_lane(unit):
    sigma, bias, rate, garbage, samples, d = UNIT[unit]
    lane = [("sensor_off", unit, {}, d), ("sensor_stuck", unit, {}, d), ("sensor_noise", unit, {"sigma": sigma}, d),
            ("sensor_bias", unit, {"bias": bias}, d), ("sensor_drift", unit, {"rate": rate}, d),
            ("sensor_garbage", unit, garbage, d), ("sensor_delay", unit, {"samples": samples}, d)]
    return lane + (GPS_ONLY if unit == "gps" else [])


# (lane, first onset [s from release], gap between its faults [s]); the odometry faults (the state the
# vehicle flies on) start after the rotor loss has been scored and leave it time to recover between them;
# the link's after the rotor speed faults (a held command would mix with theirs)
LANES = [(PHYSICAL, 0.3005, 0.05), (BATTERY, 0.3, 0.1), (LINK, 1.6, 0.1)] + \
        [(_sensor_lane(u), 1.2 if u == "odometry" else 0.3, 0.3 if u == "odometry" else 0.05) for u in UNIT]


def timeline():
    """[(fault id, kind, target, params, onset_s, duration_s)] of every lane."""
    out = []
    for lane, t, gap in LANES:
        for kind, target, params, d in lane:
            out.append((f"{kind}.{target}", kind, target, params, round(t, 6), d))
            t += d + gap
    return out


def _toml(v):
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml(x)}" for k, x in v.items()) + " }"
    if isinstance(v, str):
        return f'"{v}"'
    return repr(v) if not isinstance(v, list) else "[" + ", ".join(_toml(x) for x in v) + "]"


def timeline_toml():
    text = 'name = "every_kind"\ndescription = "every fault kind"\nstart = "paper"\n' \
           '[autopilot]\n"estimator.feedback" = true\n'
    for fid, kind, target, params, onset, d in timeline():
        text += (f'[[faults]]\nid = "{fid}"\nkind = "{kind}"\ntarget = "{target}"\nonset_s = {onset!r}\n'
                 f'duration_s = {d!r}\nparams = {_toml(params)}\n')
    return text


def test_the_kind_table_covers_the_catalogue():
    """A kind added to the catalogue without a check (or a row in the timeline) fails here."""
    assert set(fault_checks.CHECKS) == set(KINDS), f"kinds without a check: {set(KINDS) - set(fault_checks.CHECKS)}"
    assert {kind for _, kind, *_ in timeline()} == set(KINDS)
    flown = {(kind, target) for _, kind, target, *_ in timeline()}
    assert {(k, u) for k in KINDS if KINDS[k].group == "sensor" for u in SENSORS} <= flown
    assert len(timeline()) <= MAX_FAULTS
    assert {kind for kind, *_ in zenoh_faults()} == set(KINDS)


def _events(log):
    return [m for _, m in log.messages("/plant/faults")]


def _release(log):
    return next(t for t, m in log.messages("/plant/events") if m["kind"] == "release")


def test_a_timeline_of_every_fault_kind_acts_at_its_steps_and_the_flight_goes_on(tmp_path):
    (tmp_path / "m.toml").write_text(SHORTER)
    (tmp_path / "s.toml").write_text(timeline_toml())
    status, s = fly(SitlOptions(scenario=str(tmp_path / "s.toml"), mission=str(tmp_path / "m.toml"),
                                out=str(tmp_path), free_ports=True, quiet=True, plant_args=PLANT_LOG))
    assert status == 0 and s["completed"], s.get("outcome")
    plant = fault_checks.Plant(tmp_path / "plant.mcap")
    log = plant.log
    rel = _release(log)
    dt = plant.dt
    windows = plant.windows_by_id()
    faults = timeline()
    assert set(windows) == {fid for fid, *_ in faults}
    for fid, kind, target, params, onset, d in faults:
        w = windows[fid]
        # from the release, on the first step at or after the onset (0.3005 s -> the step at 0.301 s),
        # expired on the first step at or after onset + duration
        t_on = math.ceil((rel + onset) / dt - 1e-6) * dt
        assert w.t_on == pytest.approx(t_on, abs=1e-9), fid
        assert w.end_event["event"] == "expired" and w.t_off == pytest.approx(t_on + d, abs=1e-9), fid
        fault_checks.CHECKS[kind](plant, w)
    fault_checks.check_gone(plant, windows.values())
    ps = s["plant_stats"]
    assert ps["faults"]["active"] == [] and ps["faults"]["pending"] == []
    # the truth never left the short mission's path by more than a few centimetres
    assert s["truth_check"]["judged"] and s["truth_check"]["max_position_error_m"] < 0.05
    # scored at the full rate over the mission the autopilot's own numbers cover (its odometry lied
    # here: the estimate-based peaks are compared with the truth's in the Zenoh flight, which has none)
    tr = s["truth"]
    assert tr["source"] == "full rate" and tr["rate_hz"] == pytest.approx(1000.0)
    assert tr["samples"] == s["samples"]
    # per fault: the truth after its onset, and the estimator against the true wrench while it acts
    by_id = {f["id"]: f for f in s["faults"]["faults"]}
    assert set(by_id) == set(windows) and all(f["truth_after_onset"]["peak_m"] <= tr["peak_m"] + 1e-12
                                              for f in by_id.values())
    force = by_id["rotor_loss.rotor2"]["estimator"]["force"]
    # the withheld thrust (30 % of rotor 2, about 0.5-0.7 N) is found within a few estimator time constants
    assert 0.4 < force["true_peak"] < 1.0 and force["settle_s"] is not None and 0.05 < force["settle_s"] < 0.4


# Live over Zenoh: batches of requests sent together (one session), each fault cleared after its hold
# [s of vehicle time]; a batch's faults are of different lanes (their effects do not mix). No odometry
# fault (the timeline and MAVLink flights have them): this flight also compares the autopilot's own
# numbers with the truth's.
ZENOH_BATCHES = [
    [("rotor_loss", "rotor4", {"loss": 0.2}, 0.15), ("battery_capacity_loss", "battery", {"loss": 0.5}, 0.15),
     ("link_delay", "actuator", {"samples": 3}, 0.15), ("sensor_noise", "accel", {"sigma": 0.5}, 0.15),
     ("sensor_off", "gyro", {}, 0.15), ("sensor_stuck", "mag", {}, 0.15),
     ("sensor_bias", "baro", {"bias": [-1.0, 0.0, 0.0]}, 0.15),
     ("gps_fix_loss", "gps", {}, 0.15)],
    [("motor_lag", "rotor1", {"tau_s": 0.05}, 0.15), ("battery_cell_fail", "battery", {"cells": 1}, 0.15),
     ("link_drop", "sensor", {"p": 0.3}, 0.15), ("sensor_garbage", "accel", {"values": "random", "scale": 50.0}, 0.15),
     ("sensor_drift", "gyro", {"rate": [0.5, 0.0, 0.0]}, 0.15),
     ("gps_jump", "gps", {"offset_ned": [3.0, 0.0, 0.0]}, 0.15)],
    [("wrench_step", "body", {"force_world": [0.3, 0.0, 0.0]}, 0.15),
     ("battery_drain", "battery", {"factor": 50.0}, 0.15),
     ("link_duplicate", "actuator", {"p": 0.3}, 0.15), ("gps_degrade", "gps", {"fix_type": 2, "satellites": 4}, 0.15),
     ("sensor_delay", "gyro", {"samples": 5}, 0.15)],
    [("wrench_ramp", "body", {"force_world": [0.0, 0.4, 0.0], "ramp_s": 0.1}, 0.15),
     ("link_reorder", "sensor", {"p": 0.3}, 0.15)],
    [("wrench_sine", "body", {"torque_body": [0.0, 0.0, 0.005], "freq_hz": 10.0}, 0.15)],
    [("wind", "body", {"mean_ned": [3.0, 0.0, 0.0], "gust_sigma": 1.0}, 0.15)],
    [("payload", "body", {"mass_kg": 0.05, "com_body": [0.02, 0.0, 0.0]}, 0.15)],
    [("rotor_max_speed", "rotor3", {"frac": 0.2}, 0.05)],
    [("rotor_off", "rotor2", {}, 0.03)],
    [("rotor_stuck", "rotor3", {}, 0.03)],
]


def zenoh_faults():
    return [item for batch in ZENOH_BATCHES for item in batch]


def test_every_fault_kind_injected_and_cleared_live_over_zenoh_acts_from_the_step_of_its_arrival(tmp_path):
    (tmp_path / "m.toml").write_text(SHORTER)
    ep = f"tcp/127.0.0.1:{free_port('tcp')}"
    answers, clears, other = [], {}, {}

    def during(v, pids):
        v.wait(lambda: False, 0.5)
        with FaultClient(ep, 1) as client:
            other["bad"] = client.batch([{"op": "inject", "fault": {"kind": "rotor_loss", "target": "rotor9",
                                                                     "params": {"loss": 0.2}}}])[0]
            for batch in ZENOH_BATCHES:
                got = client.batch([{"op": "inject", "fault": {"kind": k, "target": t, "params": p}}
                                    for k, t, p, _ in batch])
                t0 = v.vehicle_time
                answers.extend(got)
                for hold in sorted({h for *_, h in batch}):
                    v.wait(lambda: False, hold - (v.vehicle_time - t0))
                    ids = [a["fault"]["id"] for a, (*_, h) in zip(got, batch) if h == hold and a["ok"]]
                    for fid, a in zip(ids, client.batch([{"op": "clear", "id": i} for i in ids])):
                        clears[fid] = a
                v.wait(lambda: False, 0.1)
            other["list"] = client.batch([{"op": "list"}])[0]

    status, s = fly(SitlOptions(scenario="S1", mission=str(tmp_path / "m.toml"), out=str(tmp_path),
                                free_ports=True, quiet=True, plant_args=["--fault-endpoint", ep, *PLANT_LOG],
                                during_flight=during))
    assert status == 0 and s["completed"], s.get("outcome")
    assert all(a["ok"] for a in answers), [a for a in answers if not a["ok"]]
    assert not other["bad"]["ok"] and "rotor9" in other["bad"]["error"] and other["list"]["faults"] == []
    assert len(answers) == len(zenoh_faults()) and all(c["ok"] for c in clears.values())
    plant = fault_checks.Plant(tmp_path / "plant.mcap")
    windows = plant.windows_by_id()
    assert set(windows) == set(clears) == {a["fault"]["id"] for a in answers}
    for a in answers:
        w = windows[a["fault"]["id"]]
        # answered between two steps at plant time arrived_s: it acts on the step that begins then, and
        # the clear likewise
        assert w.t_on == pytest.approx(a["arrived_s"], abs=1e-9), w.id
        assert w.end_event["event"] == "cleared" and w.t_off == pytest.approx(clears[w.id]["arrived_s"], abs=1e-9)
        fault_checks.CHECKS[w.kind](plant, w)
    fault_checks.check_gone(plant, windows.values())
    n = len(answers)
    # no odometry fault here: in lockstep the estimate-based peaks are the truth's to the wire's resolution
    tr = s["truth"]
    assert tr["source"] == "full rate" and tr["samples"] == s["samples"]
    assert tr["peak"]["pos"] == pytest.approx(s["peak"]["pos"], abs=1e-5)
    assert tr["rms"]["pos"] == pytest.approx(s["rms"]["pos"], abs=1e-5)
    assert s["truth_check"]["judged"] and s["truth_check"]["max_position_error_m"] < 0.05
    assert s["plant_stats"]["faults"]["requests"] == {"accepted": 2 * n + 1, "refused": 1}


INJECT_FAILURE = 420
OK, OFF, STUCK, GARBAGE, WRONG, SLOW, DELAYED = 0, 1, 2, 3, 4, 5, 6
GYRO, ODOMETRY, GPS = ({v: k for k, v in mavlink_map.SENSOR_UNITS.items()}[u] for u in ("gyro", "odometry", "gps"))


def _mavlink_pairs():
    """Every (unit, type) the mapping table has (translate accepts: [(unit, type, faults)]), and the
    refused ones of the units it simulates plus one command to each unit it does not ([(unit, type,
    reason)]), both from quav_sitl_plant/faults/mavlink_map.py itself."""
    supported, refused = [], []
    for unit in sorted(mavlink_map.UNIT_NAMES):
        for typ in sorted(mavlink_map.TYPE_NAMES):
            if typ == OK:
                continue
            inst = 1
            try:
                faults, _ = mavlink_map.translate(unit, typ, inst)
            except mavlink_map.Unsupported as exc:
                simulated = unit in mavlink_map.SENSOR_UNITS or unit in (mavlink_map.MOTOR, mavlink_map.BATTERY)
                if simulated or typ == OFF:
                    refused.append((unit, typ, f"{exc.field}: {exc.problem}"))
                continue
            supported.append((unit, typ, faults))
    return supported, refused


# Every supported pair is flown. (Odometry GARBAGE, +-100 m of random position, lost the vehicle in 16 ms
# before the position gate FS_ODOM_GATE refused such samples; now the vehicle rides its few ms out.)
NOT_IN_FLIGHT: set = set()


def _mavlink_batches(supported):
    """Batches of commands to different units (a lane per unit), each with its hold [s of vehicle time]:
    any odometry fault (the state the vehicle flies on) briefly, a rotor off or stuck briefly and alone,
    the rest long enough for a sample of their unit (two for the GPS, at 10 Hz)."""
    lanes, alone = {}, []
    for unit, typ, _ in supported:
        if (unit, typ) in NOT_IN_FLIGHT:
            continue
        if unit == mavlink_map.MOTOR and typ in (OFF, STUCK):
            alone.append([(unit, typ, 0.01)])
        else:
            # a GPS fault holds 0.25 s: at least two of its 10 Hz samples whatever the phase (0.15 s may hold one)
            hold = 0.005 if unit == ODOMETRY else 0.25 if unit == GPS else 0.15
            lanes.setdefault(unit, []).append((unit, typ, hold))
    depth = max(len(lane) for lane in lanes.values())
    return [[lane[i] for lane in lanes.values() if i < len(lane)] for i in range(depth)] + alone


def test_every_failure_of_the_mavlink_table_reaches_the_plant_and_acts_within_one_step(tmp_path):
    """MAV_CMD_INJECT_FAILURE from a ground station: DENIED while SYS_FAILURE_EN = 0; set to 1 (live), every
    (unit, type) pair of the mapping table (quav_sitl_plant/faults/mavlink_map.py) travels to the plant with
    the next actuator reply, is ACCEPTED, acts from the step that begins at its arrival there (its effect
    in plant.mcap) and is gone after FAILURE_TYPE_OK; the pairs the table does not have, and a motor the
    vehicle does not have, are refused with the plant's reason."""
    (tmp_path / "m.toml").write_text(SHORTER)
    supported, refused = _mavlink_pairs()
    batches = _mavlink_batches(supported)
    flown = sorted((u, t) for b in batches for u, t, _ in b)
    assert flown == sorted((u, t) for u, t, _ in supported if (u, t) not in NOT_IN_FLIGHT)
    supported = [c for c in supported if (c[0], c[1]) not in NOT_IN_FLIGHT]
    got, imu, sent = {}, [], []

    def cmd(v, unit, typ, inst):
        sent.append((unit, typ, inst))
        return v.command(INJECT_FAILURE, (unit, typ, inst))

    def during(v, pids):
        v._listeners.append(lambda m: imu.append((v.vehicle_time, m.xgyro)) if m.get_type() == "HIGHRES_IMU" else None)
        assert v.command(511, (105, 4000)) == 0                        # HIGHRES_IMU at 250 Hz: the gyro
        v.wait(lambda: False, 0.3)
        n = len(v.texts)
        got["denied"] = v.command(INJECT_FAILURE, (mavlink_map.MOTOR, WRONG, 1))
        v.wait(lambda: len(v.texts) > n, 0.5)
        got["denied_text"] = [t for _, _, t in v.texts[n:]]
        got["param"] = v.set_param("SYS_FAILURE_EN", 1)[0]
        n = len(v.texts)
        got["motor7"] = cmd(v, mavlink_map.MOTOR, OFF, 7)
        v.wait(lambda: len(v.texts) > n, 0.5)
        got["motor7_text"] = [t for _, _, t in v.texts[n:]]
        texts = got["refused"] = []
        for unit, typ, _ in refused:
            n = len(v.texts)
            code = cmd(v, unit, typ, 1)
            v.wait(lambda: len(v.texts) > n, 0.2)
            texts.append((code, [t for _, _, t in v.texts[n:]]))
        results = got["results"] = []
        for batch in batches:
            t0 = {}
            for unit, typ, hold in sorted(batch, key=lambda c: -c[2]):     # the briefest last, cleared first
                results.append((unit, typ, cmd(v, unit, typ, 1)))
                t0[unit] = v.vehicle_time
                if (unit, typ) == (GYRO, WRONG):
                    got["gyro_on"] = v.vehicle_time
            for unit, typ, hold in sorted(batch, key=lambda c: c[2]):
                v.wait(lambda: False, hold - (v.vehicle_time - t0[unit]))
                if (unit, typ) == (GYRO, WRONG):
                    got["gyro_off"] = v.vehicle_time
                results.append((unit, OK, cmd(v, unit, OK, 1)))
            v.wait(lambda: False, 0.2)

    status, s = fly(SitlOptions(scenario="S1", mission=str(tmp_path / "m.toml"), out=str(tmp_path),
                                free_ports=True, quiet=True, plant_args=PLANT_LOG, during_flight=during))
    assert status == 0 and s["completed"], s.get("outcome")
    assert got["denied"] == 2 and any("SYS_FAILURE_EN" in t for t in got["denied_text"]), got
    assert got["param"] and got["motor7"] == 2 and any("not 7" in t for t in got["motor7_text"]), got
    assert all(code == 0 for _, _, code in got["results"]), [r for r in got["results"] if r[2] != 0]
    # refused as UNSUPPORTED (3), the plant's reason in the STATUSTEXT
    for (unit, typ, reason), (code, texts) in zip(refused, got["refused"]):
        assert code == 3 and any(reason in t for t in texts), (unit, typ, reason, texts)
    plant = fault_checks.Plant(tmp_path / "plant.mcap")
    commands = [(t, m) for t, m in plant.log.messages("/plant/events") if m["kind"] == "fault_command"]
    # the plant answered every command the vehicle forwarded, in order, and says why it refused
    assert len(commands) == len(sent)
    names = mavlink_map.UNIT_NAMES, mavlink_map.TYPE_NAMES
    assert [(m["unit"], m["type"]) for _, m in commands] == [(names[0][u], names[1][t]) for u, t, _ in sent]
    for (_, m), (unit, typ, reason) in zip(commands[1:1 + len(refused)], refused):
        assert m["result"] == "UNSUPPORTED" and m["reason"] == reason
    # each accepted command's faults: acting on the step that begins at its arrival at the plant, gone on
    # the step that begins at the arrival of its unit's FAILURE_TYPE_OK; what the mapping table says
    windows = plant.windows()
    by_start = {(w.id, round(w.t_on, 6)): w for w in windows}
    table = {(u, t): faults for u, t, faults in supported}
    checked = []
    for (t, m), (unit, typ, inst) in zip(commands, sent):
        if typ == OK or (unit, typ) not in table or inst != 1:
            continue
        assert m["result"] == "ACCEPTED" and m["injected"] == [f.id for f in table[unit, typ]], m
        for f in table[unit, typ]:
            w = by_start[f.id, round(t, 6)]
            off = next(tc for tc, mc in commands if tc > t and f.id in mc.get("cleared", []))
            assert (w.kind, w.target, w.params) == (f.kind, f.target, f.as_dict()["params"]), f.id
            assert w.end_event["event"] == "cleared" and w.t_off == pytest.approx(off, abs=1e-9), f.id
            fault_checks.CHECKS[w.kind](plant, w)
            checked.append((unit, typ))
    assert sorted(checked) == sorted(table) and len(windows) == len(checked)
    fault_checks.check_gone(plant, windows)
    # the gyro the vehicle received read 0.1 rad/s more on x while the fault acted, and not after
    ws = [w for w in windows if w.target == "gyro"]
    g = next(w for w in ws if w.kind == "sensor_bias")
    rates = np.asarray([x for tv, x in imu if got["gyro_on"] + 0.02 < tv < got["gyro_off"]])
    after = np.asarray([x for tv, x in imu if not any(w.t_on - 0.5 < tv < w.t_off + 0.5 for w in ws)])
    assert g.params["bias"][0] == 0.1
    assert len(rates) > 10 and len(after) > 10 and abs(rates.mean() - 0.1) < 0.02 and abs(after.mean()) < 0.02
    # how long from the vehicle taking each command (its log) to the plant step it acts at
    ap = read_log(tmp_path / "autopilot.mcap")
    taken = [t for t, m in ap.messages("/autopilot/events")
             if m.get("kind") == "failure_injection" and m["stage"] == "requested"]
    assert len(taken) == len(commands)
    lat = [tp - ta for (tp, _), ta in zip(commands, taken)]
    print(f"INJECT_FAILURE latency, vehicle took it -> plant step it acts at: {min(lat) * 1e3:.3f}-"
          f"{max(lat) * 1e3:.3f} ms over {len(lat)} commands")
    assert all(0.0 < x <= 0.002 + 1e-9 for x in lat), lat
