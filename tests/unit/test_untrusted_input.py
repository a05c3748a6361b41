"""Input that must not crash or hang the autopilot: CRC-valid HIL frames with non-finite or absurd
fields, time stamps that jump, and messages whose handling raises (the "Trust" issue).

The autopilot is fed the plant's real HIL datagrams (quav_sitl_plant.hil.HilLink over a held plant: the
vehicle sits still at 2 m), with one frame re-encoded with bad fields (same sender, same sequence
number, valid CRC). No sockets, no clock: everything runs on the samples' own time.
"""
import dataclasses
import math

import pytest

from quav_autopilot.app import Autopilot
from quav_autopilot.config import autopilot_config
from quav_autopilot.control.config import controller_config
from quav_sitl_plant.dynamics import Plant
from quav_sitl_plant.hil import HilLink
from quav_sitl_plant.vehicle import load_vehicle
from quav_wire import (MSG_ID_HIL_SENSOR, MSG_ID_HIL_STATE_QUATERNION, MSG_ID_ODOMETRY, FrameParser)
from quav_wire.codec import Encoder

MSG_ID_HIL_GPS = 113
SOURCES = ("odometry", "ground_truth", "ground_truth_imu")
HELD = (0.0, 0.0, -2.0)
NAN, INF = math.nan, math.inf


class HilRig:
    """An Autopilot (lockstep unless told) fed by a held plant's HIL datagrams."""

    def __init__(self, source: str, lockstep: bool = True):
        cfg = dataclasses.replace(autopilot_config(), state_source=source, lockstep=lockstep)
        ctrl = controller_config()
        self.ap = Autopilot(cfg, ctrl)
        self.plant = Plant(load_vehicle(), ctrl.dt, position=HELD, held=True)
        self.hil = HilLink(self.plant, sysid=cfg.sysid)
        self.parser = FrameParser()

    def sample(self) -> bytes:
        return self.hil.sample()

    def step(self, data: bytes | None = None):
        """One sample (or `data`) to the autopilot, then one plant step; the autopilot's reply."""
        reply = self.ap.on_hil(self.sample() if data is None else data)
        self.ap.after_step(self.ap.clock.now)
        self.plant.step((0.0, 0.0, 0.0, 0.0))
        return reply

    def run(self, n: int) -> None:
        for _ in range(n):
            self.step()

    def until(self, msgid: int) -> bytes:
        """Step until the next sample holds `msgid`; that sample (not yet sent)."""
        for _ in range(500):
            data = self.sample()
            if msgid in [f.msgid for f in self.parser.feed(data)]:
                return data
            self.step(data)
        raise AssertionError(f"no message {msgid} in 500 samples")

    def corrupt(self, data: bytes, msgid: int, **changes) -> bytes:
        """`data` with its `msgid` frame re-encoded with `changes` (CRC-valid); every frame when msgid is None."""
        out = b""
        for f in self.parser.feed(data):
            if msgid is None or f.msgid == msgid:
                out += Encoder(f.sysid, f.compid, f.seq).encode(f.msg._replace(**changes))
            else:
                out += f.raw
        return out


# ---------------------------------------------------------------------------------------- non-finite


BAD_FIELDS = [
    (MSG_ID_HIL_SENSOR, dict(xgyro=INF)), (MSG_ID_HIL_SENSOR, dict(ygyro=NAN)),
    (MSG_ID_HIL_SENSOR, dict(zacc=NAN)), (MSG_ID_HIL_SENSOR, dict(xacc=-INF)),
    (MSG_ID_HIL_SENSOR, dict(zgyro=3e38)),
    (MSG_ID_HIL_STATE_QUATERNION, dict(attitude_quaternion=(NAN, 0.0, 0.0, 0.0))),
    (MSG_ID_HIL_STATE_QUATERNION, dict(rollspeed=INF)),
    (MSG_ID_HIL_STATE_QUATERNION, dict(lat=2 ** 31 - 1, lon=-(2 ** 31))),
    (MSG_ID_ODOMETRY, dict(x=NAN)), (MSG_ID_ODOMETRY, dict(vz=INF)),
    (MSG_ID_ODOMETRY, dict(q=(1.0, NAN, 0.0, 0.0))),
    (MSG_ID_HIL_GPS, dict(lat=2 ** 31 - 1, vel=65535, vn=-32768)),
]


