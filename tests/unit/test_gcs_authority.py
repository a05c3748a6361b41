"""Who may command (the Trust issue): the allowed-GCS list MAV_GCS_ALLOW1..4 on the GcsLink, without
sockets. An Autopilot over a held plant (the paper start, at 2 m) and two pymavlink ground stations, the
allowed one (sysid 255) and a stranger (sysid 7), every message packed and parsed as on the wire.

Each refusal below is a hijack on the commit before this test: any system id could force-arm,
force-disarm in flight, retune gains, set GF_ACTION, clear the mission and fence, change the mode.
"""
import dataclasses
import os

os.environ.setdefault("MAVLINK20", "1")

import pytest
from pymavlink.dialects.v20 import common as mavlink

from quav_autopilot.app import Autopilot
from quav_autopilot.config import autopilot_config
from quav_autopilot.control.config import controller_config
from quav_autopilot.link.gcs import GcsLink
from quav_autopilot.params.wire import int_bits
from quav_sitl_plant.dynamics import Plant
from quav_sitl_plant.hil import HilLink
from quav_sitl_plant.vehicle import load_vehicle

ACCEPTED, DENIED = 0, 2
FORCE = 21196
INT32, REAL32 = 6, 9
GCS, STRANGER = (255, 190), (7, 190)


class Rig:
    def __init__(self):
        cfg = dataclasses.replace(autopilot_config(), state_source="odometry")
        ctrl = controller_config()
        self.ap = Autopilot(cfg, ctrl)
        self.plant = Plant(load_vehicle(), ctrl.dt, position=(0.0, 0.0, -2.0), held=True)
        self.hil = HilLink(self.plant, sysid=cfg.sysid)
        self.link = GcsLink(self.ap.vehicle, sysid=cfg.sysid, compid=cfg.compid, params=self.ap.param_service)
        self.ap.attach_gcs(self.link)
        self.gcs = {GCS: mavlink.MAVLink(None, *GCS), STRANGER: mavlink.MAVLink(None, *STRANGER)}
        self.vparse, self.gparse = mavlink.MAVLink(None), mavlink.MAVLink(None)
        self.step(300)

    @property
    def now(self):
        return self.ap.clock.now

    def step(self, n=1):
        for _ in range(n):
            self.ap.on_hil(self.hil.sample())
            self.ap.after_step(self.now)
            self.plant.step((0.0, 0.0, 0.0, 0.0))

    def send(self, who, build):
        g = self.gcs[who]
        buf = build(g).pack(g)
        g.seq = (g.seq + 1) % 256
        out = []
        for m in self.vparse.parse_buffer(buf) or []:
            out += self.link.handle(m, self.now)
        assert self.link.handler_errors == 0, self.link.last_error
        return [m for o in out for m in self.gparse.parse_buffer(self.link.encode(o)) or []]

    def command(self, who, cmd, *p):
        p = list(p) + [0.0] * (7 - len(p))
        out = self.send(who, lambda g: g.command_long_encode(1, 1, cmd, 0, *p))
        (ack,) = [m for m in out if m.get_type() == "COMMAND_ACK"]
        return ack.result, out

    def set_param(self, who, name, value, ptype=INT32):
        import struct
        raw = int_bits(int(value)) if ptype == INT32 else struct.pack("<f", value)
        f = struct.unpack("<f", raw)[0]
        out = self.send(who, lambda g: g.param_set_encode(1, 1, name.encode(), f, ptype))
        (pv,) = [m for m in out if m.get_type() == "PARAM_VALUE"]
        return self.ap.params.values[name], out

    def texts(self, out):
        return [m.text for m in out if m.get_type() == "STATUSTEXT"]


@pytest.fixture
def rig():
    return Rig()


def test_by_default_any_system_may_command_as_before(rig):
    assert rig.link.authority.allowed == frozenset()
    assert rig.command(STRANGER, 400, 1)[0] == ACCEPTED and rig.ap.supervisor.armed
    assert rig.link.link_stats["refused_not_allowed"] == {}


