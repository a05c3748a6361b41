"""Failsafes flown in two processes, lockstep (runtime/failsafe.py), judged on the plant's truth.

One flight: a GCS heard for 0.5 s then silent (COM_DL_LOSS_T 0.5 s, NAV_DLL_ACT 1 = hold), then the
odometry (the state source) gone 1.5 s after the release, the gyro and barometer noisy: the link loss
holds, the state loss descends level on the IMU and barometer to the ground (at 0.7 m/s) and disarms. Another: the
odometry, accelerometer and gyro gone at once: termination. A third: the odometry position stuck in the
line (its velocity live), judged frozen (FS_ODOM_STALE_T) and, with FS_STATE_ACT 1, terminated. Each action
within its timeout and one control period of vehicle time, and the right one; what a ground station sees
of it (STATUSTEXT, mode, SYS_STATUS health, EXTENDED_SYS_STATE) checked on the way."""
import math

import numpy as np
import pytest

from gcs_tools.sitl import SitlOptions, fly
from quav_autopilot.link.mavlink_ids import SENSOR_3D_GYRO, SENSOR_GPS
from quav_autopilot.link.modes import decode as decode_mode
from quav_autopilot.runtime.supervisor import Mode
from quav_telemetry import read_log

pytestmark = pytest.mark.e2e

CONTROL_PERIOD = 1e-3          # s (CTRL_RATE_HZ 1000)
STATE_TO = 0.1                 # FS_STATE_TO's default
MISSION = """
name = "line"
start = [0.0, 0.0, -2.0]
start_yaw = 0.0
[[item]]
kind = "line"
to = [1.0, 0.0, -2.0]
duration = 4.0
hold = 20.0
yaw = 0.0
"""
DESCENT = """
name = "state_loss"
description = "odometry lost 1.5 s after the release, gyro and barometer noisy"
start = "paper"
[[faults]]
kind = "sensor_noise"
target = "gyro"
params = { sigma = 0.002 }
[[faults]]
kind = "sensor_noise"
target = "baro"
params = { sigma = 0.005 }
[[faults]]
kind = "sensor_off"
target = "odometry"
onset_s = 1.5
"""
NOTHING_LEFT = """
name = "nothing_left"
description = "odometry, accelerometer and gyro lost 1 s after the release"
start = "paper"
""" + "".join(f"""[[faults]]
kind = "sensor_off"
target = "{unit}"
onset_s = 1.0
""" for unit in ("odometry", "accel", "gyro"))

STUCK = """
name = "odometry_stuck"
description = "the odometry position stuck 1.5 s after the release, in the line (velocity live)"
start = "paper"
[[faults]]
kind = "sensor_stuck"
target = "odometry"
onset_s = 1.5
"""
ODOM_STALE_T = 0.1             # FS_ODOM_STALE_T's default


def _failsafes(out):
    return [m["value"] for _, m in read_log(out / "autopilot.mcap").messages("/autopilot/events")
            if m["kind"] == "failsafe"]


def _modes(out):
    return [(t, m["value"]) for t, m in read_log(out / "autopilot.mcap").messages("/autopilot/events")
            if m["kind"] == "mode"]


def _fault_onsets(out, kind="sensor_off"):
    return [m["t"] for _, m in read_log(out / "plant.mcap").messages("/plant/faults") if m["event"] == "injected"
            and m["kind"] == kind]


def _fly(tmp_path, scenario, during, params="", log_rate=100.0):
    (tmp_path / "m.toml").write_text(MISSION)
    (tmp_path / "s.toml").write_text(scenario)
    (tmp_path / "p.txt").write_text(params)
    return fly(SitlOptions(scenario=str(tmp_path / "s.toml"), mission=str(tmp_path / "m.toml"), out=str(tmp_path),
                           free_ports=True, quiet=True, autopilot_args=["--params", str(tmp_path / "p.txt")],
                           during_flight=during, mission_timeout_s=0.2, log_rate=log_rate))