@pytest.mark.parametrize("source", SOURCES)
@pytest.mark.parametrize("msgid,changes", BAD_FIELDS, ids=lambda v: str(v))
def test_non_finite_or_absurd_hil_fields_are_dropped_and_the_estimate_keeps_its_good_state(source, msgid, changes):
    rig = HilRig(source)
    rig.run(30)
    ap = rig.ap
    good = ap.state
    assert good is not None and good.is_finite()
    bad = rig.corrupt(rig.until(msgid), msgid, **changes)
    before = ap.source_stats.as_dict()
    rig.step(bad)                                   # must not raise
    s = ap.state
    assert s.is_finite() and math.dist(s.p, HELD) < 0.05 and abs(s.q[0]) > 0.999, s
    used = (msgid == MSG_ID_ODOMETRY and source == "odometry") or \
        (msgid == MSG_ID_HIL_STATE_QUATERNION and source != "odometry") or \
        (msgid == MSG_ID_HIL_SENSOR and source == "ground_truth_imu")
    after = ap.source_stats.as_dict()
    if used:                                        # refused by the source and counted
        assert after["accepted"] == before["accepted"] or msgid == MSG_ID_HIL_SENSOR, (before, after)
        refused = {k: after[k] - before[k] for k in after if k != "accepted" and after[k] != before[k]}
        assert sum(refused.values()) == 1, (before, after)
    # later good samples are taken again: the estimate moves on in time and stays put in space
    t_bad = ap.state.t
    rig.run(30)
    s = ap.state
    assert s.t > t_bad and s.is_finite() and math.dist(s.p, HELD) < 0.05, s
    assert ap.control_errors == 0


def test_an_infinite_gyro_on_the_imu_source_is_counted_as_a_refused_imu_sample():
    rig = HilRig("ground_truth_imu")
    rig.run(30)
    for k, changes in enumerate((dict(xgyro=INF), dict(ygyro=NAN), dict(zacc=NAN), dict(zgyro=3e38))):
        rig.step(rig.corrupt(rig.sample(), MSG_ID_HIL_SENSOR, **changes))
        assert rig.ap.source_stats.imu_refused == k + 1
    rig.run(30)
    assert rig.ap.source_stats.imu_refused == 4 and rig.ap.state.is_finite()
    assert rig.ap.stats_dict()["state_source"]["imu_refused"] == 4


# ---------------------------------------------------------------------------------------- time jumps


@pytest.mark.parametrize("source", SOURCES)
@pytest.mark.parametrize("jump_us", [2_000_000, 10 ** 12, 9_300_000_000_000_000, 2 ** 64 - 1])
def test_a_sample_far_ahead_in_time_is_dropped_and_counted_not_latched(source, jump_us):
    """Lockstep: the vehicle's clock is HIL_SENSOR.time_usec. A CRC-valid sample far in the future used to
    become the clock: every later real sample was "backwards", the autopilot went silent."""
    rig = HilRig(source)
    rig.run(30)
    ap = rig.ap
    t0 = ap.clock.now_us
    data = rig.sample()
    future = rig.corrupt(data, None, time_usec=min(2 ** 64 - 1, rig.hil.time_us + jump_us))
    assert rig.ap.on_hil(future) is None                   # no reply: not a sample of this run
    assert ap.clock.now_us == t0 and ap.time_jumps == 1 and ap.backwards_samples == 0
    assert ap.stats_dict()["time_jumps"] == 1
    assert rig.step(data) is not None                      # the real sample is answered
    for _ in range(30):
        assert rig.step() is not None
    assert ap.clock.now_us == rig.hil.time_us - rig.hil.dt_us and ap.state.t == pytest.approx(ap.clock.now)
    out = ap.gcs.tick(ap.clock.now) if ap.gcs is not None else []
    assert out is not None


