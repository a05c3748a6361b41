"""GCS link (sans-IO): identity, PX4 mode encoding, commands, telemetry rates, mission end to end.

Every exchange goes over the wire format: GCS messages are packed by a pymavlink GCS (sysid 255, compid
190) and parsed before `GcsLink.handle`; whatever the link answers is packed with `GcsLink.encode` and
parsed again at the GCS, so field types and extensions are checked too.
"""
import math
import os

os.environ.setdefault("MAVLINK20", "1")

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from gcs_tools.mission_client import MissionClient
from quav_autopilot.estimation.state import VehicleState
from quav_autopilot.guidance import LineItem, Mission
from quav_autopilot.link import gcs, modes
from quav_autopilot.link import mission_items as mi
from quav_autopilot.link.gcs import GcsConfig, GcsLink, ParamTable
from quav_autopilot.link.snapshot import DEFAULT_HOME_LLA
from quav_autopilot.vehicle import Vehicle
from quav_autopilot.link.mission_items import MissionItem
from quav_autopilot.runtime.supervisor import Landed, Mode, Supervisor, SupervisorConfig
from quav_wire import geodesy

GCS = (255, 190)
NAN = float("nan")
ACCEPTED, TEMP_REJECTED, DENIED, UNSUPPORTED = 0, 1, 2, 3


def stub_builder(items, start, yaw):
    """Stand-in mission builder: one 2 s line per item to its LOCAL_NED position."""
    legs = [LineItem(duration=2.0, to=it.position(),
                     kind="land" if it.command == mi.MAV_CMD_NAV_LAND else "waypoint") for it in items]
    return Mission(tuple(start), legs, yaw)


try:        # the real wire -> guidance builder, where it exists
    from quav_autopilot.link.mission_encoding import mission_from_items
except ImportError:         # pragma: no cover
    build_mission = stub_builder
else:
    def build_mission(items, start, yaw):
        return mission_from_items(items, start, yaw, DEFAULT_HOME_LLA[:2])


def local_wp(seq, x, y, z):
    return MissionItem.from_float(seq, mi.MAV_FRAME_LOCAL_NED, mi.MAV_CMD_NAV_WAYPOINT, x, y, z)


PLAN = [local_wp(0, 2.0, 0.0, -2.0), local_wp(1, 2.0, 2.0, -2.0), local_wp(2, 0.0, 2.0, -2.0)]


def level(yaw=0.0):
    return (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))


class Rig:
    """A GcsLink with its Supervisor and a scripted pymavlink GCS."""

    def __init__(self, **link_kw):
        self.sup = Supervisor(SupervisorConfig(), build_mission)
        self.vehicle = Vehicle(self.sup)
        self.link = GcsLink(self.vehicle, **link_kw)
        self.g = mavlink.MAVLink(None, *GCS)       # GCS-side encoder
        self.vparse = mavlink.MAVLink(None)         # vehicle-side parser
        self.gparse = mavlink.MAVLink(None)         # GCS-side parser
        self.now = 0.0

    def wire_out(self, msgs):
        out = []
        for m in msgs:
            out += self.gparse.parse_buffer(self.link.encode(m)) or []
        return out

    def send(self, msg, src=None):
        """Deliver one GCS message (packed with our GCS ids, or `src` = (sysid, compid))."""
        enc = self.g if src is None else mavlink.MAVLink(None, *src)
        buf = msg.pack(enc)
        self.g.seq = (self.g.seq + 1) % 256
        out = []
        for m in self.vparse.parse_buffer(buf) or []:
            out += self.link.handle(m, self.now)
        assert self.link.handler_errors == 0, self.link.last_error
        return self.wire_out(out)

    def command(self, cmd, *params, confirmation=0, target=(1, 1)):
        p = list(params) + [0.0] * (7 - len(params))
        return self.send(self.g.command_long_encode(*target, cmd, confirmation, *p))

    def command_int(self, cmd, frame, p1=0.0, p2=0.0, p3=0.0, p4=0.0, x=0, y=0, z=0.0, target=(1, 1)):
        return self.send(self.g.command_int_encode(*target, frame, cmd, 0, 0, p1, p2, p3, p4, x, y, z))

    def tick(self, now=None):
        if now is not None:
            self.now = now
        return self.wire_out(self.link.tick(self.now))

    def set_state(self, p=(0.0, 0.0, 0.0), v=(0.0, 0.0, 0.0), q=None, omega=(0.0, 0.0, 0.0)):
        s = VehicleState(self.now, tuple(p), tuple(v), q or level(), tuple(omega))
        self.sup.observe(s)
        self.vehicle.publish_state(s)
        return s

    def heartbeat(self):
        return self.wire_out([self.link.message("HEARTBEAT", self.now)])[0]

    def upload(self, items):
        client = MissionClient(*GCS)
        out = client.start_upload(items, (1, 1), self.now)
        while out:
            replies = []
            for m in out:
                replies += self.send(m)
            out = [r for m in replies for r in client.handle(m, self.now)]
        assert client.done and client.ok, client.error
        return client


def ack_of(out, command=None):
    acks = [m for m in out if m.get_type() == "COMMAND_ACK"]
    assert len(acks) == 1, [m.get_type() for m in out]
    ack = acks[0]
    if command is not None:
        assert ack.command == command
    assert (ack.target_system, ack.target_component) == GCS
    return ack


def of_type(out, name):
    return [m for m in out if m.get_type() == name]


def texts(out):
    return [m.text for m in of_type(out, "STATUSTEXT")]


def set_mode_params(name):
    """DO_SET_MODE params as pymavlink's mavfile.set_mode(name) sends them for a PX4 vehicle."""
    return mavutil.px4_map[name]


@pytest.fixture
def rig():
    return Rig()


@pytest.fixture
def armed(rig):
    rig.set_state()
    assert ack_of(rig.command(gcs.MAV_CMD_COMPONENT_ARM_DISARM, 1)).result == ACCEPTED
    return rig


# --- identity and modes ---------------------------------------------------------------------------------