def test_with_the_list_set_a_stranger_cannot_arm_disarm_retune_clear_or_switch(rig):
    assert rig.set_param(GCS, "MAV_GCS_ALLOW1", 255)[0] == 255
    assert rig.link.authority.allowed == {255}
    gains = rig.ap.params.values["ISMC_POS_K1_X"]
    # force-arm past the pre-arm checks: DENIED, said once
    result, out = rig.command(STRANGER, 400, 1, FORCE)
    assert result == DENIED and not rig.ap.supervisor.armed
    assert "system 7 is not an allowed GCS" in "".join(rig.texts(out))
    assert rig.command(STRANGER, 400, 1)[0] == DENIED
    # the allowed GCS arms (held in the air: a hold); the stranger's force-disarm in flight is refused
    assert rig.command(GCS, 400, 1)[0] == ACCEPTED and rig.ap.supervisor.armed
    rig.step(10)
    result, out = rig.command(STRANGER, 400, 0, FORCE)
    assert result == DENIED and rig.ap.supervisor.armed and rig.texts(out) == []     # said once only
    # retune, fence action, mode, mission and fence writes
    value, out = rig.set_param(STRANGER, "ISMC_POS_K1_X", gains * 10, REAL32)
    assert value == gains and rig.ap.params.values["ISMC_POS_K1_X"] == gains
    assert rig.set_param(STRANGER, "GF_ACTION", 4)[0] == 2
    assert rig.set_param(STRANGER, "MAV_GCS_ALLOW1", 7)[0] == 255
    mode_before = rig.ap.supervisor.mode
    out = rig.send(STRANGER, lambda g: g.set_mode_encode(1, 1 | 128, 4 | (6 << 16)))   # AUTO.LAND
    assert [m.result for m in out if m.get_type() == "COMMAND_ACK"] == [DENIED]
    assert rig.ap.supervisor.mode == mode_before
    for mtype in (0, 1):                                                   # mission, fence
        out = rig.send(STRANGER, lambda g: g.mission_clear_all_encode(1, 1, mtype))
        assert [(m.type, m.mission_type) for m in out if m.get_type() == "MISSION_ACK"] == [(14, mtype)]
        out = rig.send(STRANGER, lambda g: g.mission_count_encode(1, 1, 3, mtype))
        assert [m.type for m in out if m.get_type() == "MISSION_ACK"] == [14]
    assert rig.send(STRANGER, lambda g: g.mission_set_current_encode(1, 1, 0)) == []
    refused = rig.link.link_stats["refused_not_allowed"]
    assert refused == {"COMMAND_LONG": 3, "PARAM_SET": 3, "SET_MODE": 1, "MISSION_CLEAR_ALL": 2,
                       "MISSION_COUNT": 2, "MISSION_SET_CURRENT": 1}
    assert rig.link.commands_by_result["DENIED"] >= 4
    # reading stays open: parameters, the mission, and the query commands
    out = rig.send(STRANGER, lambda g: g.param_request_read_encode(1, 1, b"GF_ACTION", -1))
    assert [m.param_id for m in out if m.get_type() == "PARAM_VALUE"] == ["GF_ACTION"]
    out = rig.send(STRANGER, lambda g: g.mission_request_list_encode(1, 1, 0))
    assert [m.get_type() for m in out] == ["MISSION_COUNT"]
    result, out = rig.command(STRANGER, 512, 148)                          # REQUEST_MESSAGE AUTOPILOT_VERSION
    assert result == ACCEPTED and "AUTOPILOT_VERSION" in [m.get_type() for m in out]
    # the allowed GCS still commands everything, PX4's rules for destructive orders included
    assert rig.command(GCS, 400, 0)[0] == DENIED and rig.ap.supervisor.armed      # in the air, no force
    assert rig.command(GCS, 400, 0, FORCE)[0] == ACCEPTED and not rig.ap.supervisor.armed


def test_disarmed_only_parameters_are_refused_while_armed_even_to_the_allowed_gcs(rig):
    rig.set_param(GCS, "MAV_GCS_ALLOW1", 255)
    before = rig.ap.params.values["CTRL_RATE_HZ"]
    assert rig.command(GCS, 400, 1)[0] == ACCEPTED
    value, out = rig.set_param(GCS, "CTRL_RATE_HZ", 500, REAL32)
    assert value == before and "only be changed while disarmed" in "".join(rig.texts(out))   # 2 chunks


def test_the_allowed_gcs_cannot_shut_itself_out(rig):
    assert rig.set_param(GCS, "MAV_GCS_ALLOW1", 7)[0] == 0                # it would leave 255 out
    assert rig.set_param(GCS, "MAV_GCS_ALLOW2", 255)[0] == 255
    assert rig.set_param(GCS, "MAV_GCS_ALLOW1", 7)[0] == 7                # 255 stays in
    assert rig.link.authority.allowed == {7, 255}
    assert rig.command(STRANGER, 400, 1)[0] == ACCEPTED                    # 7 is allowed now
    value, out = rig.set_param(GCS, "MAV_GCS_ALLOW2", 0)                   # 7 alone: 255 out
    assert value == 255 and "shut the sender" in "".join(rig.texts(out))
    value, out = rig.set_param(GCS, "MAV_GCS_ALLOW2", 0.0, REAL32)         # a C-casting GCS: the same
    assert value == 255


def test_with_the_list_set_only_an_allowed_gcs_heartbeat_keeps_the_link_loss_failsafe_off(rig):
    heard = []
    rig.ap.vehicle.gcs_heartbeat = lambda now: heard.append(now)
    hb = lambda g: g.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 4)   # noqa: E731
    rig.send(STRANGER, hb)
    assert len(heard) == 1                                                # no list: any GCS, as before
    rig.set_param(GCS, "MAV_GCS_ALLOW1", 255)
    rig.send(STRANGER, hb)
    assert len(heard) == 1                                                # a stranger cannot hold it off
    rig.send(GCS, hb)
    assert len(heard) == 2
