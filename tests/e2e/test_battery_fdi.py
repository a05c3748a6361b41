"""The vehicle's answer to a failing battery and a failing rotor: one short flight, two processes in lockstep,
judged on the plant's log.

The scenario's timeline halves rotor 2 at 1 s (FD_ROTOR_ACT 1 in the default profile: announce, feed the
estimator back, fly on) and then drains the pack (capacity loss at the release, a faster drain from 3 s) so
that it crosses BAT_LOW_THR, BAT_CRIT_THR and BAT_EMERGEN_THR about 5 s later (1.5 % per report: no
level can be skipped); with COM_LOW_BAT_ACT 3 the
vehicle returns at critical, lands at emergency and disarms on the ground."""
import numpy as np
import pytest

from gcs_tools.sitl import SitlOptions, fly
from quav_telemetry import read_log

pytestmark = pytest.mark.e2e

MISSION = """
name = "hover"
start = [0.0, 0.0, -2.0]
start_yaw = 0.0
[[item]]
kind = "line"
to = [0.5, 0.0, -2.0]
duration = 3.0
hold = 40.0
yaw = 0.0
"""

SCENARIO = """
name = "battery-rotor"
description = "rotor 2 halved at 1 s; the pack loses 99 % of its capacity at the release and drains 8x from 2.5 s"
start = "paper"
[[faults]]
id = "rotor"
kind = "rotor_loss"
target = "rotor2"
onset_s = 1.0
duration_s = 1.5
params = { loss = 0.5 }
[[faults]]
kind = "battery_capacity_loss"
onset_s = 0.0
params = { loss = 0.99 }
[[faults]]
kind = "battery_drain"
onset_s = 2.5
params = { factor = 8.0 }
"""


def test_a_rotor_loss_is_named_within_100_ms_and_a_draining_pack_returns_then_lands_the_vehicle(tmp_path):
    (tmp_path / "m.toml").write_text(MISSION)
    (tmp_path / "s.toml").write_text(SCENARIO)
    (tmp_path / "p.params").write_text("COM_LOW_BAT_ACT 3\nSUP_DESC_SPD 1.0\n")     # a quicker landing
    landed = []

    def during(v, pids):             # the mission never completes: wait for the failsafe's landing instead
        landed.append(v.wait(lambda: not v.armed, 40.0))

    status, s = fly(SitlOptions(scenario=str(tmp_path / "s.toml"), mission=str(tmp_path / "m.toml"),
                                out=str(tmp_path), free_ports=True, quiet=True, during_flight=during,
                                autopilot_args=["--params", str(tmp_path / "p.params")], mission_timeout_s=0.2))
    assert landed == [True], s.get("outcome")
    # not "mission complete", not a timeout: the failsafe it took, named (then the landing at emergency)
    assert s["outcome"]["name"] == "failsafe" and status == 8 and not s["completed"]
    assert s["outcome"]["message"].startswith("failsafe: battery -> rtl at ") and "battery -> land" in s["outcome"]["message"]
    plant, ap = read_log(tmp_path / "plant.mcap"), read_log(tmp_path / "autopilot.mcap")
    faults = {m["id"] if m["id"] == "rotor" else m["kind"]: t for t, m in plant.messages("/plant/faults")
              if m["event"] == "injected"}
    events = [(t, m) for t, m in ap.messages("/autopilot/events")]
    texts = [m["value"] for _, m in events if m["kind"] == "text"]

    # rotor 2 named within 100 ms of vehicle time after the plant's onset; the estimator fed back
    (t_fd, fd), = [(t, m) for t, m in events if m["kind"] == "rotor_failure"]
    assert fd["rotor"] == 2 and 0.2 <= fd["loss"] <= 0.6          # read early in the transient: low
    assert 0.0 < fd["t_detected"] - faults["rotor"] < 0.1
    assert fd["action"] == "continue" and fd["taken"] == "estimator fed back"
    assert f"rotor 2 failure: loss {100 * fd['loss']:.0f} %" in texts
    assert any(m["kind"] == "param" and m["name"] == "EST_FEEDBACK" and m["new"] == 1 for _, m in events)

    # the battery levels, each when the plant's pack first reported below its threshold
    bat = plant.series("/plant/battery")
    tb, rem = np.asarray(bat["t"]), np.asarray(bat["remaining"])
    levels = {m["level"]: (t, m) for t, m in events if m["kind"] == "battery"}
    assert list(levels) == ["LOW", "CRITICAL", "EMERGENCY"]
    for name, pct in (("LOW", 15), ("CRITICAL", 7), ("EMERGENCY", 5)):     # BATTERY_STATUS carries whole %
        first = tb[np.argmax(np.round(rem * 100) < pct)]
        assert levels[name][0] == pytest.approx(first, abs=0.005), name
    assert faults["battery_drain"] < levels["LOW"][0] < faults["battery_drain"] + 10.0
    assert levels["CRITICAL"][1]["action"] == "rtl" and levels["CRITICAL"][1]["taken"] == "returning to launch"
    assert levels["EMERGENCY"][1]["action"] == "land" and levels["EMERGENCY"][1]["taken"] == "landing"

    # the truth: the vehicle came down after the emergency, softly, and rests on the ground disarmed
    pe = [(t, m["kind"]) for t, m in plant.messages("/plant/events")]
    t_touch = next(t for t, k in pe if k == "touchdown")
    t_disarm = next(t for t, k in pe if k == "disarmed")
    assert levels["EMERGENCY"][0] < t_touch < t_disarm
    tr = plant.series("/plant/truth")
    t, p, v = np.asarray(tr["t"]), np.asarray(tr["p"]), np.asarray(tr["v"])
    before = (t > t_touch - 0.5) & (t < t_touch)
    assert np.abs(v[before, 2]).max() < 0.3                                 # a landing, not a fall
    assert abs(p[-1, 2]) < 1e-9 and np.abs(v[-1]).max() < 1e-9
    assert s["autopilot_stats"]["battery_level"] == "EMERGENCY"