def test_heartbeat_identity_and_status(rig):
    hb = rig.heartbeat()
    assert (hb.type, hb.autopilot) == (mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4)
    assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == mavlink.MAV_COMP_ID_AUTOPILOT1
    assert hb.base_mode == 29 and not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert modes.unpack(hb.custom_mode) == (4, 3)
    assert mavutil.mode_string_v10(hb) == "LOITER"
    assert hb.system_status == mavlink.MAV_STATE_BOOT        # no state estimate yet
    rig.set_state()
    assert rig.heartbeat().system_status == mavlink.MAV_STATE_STANDBY
    assert hb.mavlink_version == 3


@pytest.mark.parametrize("mode", list(Mode))
def test_px4_custom_mode_round_trip_against_pymavlink(mode):
    base, custom = modes.encode(mode)
    name = modes.MAVUTIL_NAMES[mode]
    pm_base, pm_main, pm_sub = mavutil.px4_map[name]
    assert (base, custom) == (pm_base, pm_main << 16 | pm_sub << 24)
    assert mavutil.interpret_px4_mode(base, custom) == name
    assert modes.decode(custom) == mode
    assert modes.decode(custom | 0xBEEF) == mode                # bytes 0-1 are reserved
    armed_base, armed_custom = modes.encode(mode, armed=True)
    assert armed_base == base | mavlink.MAV_MODE_FLAG_SAFETY_ARMED and armed_custom == custom
    for text in (modes.PX4_NAMES[mode], name, modes.QGC_NAMES[mode], name.lower(), mode.name):
        assert modes.from_name(text) == mode


def test_modes_not_ours_decode_to_none():
    for name in ("MANUAL", "POSCTL", "ALTCTL", "OFFBOARD", "STABILIZED", "RTGS", "FOLLOWME"):
        _, main, sub = mavutil.px4_map[name]
        assert modes.decode(modes.pack(main, sub)) is None, name
    assert modes.decode(modes.pack(4, 1)) is None              # AUTO.READY
    assert modes.from_name("GUIDED") is None


# --- arming ---------------------------------------------------------------------------------------------

def test_arm_via_command_long(rig):
    rig.set_state()
    out = rig.command(gcs.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack_of(out, 400).result == ACCEPTED
    assert rig.sup.armed
    hb = of_type(out, "HEARTBEAT")                               # sent at once on the change
    assert hb and hb[-1].base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert rig.heartbeat().base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert rig.heartbeat().system_status == mavlink.MAV_STATE_ACTIVE
    assert "armed" in texts(out)
    out = rig.command(gcs.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    assert ack_of(out).result == ACCEPTED and not rig.sup.armed
    assert not rig.heartbeat().base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED


def test_arm_refused_without_state_says_why(rig):
    out = rig.command(gcs.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack_of(out).result == DENIED
    assert not rig.sup.armed
    (msg,) = of_type(out, "STATUSTEXT")
    assert "state" in msg.text and msg.severity == mavlink.MAV_SEVERITY_WARNING
    assert rig.link.link_stats["commands"] == {"DENIED": 1}
    # the reason goes out before the answer: a GCS that stops listening at the ACK has it
    kinds = [m.get_type() for m in out]
    assert kinds.index("STATUSTEXT") < kinds.index("COMMAND_ACK")


def test_arm_refused_with_stale_state(rig):
    rig.set_state()
    rig.now = 1.0
    assert ack_of(rig.command(gcs.MAV_CMD_COMPONENT_ARM_DISARM, 1)).result == DENIED


def test_force_arm_and_force_disarm(rig):
    out = rig.command(gcs.MAV_CMD_COMPONENT_ARM_DISARM, 1, gcs.FORCE_MAGIC)
    assert ack_of(out).result == ACCEPTED and rig.sup.armed
    assert any("forced" in t for t in texts(out))
    rig.set_state()
    assert ack_of(rig.command(gcs.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5)).result == ACCEPTED
    rig.set_state(p=(0.0, 0.0, -3.0), v=(0.0, 0.0, -0.5))      # climbing
    assert rig.sup.landed != Landed.ON_GROUND
    assert ack_of(rig.command(gcs.MAV_CMD_COMPONENT_ARM_DISARM, 0)).result == DENIED
    assert ack_of(rig.command(gcs.MAV_CMD_COMPONENT_ARM_DISARM, 0, gcs.FORCE_MAGIC)).result == ACCEPTED
    assert not rig.sup.armed


def test_mavproxy_arm_force_magic(rig):
    out = rig.command(gcs.MAV_CMD_COMPONENT_ARM_DISARM, 1, gcs.ARDUPILOT_ARM_FORCE)
    assert ack_of(out).result == ACCEPTED and rig.sup.armed


# --- command results ------------------------------------------------------------------------------------

def test_unknown_command_is_unsupported(rig):
    out = rig.command(mavlink.MAV_CMD_DO_SET_SERVO, 1, 1500)
    assert ack_of(out, mavlink.MAV_CMD_DO_SET_SERVO).result == UNSUPPORTED
    assert not texts(out)
    assert rig.link.link_stats["commands"] == {"UNSUPPORTED": 1}


@pytest.mark.parametrize("cmd, params", [
    (gcs.MAV_CMD_COMPONENT_ARM_DISARM, (NAN,)),
    (gcs.MAV_CMD_COMPONENT_ARM_DISARM, (0.5,)),
    (gcs.MAV_CMD_DO_SET_MODE, (29, NAN, 3)),
    (gcs.MAV_CMD_DO_SET_MODE, (NAN, 4, 3)),
    (gcs.MAV_CMD_DO_SET_MODE, (29, 4.5, 3)),
    (gcs.MAV_CMD_DO_SET_MODE, (29, 3, 0)),                     # POSCTL: not a mode of ours
    (gcs.MAV_CMD_DO_SET_MODE, (16, 4, 3)),                     # no CUSTOM_MODE_ENABLED
    (gcs.MAV_CMD_DO_SET_MISSION_CURRENT, (NAN,)),
    (gcs.MAV_CMD_DO_SET_MISSION_CURRENT, (1.5,)),
    (gcs.MAV_CMD_SET_MESSAGE_INTERVAL, (NAN, 1000)),
    (gcs.MAV_CMD_SET_MESSAGE_INTERVAL, (30, NAN)),
    (gcs.MAV_CMD_SET_MESSAGE_INTERVAL, (30, -5)),
    (gcs.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, 0, 0, 0, math.inf)),
    (gcs.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, 0, 0, 0, -3)),
    (gcs.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, 0, 0, 0, 1000)),
    (gcs.MAV_CMD_MISSION_START, (0.5,)),
    (gcs.MAV_CMD_REQUEST_MESSAGE, (NAN,)),
])
def test_invalid_params_are_denied(armed, cmd, params):
    mode = armed.sup.mode
    out = armed.command(cmd, *params)
    assert ack_of(out, cmd).result == DENIED
    assert armed.sup.armed and armed.sup.mode == mode