@pytest.mark.parametrize("source", SOURCES)
def test_real_time_a_sample_far_ahead_does_not_move_the_clock_mapping(source):
    rig = HilRig(source, lockstep=False)
    receipt = 1_000_000

    def feed(data):
        nonlocal receipt
        receipt += 1000
        rig.ap.on_hil(data, receipt)
        rig.plant.step((0.0, 0.0, 0.0, 0.0))

    for _ in range(30):
        feed(rig.sample())
    ap = rig.ap
    t_before = ap.state.t
    data = rig.sample()
    feed(rig.corrupt(data, None, time_usec=2 ** 63))
    assert ap.sync.jumps >= 1 and ap.state.t == t_before
    for _ in range(30):
        feed(rig.sample())
    # the state's time goes on at the remote's spacing from where it was (31 ms; ground truth: 200 Hz)
    assert 0.025 <= ap.state.t - t_before <= 0.036 and ap.state.is_finite()
    assert ap.stats_dict()["clock_sync"]["jumps"] >= 1


# ---------------------------------------------------------------------------------------- integer packing

import os  # noqa: E402

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from quav_autopilot.estimation.state import VehicleState  # noqa: E402
from quav_autopilot.link.gcs import GcsLink  # noqa: E402
from quav_autopilot.link.snapshot import BatteryReading, ControlOutputs  # noqa: E402
from quav_autopilot.vehicle import Vehicle  # noqa: E402
from quav_autopilot.runtime.supervisor import Supervisor, SupervisorConfig  # noqa: E402
from quav_wire.codec import BatteryStatus  # noqa: E402

GCS = (255, 190)
MAV_CMD_SET_MESSAGE_INTERVAL, MAV_CMD_GET_MESSAGE_INTERVAL, MAV_CMD_REQUEST_MESSAGE = 511, 510, 512
INT64_MAX = 2 ** 63 - 1


class GcsRig:
    """A GcsLink over a Supervisor, a pymavlink GCS on the other side (as tests/unit/test_gcs_link.py)."""

    def __init__(self):
        self.sup = Supervisor(SupervisorConfig(), lambda items, start, yaw: None)
        self.vehicle = Vehicle(self.sup)
        self.link = GcsLink(self.vehicle)
        self.g = mavlink.MAVLink(None, *GCS)
        self.vparse, self.gparse = mavlink.MAVLink(None), mavlink.MAVLink(None)
        self.now = 0.0

    def wire_out(self, msgs):
        out = []
        for m in msgs:
            out += self.gparse.parse_buffer(self.link.encode(m)) or []
        return out

    def send(self, msg):
        buf = msg.pack(self.g)
        self.g.seq = (self.g.seq + 1) % 256
        out = []
        for m in self.vparse.parse_buffer(buf) or []:
            out += self.link.handle(m, self.now)
        assert self.link.handler_errors == 0, self.link.last_error
        return self.wire_out(out)

    def command(self, cmd, *params):
        p = list(params) + [0.0] * (7 - len(params))
        return self.send(self.g.command_long_encode(1, 1, cmd, 0, *p))


# the vehicle's clock can reach 2^64-1 us (HIL_SENSOR.time_usec is a uint64); int64 ns ends at 9.2e15 us
@pytest.mark.parametrize("now", [9.3e9, 1.8446744073709552e13])
def test_every_message_packs_at_any_time_the_clock_can_show(now):
    rig = GcsRig()
    rig.now = now
    s = VehicleState(now, (1e5, -1e5, 1e5), (1e5, -1e5, 1e5), (1.0, 0.0, 0.0, 0.0), (1e5, 1e5, 1e5))
    rig.sup.observe(s)
    rig.vehicle.publish_state(s)
    rig.vehicle.publish_battery(BatteryReading.from_status(BatteryStatus(0, 1, 1, 32767, (4200,) * 4 + (65535,) * 6,
                                                                         300, 0, 0, 100)))
    rig.vehicle.publish_control(ControlOutputs((0.5,) * 4, 10.0, 20.0, (0.0, 0.0, 0.0), (-1e5, 1e5, -1e5), (1e5,) * 3,
                                               (0.0,) * 3, (0.0,) * 3, (now, now, 1.0), True))
    (ts,) = [m for m in rig.send(rig.g.timesync_encode(0, 123)) if m.get_type() == "TIMESYNC"]    # answered
    assert ts.tc1 == INT64_MAX and ts.ts1 == 123
    for msgid in list(rig.link.telemetry.table.groups):                        # every stream at 1 kHz, one tick
        rig.command(MAV_CMD_SET_MESSAGE_INTERVAL, msgid, 1000)
    names = {m.get_type() for m in rig.wire_out(rig.link.tick(now))}
    assert {"TIMESYNC", "SYSTEM_TIME", "GPS_RAW_INT", "ALTITUDE", "DEBUG_VECT", "SERVO_OUTPUT_RAW"} <= names, names
    for msgid in (148, 242, 49):                                 # AUTOPILOT_VERSION, HOME_POSITION, GPS_GLOBAL_ORIGIN
        out = rig.command(MAV_CMD_REQUEST_MESSAGE, msgid)
        assert [m.result for m in out if m.get_type() == "COMMAND_ACK"] == [0]