def test_gcs_link_loss_holds_and_a_lost_state_descends_level_to_the_ground(tmp_path):
    seen = {}

    def during(v, pids):
        t0 = seen["t0"] = v.vehicle_time
        heartbeat = v.mav.heartbeat_encode(6, 8, 0, 0, 4)        # MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID
        while v.vehicle_time < t0 + 0.5:
            v.send(heartbeat)
            v.pump(0.02)
        seen["last_sent"] = v.vehicle_time
        v.wait(lambda: decode_mode(v.heartbeat.custom_mode) == Mode.LAND, 5.0)
        v.wait(lambda: False, 1.5)                                # a SYS_STATUS (1 Hz) from the descent
        seen["sys_status"] = v.latest["SYS_STATUS"]
        seen["landed_state"] = v.latest["EXTENDED_SYS_STATE"].landed_state
        seen["texts"] = list(v.texts)
        v.wait(lambda: not v.armed, 10.0)
        seen["disarmed"] = not v.armed

    # SUP_DESC_SPD 0.7 m/s: PX4's MPC_LAND_SPEED (a shorter flight than our 0.5)
    status, s = _fly(tmp_path, DESCENT, during, "COM_DL_LOSS_T 0.5\nNAV_DLL_ACT 1\nSUP_DESC_SPD 0.7\n")
    link, state, *rest = _failsafes(tmp_path)
    # the run's outcome names the first failsafe taken (and the descent after it), exit 8
    assert status == 8 and s["outcome"]["name"] == "failsafe" and not s["completed"]
    assert s["outcome"]["message"].startswith("failsafe: gcs_link_loss -> hold at ") and "state_loss -> descend" in s["outcome"]["message"]
    # the GCS link: lost COM_DL_LOSS_T after the last heartbeat the vehicle heard, and it holds
    assert link["name"] == "gcs_link_loss" and link["action"] == "hold"
    assert 0.5 - 1e-9 < link["t"] - link["since"] <= 0.5 + CONTROL_PERIOD + 1e-9
    assert seen["t0"] + 0.4 < link["since"] < seen["last_sent"] + 0.5     # (the test sees the clock late)
    assert (link["t"], "HOLD") in [(pytest.approx(t, abs=1e-9), m) for t, m in _modes(tmp_path)]
    # the state: lost FS_STATE_TO after the last ODOMETRY (the sample before the fault's first step)
    onset, = _fault_onsets(tmp_path)
    assert state["name"] == "state_loss" and state["action"] == "descend" and state["since"] == pytest.approx(onset)
    assert STATE_TO - 1e-9 < state["t"] - onset <= STATE_TO + CONTROL_PERIOD + 1e-9
    assert (state["t"], "LAND") in [(pytest.approx(t, abs=1e-9), m) for t, m in _modes(tmp_path)]
    assert [r["phase"] for r in rest] == ["touchdown"] and seen["disarmed"]
    # what a ground station saw
    texts = [(sev, txt) for _, sev, txt in seen["texts"]]
    assert (2, "GCS link lost: failsafe HOLD") in texts
    assert (2, "state estimate lost for 0.100 s: failsafe DESCEND") in texts
    st = seen["sys_status"]
    assert st.onboard_control_sensors_health & SENSOR_3D_GYRO and not st.onboard_control_sensors_health & SENSOR_GPS
    assert seen["landed_state"] == 4                                # MAV_LANDED_STATE_LANDING
    # the truth: a level descent at the set rate onto the ground, then motors off
    plant = read_log(tmp_path / "plant.mcap")
    touchdown = next(t for t, m in plant.messages("/plant/events") if m["kind"] == "touchdown")
    tr = plant.series("/plant/truth")
    t, v, eta, p = (np.asarray(tr[k]) for k in ("t", "v", "eta", "p"))
    steady = (t > state["t"] + 1.0) & (t < touchdown - 0.05)
    assert steady.sum() > 100 and np.abs(v[steady, 2] - 0.7).max() < 0.1
    assert np.abs(eta[t > state["t"], :2]).max() < 0.05              # level (it was braking, tilted 0.01 rad)
    at = np.searchsorted(t, touchdown) - 1
    assert v[at, 2] < 0.8 and math.hypot(v[at, 0], v[at, 1]) < 0.3      # slow
    assert p[-1, 2] == 0.0 and np.abs(eta[-1, :2]).max() < 0.01          # on the ground, level
    w = plant.series("/plant/wrench")
    tw, rotors = np.asarray(w["t"]), np.asarray(w["rotors"])
    assert (rotors[tw > rest[0]["t"] + CONTROL_PERIOD + 1e-9] == 0.0).all()