def test_takeoff_nan_altitude_uses_default(armed):
    out = armed.command(gcs.MAV_CMD_NAV_TAKEOFF, NAN, NAN, NAN, NAN, NAN, NAN, NAN)   # as MAVSDK sends it
    assert ack_of(out).result == ACCEPTED
    assert armed.sup.mode == Mode.TAKEOFF
    assert mavutil.mode_string_v10(of_type(out, "HEARTBEAT")[-1]) == "TAKEOFF"
    end = armed.sup._plan.sample(1e3).p
    assert end[2] == pytest.approx(-armed.sup.cfg.takeoff_alt)


def test_takeoff_altitude_param7_above_home(armed):
    assert ack_of(armed.command(gcs.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.5)).result == ACCEPTED
    assert armed.sup._plan.sample(1e3).p[2] == pytest.approx(-3.5)


def test_takeoff_refused_when_disarmed(rig):
    rig.set_state()
    out = rig.command(gcs.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3)
    assert ack_of(out).result == DENIED and any("not armed" in t for t in texts(out))


# --- COMMAND_INT ----------------------------------------------------------------------------------------

def test_command_int_arm_and_takeoff_frames(rig):
    rig.set_state()
    out = rig.command_int(gcs.MAV_CMD_COMPONENT_ARM_DISARM, mi.MAV_FRAME_MISSION, 1)
    assert ack_of(out, 400).result == ACCEPTED and rig.sup.armed
    out = rig.command_int(gcs.MAV_CMD_NAV_TAKEOFF, mi.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, z=3.0)
    assert ack_of(out, 22).result == ACCEPTED and rig.sup.mode == Mode.TAKEOFF
    assert rig.sup._plan.sample(1e3).p[2] == pytest.approx(-3.0)
    home_amsl = rig.link.snap.home.lla[2]
    out = rig.command_int(gcs.MAV_CMD_NAV_TAKEOFF, mi.MAV_FRAME_GLOBAL_INT, z=home_amsl + 4.0)
    assert ack_of(out).result == ACCEPTED
    assert rig.sup._plan.sample(1e3).p[2] == pytest.approx(-4.0, abs=1e-3)
    out = rig.command_int(gcs.MAV_CMD_NAV_TAKEOFF, mi.MAV_FRAME_BODY_FRD, z=4.0)
    assert ack_of(out).result == gcs.MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME
    out = rig.command_int(gcs.MAV_CMD_NAV_TAKEOFF, mi.MAV_FRAME_GLOBAL_INT, z=0.0)   # below home
    assert ack_of(out).result == DENIED


def test_command_int_set_mode_and_unknown(armed):
    base, main, sub = set_mode_params("RTL")
    out = armed.command_int(gcs.MAV_CMD_DO_SET_MODE, mi.MAV_FRAME_MISSION, base, main, sub)
    assert ack_of(out, 176).result == ACCEPTED and armed.sup.mode == Mode.RTL
    out = armed.command_int(mavlink.MAV_CMD_DO_REPOSITION, mi.MAV_FRAME_GLOBAL_INT)
    assert ack_of(out).result == UNSUPPORTED


# --- modes ----------------------------------------------------------------------------------------------

def test_do_set_mode_loiter_mission_land_rtl(armed):
    rig = armed
    out = rig.command(gcs.MAV_CMD_DO_SET_MODE, *set_mode_params("MISSION"))
    assert ack_of(out).result == DENIED and any("no mission" in t for t in texts(out))
    rig.upload(PLAN)
    out = rig.command(gcs.MAV_CMD_DO_SET_MODE, *set_mode_params("MISSION"))
    assert ack_of(out).result == ACCEPTED and rig.sup.mode == Mode.MISSION
    (mc,) = of_type(out, "MISSION_CURRENT")
    assert (mc.seq, mc.total, mc.mission_state, mc.mission_mode) == (0, 3, 3, 1)
    for name, mode in (("LOITER", Mode.HOLD), ("RTL", Mode.RTL), ("LAND", Mode.LAND),
                       ("LOITER", Mode.HOLD)):
        out = rig.command(gcs.MAV_CMD_DO_SET_MODE, *set_mode_params(name))
        assert ack_of(out, 176).result == ACCEPTED
        assert rig.sup.mode == mode
        hb = of_type(out, "HEARTBEAT")[-1]
        assert mavutil.mode_string_v10(hb) == name
        assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    mc = of_type(rig.tick(), "MISSION_CURRENT")[-1]
    assert (mc.mission_state, mc.mission_mode) == (gcs.MISSION_STATE_PAUSED, 2)


def test_set_mode_same_mode_is_a_no_op(armed):
    rig = armed
    rig.upload(PLAN)
    assert ack_of(rig.command(gcs.MAV_CMD_DO_SET_MODE, *set_mode_params("MISSION"))).result == ACCEPTED
    plan = rig.sup._plan
    out = rig.command(gcs.MAV_CMD_DO_SET_MODE, *set_mode_params("MISSION"))
    assert ack_of(out).result == ACCEPTED and rig.sup._plan is plan