def test_a_huge_message_interval_is_reported_clamped_to_the_int32_field():
    rig = GcsRig()
    rig.command(MAV_CMD_SET_MESSAGE_INTERVAL, 33, 1e12)          # accepted (finite, positive)
    (iv,) = [m for m in rig.command(MAV_CMD_GET_MESSAGE_INTERVAL, 33) if m.get_type() == "MESSAGE_INTERVAL"]
    assert iv.interval_us == 2 ** 31 - 1


# ---------------------------------------------------------------------------------------- mission bounds

from gcs_tools.mission_client import MissionClient  # noqa: E402
from quav_autopilot.guidance import LineItem, Mission  # noqa: E402
from quav_autopilot.guidance import mission as guidance_mission  # noqa: E402
from quav_autopilot.guidance.geofence import Geofence, Zone  # noqa: E402
from quav_autopilot.link import mission_items as mi  # noqa: E402
from quav_autopilot.link.mission_encoding import check_plan, mission_from_items  # noqa: E402
from quav_autopilot.link.mission_items import MissionItem  # noqa: E402
from quav_autopilot.runtime.supervisor import Result  # noqa: E402

MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_MISSION_START = 400, 300
HUGE = 3.4e38                                   # float32's largest: what a GCS can put in param1


@pytest.fixture
def bounded_sampling(monkeypatch):
    """A plan check that samples the reference without bound used to hang the vehicle (ceil(3.4e38 /
    0.25) samples): here the 100 001st sample of any Mission fails the test instead."""
    calls = [0]
    real = guidance_mission.Mission.sample

    def counted(self, t):
        calls[0] += 1
        assert calls[0] <= 100_000, "unbounded sampling of a plan"
        return real(self, t)
    monkeypatch.setattr(guidance_mission.Mission, "sample", counted)
    return calls