def test_state_and_imu_lost_at_once_terminate_the_flight(tmp_path):
    def during(v, pids):
        v.wait(lambda: not v.armed, 5.0)

    status, s = _fly(tmp_path, NOTHING_LEFT, during, log_rate=1000.0)
    entry, = _failsafes(tmp_path)
    assert status == 8 and s["outcome"]["message"].startswith("failsafe: state_loss -> terminate at ")
    onsets = _fault_onsets(tmp_path)
    assert len(onsets) == 3 and len(set(onsets)) == 1
    assert entry["action"] == "terminate" and STATE_TO - 1e-9 < entry["t"] - onsets[0] <= STATE_TO + CONTROL_PERIOD + 1e-9
    plant = read_log(tmp_path / "plant.mcap")
    release = next(t for t, m in plant.messages("/plant/events") if m["kind"] == "release")
    w = plant.series("/plant/wrench")
    tw, rotors = np.asarray(w["t"]), np.asarray(w["rotors"])
    assert (rotors[(tw > release + 0.01) & (tw <= entry["t"])] > 100.0).all()      # flying until then
    assert (rotors[tw > entry["t"] + CONTROL_PERIOD + 1e-9] == 0.0).all()   # motors off from the next step


def test_a_stuck_odometry_position_is_judged_frozen_and_the_state_loss_failsafe_follows(tmp_path):
    seen = {}

    def during(v, pids):
        v.wait(lambda: not v.armed, 5.0)
        seen["texts"] = [(sev, txt) for _, sev, txt in v.texts]

    status, s = _fly(tmp_path, STUCK, during, "FS_STATE_ACT 1\n", log_rate=1000.0)
    frozen, entry = _failsafes(tmp_path)
    onset, = _fault_onsets(tmp_path, "sensor_stuck")
    # the position reported from the onset's sample on is that sample's: frozen FS_ODOM_STALE_T after it
    assert frozen["name"] == "odometry_frozen" and frozen["since"] == pytest.approx(onset, abs=CONTROL_PERIOD + 1e-9)
    assert ODOM_STALE_T - 1e-9 < frozen["t"] - frozen["since"] <= ODOM_STALE_T + CONTROL_PERIOD + 1e-9
    assert frozen["moved_m"] > 0.01
    # its samples refused from then on: the state-loss failsafe FS_STATE_TO after the last one used
    assert entry["name"] == "state_loss" and entry["action"] == "terminate"
    assert STATE_TO - 1e-9 < entry["t"] - entry["since"] <= STATE_TO + CONTROL_PERIOD + 1e-9
    assert entry["since"] == pytest.approx(frozen["t"] - CONTROL_PERIOD, abs=1e-9)
    assert status == 8 and s["outcome"]["message"].startswith("failsafe: state_loss -> terminate at ")
    assert any(sev == 2 and txt.startswith("odometry position frozen for 0.10") for sev, txt in seen["texts"])
    assert s["autopilot_stats"]["state_source"]["frozen"] > 0
    w = read_log(tmp_path / "plant.mcap").series("/plant/wrench")
    tw, rotors = np.asarray(w["t"]), np.asarray(w["rotors"])
    assert (rotors[tw > entry["t"] + CONTROL_PERIOD + 1e-9] == 0.0).all()   # motors off from the next step