def test_do_set_mode_ignores_armed_bit_and_accepts_packed_custom_mode(rig):
    rig.set_state()
    base, main, sub = set_mode_params("LOITER")
    out = rig.command(gcs.MAV_CMD_DO_SET_MODE, base | 128, main, sub)   # does not arm
    assert ack_of(out).result == ACCEPTED and not rig.sup.armed
    rig.command(gcs.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    out = rig.command(gcs.MAV_CMD_DO_SET_MODE, 1, modes.pack(4, 6))
    assert ack_of(out).result == ACCEPTED and rig.sup.mode == Mode.LAND


def test_legacy_set_mode(armed):
    rig = armed
    base, custom = modes.encode(Mode.LAND)
    out = rig.send(rig.g.set_mode_encode(1, base | 128, custom))       # QGC keeps the armed bit
    assert ack_of(out, gcs.MAV_CMD_DO_SET_MODE).result == ACCEPTED
    assert rig.sup.mode == Mode.LAND
    assert mavutil.mode_string_v10(of_type(out, "HEARTBEAT")[-1]) == "LAND"
    out = rig.send(rig.g.set_mode_encode(1, 1, modes.pack(3, 0)))     # POSCTL
    assert ack_of(out).result == DENIED and rig.sup.mode == Mode.LAND
    assert rig.send(rig.g.set_mode_encode(2, base, modes.pack(4, 3))) == []   # another vehicle
    assert rig.sup.mode == Mode.LAND


# --- addressing and counters ----------------------------------------------------------------------------

def test_messages_for_others_are_ignored_and_counted(rig):
    rig.set_state()
    assert rig.command(gcs.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=(2, 1)) == []
    assert rig.command(gcs.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=(1, 100)) == []
    assert rig.send(rig.g.mission_request_list_encode(7, 1, 0)) == []
    assert not rig.sup.armed
    assert rig.link.link_stats["not_for_us"] == 3
    out = rig.command(gcs.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=(0, 0))   # broadcast
    assert ack_of(out).result == ACCEPTED and rig.sup.armed


def test_silent_unknown_and_own_messages(rig):
    assert rig.send(rig.g.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                           0, 0, 0, 3)) == []
    # the legacy stream request (MAVProxy: every group at 4 Hz) is answered with each group's rate,
    # and changes none of them
    out = rig.send(rig.g.request_data_stream_encode(1, 1, 0, 4, 1))
    assert [(m.stream_id, m.message_rate, m.on_off) for m in out] == [
        (1, 5, 1), (2, 2, 1), (3, 5, 1), (6, 50, 1), (10, 50, 1), (11, 4, 1), (12, 5, 1)]
    assert rig.link.interval_us("ATTITUDE") == 20_000
    (m,) = rig.send(rig.g.request_data_stream_encode(1, 1, 10, 4, 1))
    assert (m.stream_id, m.message_rate) == (10, 50)
    assert rig.send(rig.g.request_data_stream_encode(1, 1, 99, 4, 1)) == []
    assert rig.send(rig.g.manual_control_encode(1, 0, 0, 500, 0, 0)) == []
    assert rig.send(rig.g.heartbeat_encode(2, 12, 0, 0, 3, 3), src=(1, 1)) == []
    st = rig.link.link_stats
    assert st["unknown"] == 1 and st["unknown_types"] == {"MANUAL_CONTROL": 1}
    assert st["silent"] == 1 and st["own_echo"] == 1 and st["received"] == 6
    assert GCS in rig.link.peers


def test_timesync_is_answered(rig):
    rig.now = 2.5
    (ts,) = rig.send(rig.g.timesync_encode(0, 123456789))
    assert ts.get_type() == "TIMESYNC" and ts.ts1 == 123456789 and ts.tc1 == 2_500_000_000


def test_sequence_gaps_count_as_lost(rig):
    for _ in range(3):
        rig.send(rig.g.heartbeat_encode(6, 8, 0, 0, 0, 3))
    rig.g.seq += 5                                               # five frames lost on the way
    rig.send(rig.g.heartbeat_encode(6, 8, 0, 0, 0, 3))
    assert rig.link.lost == 5
    rig.link.count_bad_packet(2)
    (ss,) = of_type(rig.tick(), "SYS_STATUS")
    assert ss.drop_rate_comm == round(10000 * 5 / 9) and ss.errors_comm == 2


# --- telemetry ------------------------------------------------------------------------------------------

def count_types(rig, t0, t1, dt=0.001):
    counts = {}
    for k in range(round((t1 - t0) / dt)):
        for m in rig.link.tick(t0 + k * dt):
            counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    return counts


def test_telemetry_rates_over_two_seconds(rig):
    rig.set_state()
    counts = count_types(rig, 0.0, 2.0)
    # NAV_CONTROLLER_OUTPUT waits for the controller's outputs, BATTERY_STATUS for a battery
    assert counts == {"HEARTBEAT": 2, "SYS_STATUS": 2, "ATTITUDE": 100, "LOCAL_POSITION_NED": 100,
                      "GLOBAL_POSITION_INT": 20, "EXTENDED_SYS_STATE": 10, "MISSION_CURRENT": 2,
                      "HOME_POSITION": 1, "VFR_HUD": 8, "GPS_RAW_INT": 10, "ATTITUDE_QUATERNION": 20,
                      "SERVO_OUTPUT_RAW": 10, "ALTITUDE": 10, "SYSTEM_TIME": 2, "TIMESYNC": 1}


def test_no_state_means_no_state_telemetry(rig):
    counts = count_types(rig, 0.0, 1.0)
    assert counts["HEARTBEAT"] == 1 and counts["SYS_STATUS"] == 1
    assert not {"ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT"} & set(counts)


def test_set_message_interval_changes_disables_and_restores(rig):
    rig.set_state()
    out = rig.command(gcs.MAV_CMD_SET_MESSAGE_INTERVAL, 30, 100_000)
    assert ack_of(out, 511).result == ACCEPTED
    assert count_types(rig, 0.0, 2.0)["ATTITUDE"] == 20
    (mi_msg,) = of_type(rig.command(gcs.MAV_CMD_GET_MESSAGE_INTERVAL, 30), "MESSAGE_INTERVAL")
    assert (mi_msg.message_id, mi_msg.interval_us) == (30, 100_000)
    assert ack_of(rig.command(gcs.MAV_CMD_SET_MESSAGE_INTERVAL, 30, -1)).result == ACCEPTED
    assert "ATTITUDE" not in count_types(rig, 2.0, 4.0)
    (mi_msg,) = of_type(rig.command(gcs.MAV_CMD_GET_MESSAGE_INTERVAL, 30), "MESSAGE_INTERVAL")
    assert mi_msg.interval_us == -1
    assert ack_of(rig.command(gcs.MAV_CMD_SET_MESSAGE_INTERVAL, 30, 0)).result == ACCEPTED
    assert count_types(rig, 4.0, 6.0)["ATTITUDE"] == 100
    assert ack_of(rig.command(gcs.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 500_000)).result == ACCEPTED
    assert count_types(rig, 6.0, 8.0)["HEARTBEAT"] == 4
    out = rig.command(gcs.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_RAW_IMU, 200_000)
    assert ack_of(out).result == UNSUPPORTED