def fenced_armed_rig() -> GcsRig:
    rig = GcsRig()
    home = rig.link.snap.home.lla[:2]
    rig.sup.build_mission = lambda items, start, yaw: mission_from_items(items, start, yaw, home)
    rig.sup.set_fence(Geofence((Zone(True, center=(0.0, 0.0), radius=50.0),)))
    s = VehicleState(0.0, (0.0, 0.0, -2.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    rig.sup.observe(s)
    rig.vehicle.publish_state(s)
    assert [m.result for m in rig.command(MAV_CMD_COMPONENT_ARM_DISARM, 1) if m.get_type() == "COMMAND_ACK"] == [0]
    return rig


def upload(rig: GcsRig, items) -> MissionClient:
    client = MissionClient(*GCS)
    out = client.start_upload(items, (1, 1), rig.now)
    while out:
        replies = []
        for m in out:
            replies += rig.send(m)
        out = [r for m in replies for r in client.handle(m, rig.now)]
    assert client.done
    return client


LINE, HOLD, WAYPOINT = 31011, mi.MAV_CMD_NAV_LOITER_TIME, mi.MAV_CMD_NAV_WAYPOINT
ENDLESS = [
    MissionItem(0, mi.MAV_FRAME_LOCAL_NED, LINE, param1=HUGE, x=10000, y=0, z=-2.0),         # a line of 3.4e38 s
    MissionItem(0, mi.MAV_FRAME_LOCAL_NED, LINE, param1=2.0, param2=HUGE, x=10000, y=0, z=-2.0),   # its hold
    MissionItem(0, mi.MAV_FRAME_MISSION, HOLD, param1=HUGE),                                # a hold
    MissionItem(0, mi.MAV_FRAME_LOCAL_NED, WAYPOINT, param1=HUGE, x=10000, y=0, z=-2.0),     # a waypoint's hold
    MissionItem(0, mi.MAV_FRAME_LOCAL_NED, WAYPOINT, x=10000, y=0, z=-HUGE),                  # 3.4e38 m away
]


@pytest.mark.parametrize("item", ENDLESS, ids=["line", "line-hold", "hold", "waypoint-hold", "waypoint-far"])
def test_a_mission_item_of_absurd_duration_is_refused_at_upload_and_cannot_hang_the_start(item, bounded_sampling):
    rig = fenced_armed_rig()
    client = upload(rig, [item])
    assert not client.ok, "accepted"
    assert rig.link.mission.plan() == ()
    out = rig.command(MAV_CMD_MISSION_START, 0, 0)              # nothing to fly: refused, at once
    assert [m.result for m in out if m.get_type() == "COMMAND_ACK"] == [2]


def test_the_fence_path_check_is_bounded_whatever_the_plan_duration(bounded_sampling):
    """The supervisor's own check, with a plan that bypassed upload validation (a builder of its own)."""
    sup = Supervisor(SupervisorConfig(), lambda items, start, yaw: Mission(tuple(start), [LineItem(HUGE, to=(1.0, 0.0, -2.0))], yaw))
    sup.set_fence(Geofence((Zone(True, center=(0.0, 0.0), radius=50.0),)))
    s = VehicleState(0.0, (0.0, 0.0, -2.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    sup.observe(s)
    assert sup.arm(0.0, s)[0] == Result.ACCEPTED
    sup.set_plan([MissionItem(0, mi.MAV_FRAME_MISSION, HOLD, param1=1.0)])
    sup.start_mission(0.0, s, 0)                                # refused or flown: either way, it returns
    assert bounded_sampling[0] <= 2 * 4001 + 10


def test_plans_longer_than_the_item_cap_are_refused():
    from quav_autopilot.link.mission_encoding import MAX_MISSION_ITEMS
    hold = lambda seq: MissionItem(seq, mi.MAV_FRAME_MISSION, HOLD, param1=1.0)  # noqa: E731
    assert check_plan([hold(i) for i in range(MAX_MISSION_ITEMS)]) is None
    result, why = check_plan([hold(i) for i in range(MAX_MISSION_ITEMS + 1)])
    assert result == mi.MAV_MISSION_NO_SPACE and str(MAX_MISSION_ITEMS) in why


def test_a_waypoint_whose_motion_would_outlast_the_duration_cap_is_refused_when_built():
    from quav_autopilot.link.mission_items import MissionItemError
    far = MissionItem(0, mi.MAV_FRAME_LOCAL_NED, WAYPOINT, x=0, y=0, z=-99_999.0)    # 1e5 m up at 1 m/s
    with pytest.raises(MissionItemError, match="too far"):
        mission_from_items([far], (0.0, 0.0, -2.0), 0.0)
    assert check_plan([far]) is None          # upload checks it with a dummy home: left to the start


# ---------------------------------------------------------------------------------------- the run loops

from quav_autopilot.runner import Stop, run_lockstep  # noqa: E402


class ScriptedHil:
    """The HIL link of run_lockstep: the held plant's samples, `n` of them, then a stop (bounded)."""

    def __init__(self, rig: HilRig, stop: Stop, n: int):
        self.rig, self.stop, self.n = rig, stop, n
        self.replies = 0
        self.pending = None

    def recv(self, timeout_s):
        if self.pending is None:
            if self.n == 0:
                self.stop.requested = True
                return None
            self.n -= 1
            self.pending = self.rig.sample()
        return self.pending

    def send(self, data):
        if self.pending is not None and self.rig.ap.sensor_samples and data[7] == 93:     # an actuator reply
            self.replies += 1
            self.pending = None
            self.rig.plant.step((0.0, 0.0, 0.0, 0.0))


class ScriptedEndpoint:
    def __init__(self, inbox):
        self.inbox, self.sent = list(inbox), []

    def receive(self, now):
        from quav_autopilot.gcs_endpoint import Datagram
        out, self.inbox = self.inbox, []
        return [Datagram(("127.0.0.1", 1), out, None)] if out else []

    def send(self, data, reply_to=None):
        self.sent.append(data)


class Events:
    def __init__(self):
        self.records = []

    def event(self, topic, t, rec):
        self.records.append((topic, t, rec))


def test_the_lockstep_loop_survives_an_exception_in_on_hil_handle_tick_and_encode():
    rig = HilRig("odometry")
    ap = rig.ap
    ap.attach_gcs(GcsLink(ap.vehicle, sysid=ap.cfg.sysid, compid=ap.cfg.compid, params=ap.param_service))
    ap.log = Events()
    stop = Stop()
    hil = ScriptedHil(rig, stop, 200)
    g = mavlink.MAVLink(None, *GCS)
    hb = mavlink.MAVLink(None).parse_buffer(g.heartbeat_encode(6, 8, 0, 0, 0, 3).pack(g))
    ep = ScriptedEndpoint(hb * 3)
    real_on_hil, real_handle, real_encode, real_tick = ap.on_hil, ap.gcs.handle, ap.gcs.encode, ap.gcs.tick
    calls = {"on_hil": 0, "handle": 0, "encode": 0, "tick": 0}

    def on_hil(data, now_us=None):
        calls["on_hil"] += 1
        reply = real_on_hil(data, now_us)
        if calls["on_hil"] == 50:                      # after the clock took the sample
            raise RuntimeError("on_hil")
        return reply

    def flaky(name, real, n):
        def f(*a, **kw):
            calls[name] += 1
            if calls[name] == n:
                raise RuntimeError(name)
            return real(*a, **kw)
        return f
    ap.on_hil = on_hil
    ap.gcs.handle = flaky("handle", real_handle, 2)
    ap.gcs.encode = flaky("encode", real_encode, 3)
    ap.gcs.tick = flaky("tick", real_tick, 4)
    assert run_lockstep(ap, hil, ep, stop, silence_s=1e9, log=lambda m: None) == 0
    assert hil.replies == 200                        # every sample answered, the one that raised too
    assert ap.loop_errors == {"on_hil": 1, "gcs_handle": 1, "gcs_encode": 1, "gcs_tick": 1}
    kinds = [r["where"] for _, _, r in ap.log.records if r.get("kind") == "loop_error"]
    assert sorted(kinds) == ["gcs_encode", "gcs_handle", "gcs_tick", "on_hil"]
    assert ap.stats_dict()["loop_errors"]["on_hil"] == 1 and len(ep.sent) > 10


class ScriptedPlantLink:
    """The plant's link (the quav_wire/transport.py interface) with an autopilot that answers every sample."""

    stream, describe, last_source, peer = False, "scripted", ("127.0.0.1", 1), None

    def __init__(self, runner):
        from quav_wire.transport import LinkStats
        self.runner, self.stats = runner, LinkStats()
        self.enc = Encoder(1, 1)
        self.owed = None

    def send(self, data):
        self.owed = self.runner.hil.time_us
        return True

    def recv(self, timeout_s):
        if self.owed is None:
            return self.enc.heartbeat(2, 12, 0, 0, 3)
        # the reply to the latest sample, again until the plant moves on (a reply it dropped is not lost)
        return self.enc.hil_actuator_controls(self.owed, (0.0,) * 16, 0, 1)

    def close(self):
        pass


def test_the_plant_loop_survives_an_exception_in_feed():
    from quav_sitl_plant.runner import RunConfig, Runner
    from quav_sitl_plant.scenario import load_scenario
    from quav_sitl_plant.sensors import load_sensor_config
    from quav_wire.transport import free_port

    cfg = RunConfig(scenario=load_scenario("S1"), vehicle=load_vehicle(), sensors=load_sensor_config(),
                    port=free_port("udp"), speed=0.0, duration_s=0.1, timeout_s=30.0, out=None)
    runner = Runner(cfg)
    runner.link.close()
    runner.link = ScriptedPlantLink(runner)
    real, calls = runner.hil.feed, [0]

    def feed(*a):
        calls[0] += 1
        if calls[0] in (10, 11, 50):
            raise RuntimeError("feed")
        return real(*a)
    runner.hil.feed = feed
    events = []
    runner._event = lambda kind, t=None, **d: events.append(kind)
    assert runner.run().label == "completed"                 # the 0.1 s flown: 100 steps
    assert runner.feed_errors == 3 and events.count("feed_error") == 3
    assert runner.stats()["feed_errors"] == 3 and runner.plant.step_count == 100


def test_a_stranger_on_the_hil_port_gets_no_sample_and_commands_no_rotor():
    """Trust (the plant pairs with one autopilot), over real loopback UDP: mid-flight a second process
    sends a valid HEARTBEAT and a flags = 0 armed full-thrust HIL_ACTUATOR_CONTROLS with the autopilot's
    sysid. On the old code its heartbeat took the sensor stream and its command answered the sample (the
    run then timed out); now both are dropped and counted, and the flight completes untouched."""
    import socket
    import threading

    from quav_sitl_plant.runner import RunConfig, Runner
    from quav_sitl_plant.scenario import load_scenario
    from quav_sitl_plant.sensors import load_sensor_config
    from quav_wire.transport import free_port

    port = free_port("udp")
    cfg = RunConfig(scenario=load_scenario("S1"), vehicle=load_vehicle(), sensors=load_sensor_config(),
                    port=port, speed=0.0, duration_s=0.2, timeout_s=2.0, out=None)
    runner = Runner(cfg)
    ap, stranger = (socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2))
    for s in (ap, stranger):
        s.bind(("127.0.0.1", 0))
        s.settimeout(3.0)                          # an I/O guard only: the exchange is lockstep
    plant_addr, enc, parser = ("127.0.0.1", port), Encoder(1, 1), FrameParser()
    hijack = enc.heartbeat(2, 12, 0, 0, 3) + enc.hil_actuator_controls(0, (1.0,) * 16, 128 | 4, 0)

    def autopilot():
        ap.sendto(enc.heartbeat(2, 12, 0, 0, 3), plant_addr)
        n = 0
        try:
            while True:
                data, _ = ap.recvfrom(65536)
                t = next(f.msg.time_usec for f in parser.feed(data) if f.msgid == MSG_ID_HIL_SENSOR)
                n += 1
                if n == 50:
                    stranger.sendto(hijack, plant_addr)   # lands while the plant awaits reply 50
                ap.sendto(enc.hil_actuator_controls(t, (0.0,) * 16, 0, 1), plant_addr)
        except (OSError, StopIteration):
            return
    th = threading.Thread(target=autopilot, daemon=True)
    th.start()
    try:
        status = runner.run()
    finally:
        runner.link.close()
        ap.close()
        th.join(5.0)
    stranger.setblocking(False)
    got = 0
    try:
        while stranger.recv(65536):
            got += 1
    except BlockingIOError:
        pass
    stranger.close()
    assert status.label == "completed" and runner.plant.step_count == 200
    assert got == 0                                                       # not one sample to the stranger
    d = runner.stats()["dropped"]
    assert d["foreign_source"] == 1 and runner.hil.counters.applied == runner.hil.counters.replies
    assert not runner.hil.armed and max(runner.plant.rotor_command) == 0.0


# ---------------------------------------------------------------------------------------- telemetry routing

from gcs_net import GcsNet as _GcsNet  # noqa: E402


class GcsNet(_GcsNet):
    """The GCS side on loopback (tests/unit/gcs_net.py) told by pymavlink GCSs that do not sign."""

    def tell(self, name, msg, sysid=255):
        g = mavlink.MAVLink(None, sysid, 190)
        data = msg.pack(g)
        self.raw(name, data)
        return len(data)

    def types(self, name):
        p = mavlink.MAVLink(None)
        return [m.get_type() for d in self.got[name] for m in p.parse_buffer(d) or []]

    def bytes(self, name):
        return sum(len(d) for d in self.got[name])


def test_a_stranger_gets_the_answer_it_asked_for_and_nothing_more():
    """Trust (telemetry only where it should go): a sender that never sent a HEARTBEAT gets the direct
    answers to its requests, at most 4 bytes per byte it sent, and no stream. Fails on the old code, where
    one datagram bought its source the whole telemetry stream for good (~16.8 kB in 3 s)."""
    net = GcsNet(remotes=1)
    g = mavlink.MAVLink(None, 255, 190)
    try:
        net.sock("stranger")
        net.run(0.1)
        sent = net.tell("stranger", g.command_long_encode(1, 1, MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0))
        sent += net.tell("stranger", g.ping_encode(1, 7, 0, 0))
        sent += net.tell("stranger", g.param_request_list_encode(1, 1))
        net.run(3.0)
        ratio = net.bytes("stranger") / sent
        print(f"\nstranger: sent {sent} B, got {net.bytes('stranger')} B back in 3 s of vehicle time "
              f"(x{ratio:.2f}); the configured remote got {net.bytes(f'remote{net.remote_ports[0]}')} B")
        kinds = net.types("stranger")
        assert "COMMAND_ACK" in kinds and "AUTOPILOT_VERSION" in kinds and "PING" in kinds   # its answers
        assert not {"ATTITUDE", "HEARTBEAT", "LOCAL_POSITION_NED"} & set(kinds)          # no stream
        assert ratio <= 4.0 and net.ep.stranger_datagrams == 3
        assert net.ep.stranger_bytes_in == sent and net.ep.stranger_bytes_out == net.bytes("stranger")
        assert net.types(f"remote{net.remote_ports[0]}").count("ATTITUDE") >= 150             # 50 Hz to the remote
    finally:
        net.close()


def test_heartbeat_peers_get_telemetry_until_silent_for_5_s_and_at_most_8_at_once():
    net = GcsNet()
    g = mavlink.MAVLink(None, 255, 190)
    hb = g.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 4)
    try:
        for i in range(9):
            net.sock(f"gcs{i}")
            net.tell(f"gcs{i}", hb)
            net.run(0.004)
        net.run(1.0)
        assert net.ep.peers_refused == 1 and len(net.ep.peers) == 8
        for i in range(8):
            assert net.types(f"gcs{i}").count("ATTITUDE") >= 45, i
        assert net.types("gcs8") == []                                  # the ninth: refused, nothing sent
        t_last = net.now
        for _ in range(6):                                             # gcs0 keeps its 1 Hz heartbeat
            net.tell("gcs0", hb)
            net.run(1.0)
        for name in net.got:
            net.got[name] = []
        net.run(1.0)
        assert net.now - t_last > 6.0 and net.ep.peers_expired == 7
        assert net.types("gcs0").count("ATTITUDE") >= 45                 # still a peer
        assert all(net.types(f"gcs{i}") == [] for i in range(1, 9))     # silent > 5 s: expired
        net.tell("gcs8", hb)                                            # room again: admitted
        net.run(0.5)
        assert net.types("gcs8").count("ATTITUDE") >= 20
        own = mavlink.MAVLink(None, 1, 1).heartbeat_encode(2, 12, 0, 0, 4)   # our own sysid: an echo
        net.sock("echo")
        net.tell("echo", own, sysid=1)
        net.run(0.5)
        assert net.types("echo") == []
    finally:
        net.close()


def test_a_message_interval_beyond_the_budget_is_clamped_and_said():
    rig = GcsRig()
    out = rig.command(MAV_CMD_SET_MESSAGE_INTERVAL, 105, 1)            # HIGHRES_IMU at 1 MHz
    assert [m.result for m in out if m.get_type() == "COMMAND_ACK"] == [0]
    assert any("clamped to 4000 us" in m.text for m in out if m.get_type() == "STATUSTEXT")
    (iv,) = [m for m in rig.command(MAV_CMD_GET_MESSAGE_INTERVAL, 105) if m.get_type() == "MESSAGE_INTERVAL"]
    assert iv.interval_us == 4000
    rig.command(MAV_CMD_SET_MESSAGE_INTERVAL, 36, -1)                # SERVO_OUTPUT_RAW off
    for msgid in (30, 32, 31, 33, 24, 241, 74, 147):                  # the others fill the budget
        rig.command(MAV_CMD_SET_MESSAGE_INTERVAL, msgid, 4000)
    out = rig.command(MAV_CMD_SET_MESSAGE_INTERVAL, 36, 4000)          # then one more stream
    assert [m.result for m in out if m.get_type() == "COMMAND_ACK"] == [2]   # DENIED, and why
    assert any("output budget" in m.text for m in out if m.get_type() == "STATUSTEXT")
    assert rig.link.telemetry.table.load_bytes_s() <= 32000
