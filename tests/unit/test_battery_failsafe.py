"""The battery failsafe (quav_autopilot/runtime/battery_failsafe.py) as a state machine, and wired into the
Autopilot: the plant's BATTERY_STATUS in, STATUSTEXT, the failsafe's charge state and the action out."""
import dataclasses

import pytest
from pymavlink.dialects.v20 import common as mavlink

from quav_autopilot.app import Autopilot
from quav_autopilot.config import autopilot_config
from quav_autopilot.control.config import controller_config
from quav_autopilot.estimation.state import VehicleState
from quav_autopilot.link.gcs import GcsLink
from quav_autopilot.runtime.battery_failsafe import BatteryFailsafe, BatteryFailsafeConfig, BatteryLevel
from quav_autopilot.runtime.supervisor import Mode
from quav_wire.codec import Encoder


def levels(fs, readings):
    return [(d.level.name, d.action) if d else None for d in map(fs.update, readings)]


@pytest.mark.parametrize("action,expected", [
    (0, [None, ("LOW", None), None, ("CRITICAL", None), ("EMERGENCY", None)]),
    (2, [None, ("LOW", None), None, ("CRITICAL", "land"), ("EMERGENCY", "land")]),
    (3, [None, ("LOW", None), None, ("CRITICAL", "rtl"), ("EMERGENCY", "land")]),
])
def test_each_level_is_said_once_and_answered_as_com_low_bat_act_says(action, expected):
    fs = BatteryFailsafe(BatteryFailsafeConfig(action=action))
    assert levels(fs, [0.5, 0.14, 0.10, 0.069, 0.049]) == expected
    assert fs.level == BatteryLevel.EMERGENCY and fs.level.charge_state == 4


def test_levels_only_rise_and_unknown_readings_change_nothing():
    fs = BatteryFailsafe(BatteryFailsafeConfig(low_thr=0.5, crit_thr=0.3, emergen_thr=0.1, action=2))
    assert levels(fs, [0.2, 0.9, 0.25, -0.01, float("nan"), 0.05]) == \
        [("CRITICAL", "land"), None, None, None, None, ("EMERGENCY", "land")]
    d = BatteryFailsafe(BatteryFailsafeConfig(action=3)).update(0.06)
    assert d.text == "battery critical: 6 % remaining, returning" and d.severity == 2


class Log:
    def __init__(self):
        self.events = []

    def event(self, topic, t, rec):
        self.events.append((topic, t, rec))


def flying_autopilot(battery=None, **ctrl_overrides):
    """An Autopilot holding in the air at 2 m (armed, state fresh), its log captured."""
    cfg = autopilot_config()
    if battery:
        cfg = dataclasses.replace(cfg, battery={**cfg.battery, **battery})
    ap = Autopilot(cfg, controller_config(overrides=ctrl_overrides))
    ap.log = Log()
    s = VehicleState(1.0, (0.0, 0.0, -2.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    ap.state = s
    ap.supervisor.observe(s)
    assert ap.supervisor.arm(1.0, s)[0] == 0
    ap.supervisor.observe(s)
    ap.vehicle.take_events()
    return ap


def battery_datagram(remaining_pct, sysid=1):
    return Encoder(sysid, 200).battery_status(0, 1, 1, 32767, (3600,) * 4 + (65535,) * 6, 350, 4700, 0,
                                              remaining_pct)


def feed_battery(ap, pct, now=1.0):
    assert ap.on_hil(battery_datagram(pct)) is None          # no sample in it: no reply
    ap._new_sample = True
    ap.after_step(now)


def texts(ap):
    return [(e.value, e.severity) for e in ap.vehicle.take_events() if e.kind == "text"]


def test_the_plants_pack_reaches_the_vehicle_and_com_low_bat_act_3_returns_then_lands():
    ap = flying_autopilot({"low_bat_act": 3})
    assert ap.vehicle.battery is None                        # nothing of its own: the plant's pack only
    feed_battery(ap, 50)
    b = ap.vehicle.battery
    assert b.remaining == 0.5 and b.voltage_v == pytest.approx(14.4) and b.charge_state == 1
    feed_battery(ap, 6, 1.1)
    assert ap.supervisor.mode == Mode.RTL and ap.vehicle.battery.charge_state == 3
    assert texts(ap) == [("battery critical: 6 % remaining, returning", 2)]
    feed_battery(ap, 4, 1.2)
    assert ap.supervisor.mode == Mode.LAND
    ev = [r for _, _, r in ap.log.events if r["kind"] == "battery"]
    assert [(r["level"], r["action"], r["taken"]) for r in ev] == \
        [("CRITICAL", "rtl", "returning to launch"), ("EMERGENCY", "land", "landing")]
    assert ap.stats_dict()["battery_level"] == "EMERGENCY"


def test_warning_only_by_default_and_no_action_on_the_ground():
    ap = flying_autopilot()                                  # COM_LOW_BAT_ACT 0 (the default)
    feed_battery(ap, 3)
    assert ap.supervisor.mode == Mode.HOLD and texts(ap) == [("battery emergency: 3 % remaining", 2)]
    ap = flying_autopilot({"low_bat_act": 2})
    ap.supervisor.disarm(1.0, force=True)
    feed_battery(ap, 3)
    assert ap.supervisor.mode == Mode.HOLD and not ap.supervisor.armed
    assert [r["taken"] for _, _, r in ap.log.events if r["kind"] == "battery"] == [None]


def test_com_low_bat_act_is_a_live_parameter():
    ap = flying_autopilot()
    assert ap.param_service.set_local({"COM_LOW_BAT_ACT": 2, "BAT_CRIT_THR": 0.2}, 1.0) is None
    assert ap.battery_failsafe.cfg == BatteryFailsafeConfig(0.15, 0.2, 0.05, 2)
    feed_battery(ap, 18)
    assert ap.supervisor.mode == Mode.LAND


@pytest.mark.parametrize("pct", [127, -1, -128])
def test_an_out_of_range_or_unknown_remaining_changes_no_level_and_is_sent_clamped(pct):
    ap = flying_autopilot({"low_bat_act": 2})
    feed_battery(ap, pct)
    assert ap.battery_failsafe.level == BatteryLevel.NONE and ap.supervisor.mode == Mode.HOLD
    st = GcsLink(ap.vehicle).message(mavlink.MAVLINK_MSG_ID_BATTERY_STATUS, 1.0)
    assert st.battery_remaining == (100 if pct > 100 else -1)


def test_arming_is_refused_on_a_critical_pack_unless_forced():
    ap = flying_autopilot()
    ap.supervisor.disarm(1.0, force=True)
    ap.state = VehicleState(1.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    ap.supervisor.observe(ap.state)              # at rest on the ground
    feed_battery(ap, 14)                          # LOW: arming is allowed
    assert ap.vehicle.arm(1.0, False)[0] == 0 and ap.supervisor.disarm(1.0)[0] == 0
    feed_battery(ap, 6)
    assert ap.vehicle.arm(1.0, False) == (2, "pre-arm: battery critical (6 %)") and not ap.supervisor.armed
    assert ap.vehicle.arm(1.0, True)[0] == 0 and ap.supervisor.armed