def test_configured_rates_by_name():
    rig = Rig(config=GcsConfig(rates_hz={"ATTITUDE": 10, "HOME_POSITION": 0}))
    rig.set_state()
    counts = count_types(rig, 0.0, 1.0)
    assert counts["ATTITUDE"] == 10 and "HOME_POSITION" not in counts
    assert rig.link.interval_us("ATTITUDE") == 100_000 and rig.link.interval_us(242) is None


def test_state_telemetry_fields(rig):
    yaw = math.radians(90.0)
    rig.now = 1.25
    rig.set_state(p=(10.0, -20.0, -5.0), v=(1.0, -2.0, 0.5), q=level(yaw), omega=(0.1, 0.2, 0.3))
    out = rig.wire_out([rig.link.message("ATTITUDE", rig.now), rig.link.message("LOCAL_POSITION_NED", rig.now),
                        rig.link.message("GLOBAL_POSITION_INT", rig.now)])
    att, lpos, gpos = out
    assert att.time_boot_ms == 1250 == lpos.time_boot_ms == gpos.time_boot_ms
    assert att.yaw == pytest.approx(yaw) and att.roll == pytest.approx(0.0, abs=1e-6)
    assert (att.rollspeed, att.pitchspeed, att.yawspeed) == pytest.approx((0.1, 0.2, 0.3))
    assert (lpos.x, lpos.y, lpos.z, lpos.vx, lpos.vy, lpos.vz) == pytest.approx((10, -20, -5, 1, -2, 0.5))
    lat0, lon0, alt0 = rig.link.snap.home.lla
    assert gpos.lat == round((lat0 + math.degrees(10.0 / geodesy.EARTH_RADIUS_M)) * 1e7)
    assert (gpos.lat, gpos.lon) == geodesy.MapProjection(lat0, lon0).reproject_e7(10.0, -20.0)
    assert gpos.lon < round(lon0 * 1e7)                          # west of home
    n, e, d = gcs.lla_to_ned(rig.link.snap.home.lla, (0, 0, 0), gpos.lat / 1e7, gpos.lon / 1e7,
                             gpos.alt / 1e3)
    assert (n, e, d) == pytest.approx((10.0, -20.0, -5.0), abs=0.02)
    assert gpos.alt == round((alt0 + 5.0) * 1000) and gpos.relative_alt == 5000
    assert (gpos.vx, gpos.vy, gpos.vz, gpos.hdg) == (100, -200, 50, 9000)


def test_sys_status_health_follows_the_estimate(rig):
    (ss,) = rig.wire_out([rig.link.message("SYS_STATUS", 0.0)])
    assert ss.onboard_control_sensors_present == gcs.DEFAULT_SENSORS
    assert not ss.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK
    assert ss.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    assert (ss.voltage_battery, ss.current_battery, ss.battery_remaining) == (65535, -1, -1)
    rig.set_state()
    (ss,) = rig.wire_out([rig.link.message("SYS_STATUS", 0.0)])
    # and the geofence's health bit although there is none (MAVProxy says "fence breach" otherwise)
    assert ss.onboard_control_sensors_health == gcs.DEFAULT_SENSORS | gcs.SENSOR_GEOFENCE
    assert not ss.onboard_control_sensors_present & gcs.SENSOR_GEOFENCE
    for bit in ("SENSOR_3D_GYRO", "SENSOR_3D_ACCEL", "SENSOR_3D_MAG", "SENSOR_GPS", "PREARM_CHECK"):
        assert ss.onboard_control_sensors_health & getattr(mavlink, "MAV_SYS_STATUS_" + bit)


def test_extended_sys_state_reports_landed_state(armed):
    (ext,) = of_type(armed.tick(), "EXTENDED_SYS_STATE")
    assert (ext.vtol_state, ext.landed_state) == (0, Landed.ON_GROUND)
    armed.sup.observe(VehicleState(0.0, (0, 0, -3), (0, 0, 0), level(), (0, 0, 0)))
    armed.command(gcs.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5)
    armed.sup.observe(VehicleState(0.0, (0, 0, -3), (0, 0, 0), level(), (0, 0, 0)))
    (ext,) = of_type(armed.tick(0.001), "EXTENDED_SYS_STATE")   # sent on the change, not on the grid
    assert ext.landed_state == Landed.TAKEOFF


def test_statustext_events_and_chunking(rig):
    rig.sup.text("short one", 3)
    rig.sup.text("x" * 60 + "y" * 50)
    out = of_type(rig.tick(), "STATUSTEXT")
    assert (out[0].text, out[0].severity, out[0].id) == ("short one", 3, 0)
    chunks = out[1:]
    assert [c.chunk_seq for c in chunks] == [0, 1, 2] and len({c.id for c in chunks}) == 1
    assert chunks[0].id != 0 and "".join(c.text for c in chunks) == "x" * 60 + "y" * 50


# --- one-shot requests ----------------------------------------------------------------------------------

