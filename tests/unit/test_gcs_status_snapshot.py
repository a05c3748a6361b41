"""quav-gcs status's snapshot waits for the whole DEBUG_VECT group a flying vehicle sends, not its first."""
from types import SimpleNamespace

from gcs_tools import commands
from quav_autopilot.link.streams import DEBUG_VECTS


def test_the_group_is_the_one_the_vehicle_sends():
    assert commands.DEBUG_GROUP == DEBUG_VECTS


class Trickle:
    """A flying vehicle's link as the snapshot sees it: everything but the DEBUG_VECT group is in; the group
    arrives one vector per pump, 1 ms of vehicle time apart (a datagram each, as the endpoint sends them)."""

    def __init__(self):
        self.target = (1, 1)
        self.vehicle_time = 10.0
        self.heartbeat = SimpleNamespace(custom_mode=0, base_mode=128 | 1, system_status=4)
        self.latest = {k: None for k in commands.STATUS_MESSAGES}
        self.latest["HEARTBEAT"] = self.heartbeat
        self.latest.pop("MISSION_CURRENT")
        self.latest.pop("LOCAL_POSITION_NED")
        self.latest["EXTENDED_SYS_STATE"] = SimpleNamespace(landed_state=2)
        self.debug = {}
        self.texts = []
        self._listeners = []
        self._pending = [("POS_ERR", (1e-3, 0.0, 0.0)), ("F_HAT", (0.0, 0.0, 0.5)),
                         ("TAU_HAT", (0.0, 0.0, 0.0)), ("PROGRESS", (3.0, 20.0, 0.15))]

    def pump(self, wall_timeout=0.05):
        self.vehicle_time += 1e-3
        if self._pending:
            name, value = self._pending.pop(0)
            self.debug[name] = value
        for k in ("MISSION_CURRENT", "LOCAL_POSITION_NED"):
            if k not in self.latest:
                self.latest[k] = SimpleNamespace(seq=0, total=2, mission_state=3, mission_mode=1, x=0.0, y=0.0,
                                                 z=-2.0, vx=0.0, vy=0.0, vz=0.0)
                for fn in self._listeners:
                    fn(SimpleNamespace(get_type=lambda k=k: k))
                break
        return []

    def wait(self, predicate, timeout_s):
        end = self.vehicle_time + timeout_s
        self.pump(0.0)
        while not predicate():
            if self.vehicle_time > end:
                return False
            self.pump()
        return True


def test_a_snapshot_of_a_flying_vehicle_has_its_plan_progress():
    """The e2e quav-gcs flight read plan_progress None (CI, a loaded host): the snapshot returned when
    POS_ERR was in, PROGRESS still on its way. It waits for the group now."""
    d = commands.snapshot(Trickle(), 2.0)
    assert d["tracking"]["position_error_m"] == [1e-3, 0.0, 0.0]
    assert d["plan_progress"] == {"elapsed_s": 3.0, "duration_s": 20.0, "fraction": 0.15}