def test_request_message_autopilot_version_and_home(rig):
    out = rig.command(gcs.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack_of(out, 512).result == ACCEPTED
    (av,) = of_type(out, "AUTOPILOT_VERSION")
    for cap in ("MISSION_INT", "COMMAND_INT", "MAVLINK2", "MISSION_FENCE", "MISSION_RALLY"):
        assert av.capabilities & getattr(mavlink, "MAV_PROTOCOL_CAPABILITY_" + cap)
    assert not av.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_FTP
    assert av.flight_sw_version >> 24 == 0 and (av.flight_sw_version >> 16) & 0xFF == 1
    out = rig.command(gcs.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
    assert ack_of(out, 520).result == ACCEPTED and of_type(out, "AUTOPILOT_VERSION")
    out = rig.command(gcs.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION)
    (home,) = of_type(out, "HOME_POSITION")
    lat, lon, alt = rig.link.snap.home.lla
    assert (home.latitude, home.longitude, home.altitude) == (round(lat * 1e7), round(lon * 1e7),
                                                              round(alt * 1e3))
    assert list(home.q) == [1.0, 0.0, 0.0, 0.0]


def test_mavproxy_connect_requests(rig):
    # MAVProxy asks GET_HOME_POSITION (410) addressed to component 0 until it has a HOME_POSITION
    out = rig.command(gcs.MAV_CMD_GET_HOME_POSITION, target=(1, 0))
    assert ack_of(out, 410).result == ACCEPTED and of_type(out, "HOME_POSITION")
    out = rig.command(gcs.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_RAW_IMU)
    assert ack_of(out).result == UNSUPPORTED and not texts(out)
    out = rig.command(gcs.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_ATTITUDE)   # no state yet
    assert ack_of(out).result == TEMP_REJECTED and not texts(out)
    rig.set_state()
    out = rig.command(gcs.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_ATTITUDE)
    assert ack_of(out).result == ACCEPTED and of_type(out, "ATTITUDE")


# --- parameters -----------------------------------------------------------------------------------------

def test_param_table_list_and_read():
    rig = Rig(params={"QUAV_TKO_ALT": 2.0, "QUAV_RATE": 50.0})
    out = rig.send(rig.g.param_request_list_encode(1, 1))
    assert [(p.param_id, p.param_value, p.param_index, p.param_count, p.param_type) for p in out] == [
        ("QUAV_TKO_ALT", 2.0, 0, 2, 9), ("QUAV_RATE", 50.0, 1, 2, 9)]
    (p,) = rig.send(rig.g.param_request_read_encode(1, 1, b"QUAV_RATE", -1))
    assert (p.param_id, p.param_index) == ("QUAV_RATE", 1)
    (p,) = rig.send(rig.g.param_request_read_encode(1, 1, b"", 0))
    assert p.param_id == "QUAV_TKO_ALT"
    assert rig.send(rig.g.param_request_read_encode(1, 1, b"NOPE", -1)) == []
    (p,) = rig.send(rig.g.param_set_encode(1, 1, b"QUAV_RATE", 10.0, 9))   # read-only: old value back
    assert p.param_value == 50.0


def test_param_table_empty_and_seam():
    assert Rig().send(Rig().g.param_request_list_encode(1, 1)) == []

    class Source:                      # anything with values() -> Mapping
        def values(self):
            return {"A": 1.0}

    rig = Rig(params=Source())
    assert [p.param_id for p in rig.send(rig.g.param_request_list_encode(1, 1))] == ["A"]

    class Service:                     # the full parameter service plugs in here
        def __init__(self):
            self.seen = []

        def handle(self, msg, now, sender):
            self.seen.append((msg.get_type(), sender))
            return []

        def tick(self, now):
            return []

    svc = Service()
    rig = Rig(params=svc)
    rig.send(rig.g.param_request_list_encode(1, 0))
    assert rig.link.params is svc and svc.seen == [("PARAM_REQUEST_LIST", GCS)]
    assert isinstance(Rig().link.params, ParamTable)


# --- missions -------------------------------------------------------------------------------------------

def test_set_mission_current(armed):
    rig = armed
    out = rig.command(gcs.MAV_CMD_DO_SET_MISSION_CURRENT, 0)
    assert ack_of(out).result == DENIED and texts(out)          # no mission
    rig.upload(PLAN)
    out = rig.command(gcs.MAV_CMD_DO_SET_MISSION_CURRENT, 2)
    assert ack_of(out, 224).result == ACCEPTED
    (mc,) = of_type(out, "MISSION_CURRENT")
    assert (mc.seq, mc.total, mc.mission_state) == (2, 3, gcs.MISSION_STATE_NOT_STARTED)
    out = rig.command(gcs.MAV_CMD_DO_SET_MISSION_CURRENT, -1)
    assert ack_of(out).result == ACCEPTED and of_type(out, "MISSION_CURRENT")[0].seq == 2
    assert ack_of(rig.command(gcs.MAV_CMD_DO_SET_MISSION_CURRENT, 3)).result == DENIED
    assert rig.sup.current_seq == 2
    out = rig.send(rig.g.mission_set_current_encode(1, 1, 1))   # the legacy message
    assert of_type(out, "MISSION_CURRENT")[0].seq == 1 and rig.sup.current_seq == 1


def fly(rig, t0, t1, dt=0.01):
    """Perfect tracking: the state follows the supervisor's reference. Returns what the link sent."""
    sent = []
    s = rig.vehicle.state
    t = t0
    while t < t1:
        rig.now = t
        ref = rig.sup.reference(t, s)
        if ref is not None:
            s = VehicleState(t, ref.p, ref.v, level(ref.yaw), (0.0, 0.0, 0.0))
        else:
            s = VehicleState(t, s.p, (0.0, 0.0, 0.0), s.q, (0.0, 0.0, 0.0))
        rig.sup.observe(s)
        rig.vehicle.publish_state(s)
        sent += rig.tick(t)
        t = round(t + dt, 9)
    return sent


def test_mission_end_to_end_through_the_link(rig):
    rig.set_state()
    client = rig.upload(PLAN)
    assert len(rig.link.mission.plan()) == 3 and len(rig.sup.plan_items) == 3
    (mc,) = of_type(rig.tick(), "MISSION_CURRENT")
    assert (mc.seq, mc.total, mc.mission_state) == (0, 3, gcs.MISSION_STATE_NOT_STARTED)
    # download it back through the link
    out = client.start_download((1, 1), rig.now)
    while out:
        replies = [r for m in out for r in rig.send(m)]
        out = [r for m in replies for r in client.handle(m, rig.now)]
    assert client.ok and [it.position() for it in client.items] == [it.position() for it in PLAN]
    assert ack_of(rig.command(gcs.MAV_CMD_COMPONENT_ARM_DISARM, 1)).result == ACCEPTED
    out = rig.command(gcs.MAV_CMD_MISSION_START, 0, 0)
    assert ack_of(out, 300).result == ACCEPTED
    assert rig.sup.mode == Mode.MISSION
    assert mavutil.mode_string_v10(of_type(out, "HEARTBEAT")[-1]) == "MISSION"
    (mc,) = of_type(out, "MISSION_CURRENT")
    assert (mc.seq, mc.total, mc.mission_state, mc.mission_mode) == (0, 3, gcs.MISSION_STATE_ACTIVE, 1)
    sent = fly(rig, rig.now, 30.0)
    reached = [m.seq for m in of_type(sent, "MISSION_ITEM_REACHED")]
    assert reached and reached[-3:] == [0, 1, 2] and sorted(set(reached)) == [0, 1, 2]
    currents = [m.seq for m in of_type(sent, "MISSION_CURRENT")]
    assert currents.index(1) < currents.index(2)
    last = of_type(sent, "MISSION_CURRENT")[-1]
    assert (last.mission_state, last.mission_mode) == (gcs.MISSION_STATE_COMPLETE, 2)
    assert "mission complete" in texts(sent)
    assert rig.sup.mode == Mode.HOLD
    assert mavutil.mode_string_v10(of_type(sent, "HEARTBEAT")[-1]) == "LOITER"


def test_retransmitted_command_is_not_executed_again(rig):
    rig.set_state()
    rig.upload(PLAN)
    rig.command(gcs.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    rig.command(gcs.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 2)
    fly(rig, 0.0, 10.0)                                          # up and holding: no climb leg
    assert rig.sup.mode == Mode.HOLD
    assert ack_of(rig.command(gcs.MAV_CMD_MISSION_START, 0, 0)).result == ACCEPTED
    fly(rig, 10.0, 14.8)                                         # within the retransmission window
    assert rig.sup.current_seq >= 1
    seq = rig.sup.current_seq
    out = rig.command(gcs.MAV_CMD_MISSION_START, 0, 0, confirmation=1)    # our ACK was lost
    assert ack_of(out).result == ACCEPTED
    assert rig.sup.current_seq == seq and rig.link.commands_repeated == 1
    out = rig.command(gcs.MAV_CMD_MISSION_START, 0, 0)                     # a new request: restarts
    assert ack_of(out).result == ACCEPTED and rig.sup.current_seq == 0
    # a repeated refusal is refused again
    rig.command(gcs.MAV_CMD_COMPONENT_ARM_DISARM, 0, gcs.FORCE_MAGIC)
    assert ack_of(rig.command(gcs.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3)).result == DENIED
    out = rig.command(gcs.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3, confirmation=1)
    assert ack_of(out).result == DENIED and rig.link.commands_repeated == 2


def test_land_and_rtl_commands(armed):
    rig = armed
    assert ack_of(rig.command(gcs.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 2)).result == ACCEPTED
    out = rig.command(gcs.MAV_CMD_NAV_RETURN_TO_LAUNCH)
    assert ack_of(out, 20).result == ACCEPTED and rig.sup.mode == Mode.RTL
    out = rig.command(gcs.MAV_CMD_NAV_LAND)
    assert ack_of(out, 21).result == ACCEPTED and rig.sup.mode == Mode.LAND
    assert mavutil.mode_string_v10(of_type(out, "HEARTBEAT")[-1]) == "LAND"


def test_plan_replacement_resets_mission_state(armed):
    rig = armed
    rig.upload(PLAN)
    rig.command(gcs.MAV_CMD_MISSION_START, 0)
    rig.command(gcs.MAV_CMD_DO_SET_MODE, *set_mode_params("LOITER"))
    assert of_type(rig.tick(), "MISSION_CURRENT")[-1].mission_state == gcs.MISSION_STATE_PAUSED
    rig.upload(PLAN[:2])
    mc = of_type(rig.tick(rig.now + 1.0), "MISSION_CURRENT")[-1]
    assert (mc.seq, mc.total, mc.mission_state) == (0, 2, gcs.MISSION_STATE_NOT_STARTED)
    client = MissionClient(*GCS)
    out = client.start_clear((1, 1), rig.now)
    replies = [r for m in out for r in rig.send(m)]
    assert of_type(replies, "MISSION_ACK")[0].type == 0
    mc = of_type(replies, "MISSION_CURRENT")[-1]
    assert (mc.total, mc.mission_state) == (65535, gcs.MISSION_STATE_NO_MISSION)


def test_a_plan_replaced_or_cleared_in_flight_reports_the_plan_still_flying(armed):
    """An upload or a clear during a mission changes the stored plan, not the one in flight (the new
    one flies at the next start): MISSION_CURRENT keeps describing the flight until it ends."""
    rig = armed
    rig.upload(PLAN)
    assert ack_of(rig.command(gcs.MAV_CMD_MISSION_START, 0, 0)).result == ACCEPTED
    fly(rig, rig.now, 1.0)
    rig.upload(PLAN[:2])
    mc = of_type(rig.tick(rig.now + 1.0), "MISSION_CURRENT")[-1]
    assert (mc.total, mc.mission_state, mc.mission_mode) == (3, gcs.MISSION_STATE_ACTIVE, 1)
    client = MissionClient(*GCS)
    replies = [r for m in client.start_clear((1, 1), rig.now) for r in rig.send(m)]
    assert of_type(replies, "MISSION_ACK")[0].type == 0 and rig.link.mission.plan() == ()
    mc = of_type(replies, "MISSION_CURRENT")[-1]
    assert (mc.total, mc.mission_state) == (3, gcs.MISSION_STATE_ACTIVE)
    assert rig.sup.mode == Mode.MISSION and not rig.sup.mission_done
    # once the flown plan ends, the stored (empty) one is what the vehicle reports
    sent = fly(rig, rig.now, 30.0)
    assert rig.sup.mission_done
    last = of_type(sent, "MISSION_CURRENT")[-1]
    assert last.total == 65535 and last.mission_state == gcs.MISSION_STATE_NO_MISSION


# --- long-running commands: calibration -----------------------------------------------------------------

def calibrating_rig(seconds=1.0):
    from quav_autopilot.runtime.calibration import CalibrationService
    rig = Rig()
    rig.params = {}
    svc = CalibrationService(set_params=lambda values, now: rig.params.update(values),
                             say=rig.sup.text, armed=lambda: rig.sup.armed,
                             attitude=lambda: rig.vehicle.state.q if rig.vehicle.state else None,
                             config={"gyro_cal_s": seconds, "accel_cal_s": seconds})
    rig.vehicle.attach_calibration(svc)
    rig.svc = svc
    rig.set_state()
    return rig


def run_imu(rig, seconds, gyro=(0.01, -0.02, 0.005), t_end=None):
    """1 kHz IMU samples into the calibration, the link ticked every 4 ms: what it sent."""
    out = []
    n = int(round(seconds / 0.001))
    t0 = rig.now
    for k in range(1, n + 1):
        t = t0 + k * 0.001
        if rig.svc.active:
            rig.svc.sample(t, (0.0, 0.0, -9.81), gyro)
        if k % 4 == 0:
            out += rig.tick(t)
    return out


def test_calibration_reports_in_progress_then_the_result_to_its_sender():
    rig = calibrating_rig(1.0)
    first = ack_of(rig.command(gcs.MAV_CMD_PREFLIGHT_CALIBRATION, 1.0))
    assert (first.result, first.progress) == (gcs.MAV_RESULT_IN_PROGRESS, 0)
    assert rig.heartbeat().system_status == gcs.MAV_STATE_CALIBRATING
    out = run_imu(rig, 1.2)
    acks = of_type(out, "COMMAND_ACK")
    assert all(a.command == gcs.MAV_CMD_PREFLIGHT_CALIBRATION and (a.target_system, a.target_component) == GCS
               for a in acks)
    # IN_PROGRESS every 0.5 s of vehicle time with the progress so far, then ACCEPTED (100)
    assert [(a.result, a.progress) for a in acks] == [(5, 49), (5, 99), (0, 100)]
    assert rig.params == pytest.approx({"CAL_GYRO0_XOFF": 0.01, "CAL_GYRO0_YOFF": -0.02,
                                        "CAL_GYRO0_ZOFF": 0.005}, abs=1e-9)
    said = texts(out)
    assert "[cal] calibration done: gyro" in said and any(t.startswith("[cal] progress <") for t in said)
    assert rig.heartbeat().system_status == gcs.MAV_STATE_STANDBY
    assert rig.link.commands_by_result == {"IN_PROGRESS": 1, "ACCEPTED": 1}


def test_a_finished_calibration_says_its_offsets_and_result_before_its_final_ack():
    # a GCS that stops listening at the final ACK must already have the texts that explain it
    rig = calibrating_rig(1.0)
    rig.command(gcs.MAV_CMD_PREFLIGHT_CALIBRATION, 1.0)
    out = run_imu(rig, 1.2)
    final = max(i for i, m in enumerate(out) if m.get_type() == "COMMAND_ACK")
    assert out[final].result == ACCEPTED
    said = [m.text for m in out[:final] if m.get_type() == "STATUSTEXT"]
    assert said[-2:] == ["gyro offsets +0.0100 -0.0200 +0.0050 rad/s", "[cal] calibration done: gyro"]


def test_a_retransmission_while_running_gets_its_progress_and_is_not_restarted():
    rig = calibrating_rig(2.0)
    rig.command(gcs.MAV_CMD_PREFLIGHT_CALIBRATION, 1.0)
    run_imu(rig, 0.8)
    again = ack_of(rig.command(gcs.MAV_CMD_PREFLIGHT_CALIBRATION, 1.0, confirmation=1))
    assert again.result == gcs.MAV_RESULT_IN_PROGRESS and 38 <= again.progress <= 40
    assert rig.link.commands_repeated == 1
    # a new request (confirmation 0) while one runs: busy
    busy = rig.command(gcs.MAV_CMD_PREFLIGHT_CALIBRATION, 1.0)
    assert ack_of(busy).result == TEMP_REJECTED and "in progress" in texts(busy)[0]
    # arming is refused until it is done
    arm = rig.command(gcs.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack_of(arm).result == TEMP_REJECTED and texts(arm) == ["arm: calibration in progress"]
    assert not rig.sup.armed
    out = run_imu(rig, 1.5)
    assert [a.result for a in of_type(out, "COMMAND_ACK")][-1] == ACCEPTED
    # after the end, a late retransmission of the original gets the final answer
    late = ack_of(rig.command(gcs.MAV_CMD_PREFLIGHT_CALIBRATION, 1.0, confirmation=2))
    assert late.result == ACCEPTED
    rig.set_state()
    assert ack_of(rig.command(gcs.MAV_CMD_COMPONENT_ARM_DISARM, 1)).result == ACCEPTED


def test_cancel_answers_the_canceller_and_the_original_gets_cancelled():
    rig = calibrating_rig(2.0)
    rig.command(gcs.MAV_CMD_PREFLIGHT_CALIBRATION, 1.0)
    run_imu(rig, 0.3)
    other = (250, 191)           # a second ground station cancels it
    cancel = rig.send(rig.g.command_long_encode(1, 1, gcs.MAV_CMD_PREFLIGHT_CALIBRATION, 0, *[0.0] * 7), src=other)
    c = [m for m in cancel if m.get_type() == "COMMAND_ACK"]
    assert len(c) == 1 and c[0].result == ACCEPTED and (c[0].target_system, c[0].target_component) == other
    out = rig.tick(rig.now + 0.004)
    final = ack_of(out)                              # addressed to the first GCS
    assert final.result == gcs.MAV_RESULT_CANCELLED and 10 <= final.progress <= 20
    assert "[cal] calibration cancelled" in texts(out) and rig.params == {}
    assert not of_type(run_imu(rig, 1.0), "COMMAND_ACK")     # nothing more about it


def test_refused_calibrations_say_why_and_without_a_service_it_is_unsupported():
    rig = calibrating_rig()
    out = rig.command(gcs.MAV_CMD_PREFLIGHT_CALIBRATION, 0, 0, 0, 0, 1.0)   # 6-side accel
    assert ack_of(out).result == DENIED and "turned by hand" in "".join(texts(out))   # chunked
    assert ack_of(Rig().command(gcs.MAV_CMD_PREFLIGHT_CALIBRATION, 1.0)).result == UNSUPPORTED
    # armed: denied
    assert ack_of(rig.command(gcs.MAV_CMD_COMPONENT_ARM_DISARM, 1)).result == ACCEPTED
    out = rig.command(gcs.MAV_CMD_PREFLIGHT_CALIBRATION, 1.0)
    assert ack_of(out).result == DENIED and texts(out) == ["calibration: disarm first"]
