"""The GCS side's boundary (link/snapshot.py, quav_autopilot/vehicle.py): one immutable snapshot in,
named orders out, supervisor events handed out once."""
import os

os.environ.setdefault("MAVLINK20", "1")

import pytest
from pymavlink.dialects.v20 import common as mavlink

from quav_autopilot.estimation.state import VehicleState
from quav_autopilot.link.gcs import GcsLink
from quav_autopilot.link.snapshot import ControlOutputs, Home, ImuOffsets, Snapshot
from quav_autopilot.runtime.supervisor import Event, Mode, Supervisor, SupervisorConfig
from quav_autopilot.vehicle import Vehicle

GCS = mavlink.MAVLink(None, 255, 190)


def test_supervisor_events_are_handed_to_each_reader_once_and_do_not_pile_up():
    sup = Supervisor(SupervisorConfig(), lambda *a: None)
    vehicle = Vehicle(sup, log_events=True)
    sup.text("one")
    assert [e.value for e in vehicle.take_events()] == ["one"]
    sup.text("two")
    assert [e.value for e in vehicle.take_log_events()] == ["one", "two"]
    assert sup.events == []                          # taken from the supervisor once
    assert [e.value for e in vehicle.take_events()] == ["two"]
    assert vehicle.take_events() == [] and vehicle.take_log_events() == []


def test_a_snapshot_is_immutable_and_reflects_what_was_published():
    sup = Supervisor(SupervisorConfig(), lambda *a: None)
    vehicle = Vehicle(sup, home_lla=(1.0, 2.0, 3.0))
    s = VehicleState(0.5, (1.0, 0.0, -2.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    vehicle.publish_state(s)
    vehicle.publish_imu_offsets(ImuOffsets((0.1, 0.0, 0.0), (0.0, 0.0, 0.2)))
    snap = vehicle.snapshot()
    assert snap.state is s and snap.home == Home((1.0, 2.0, 3.0), (0.0, 0.0, 0.0))
    assert snap.imu_offsets.gyro == (0.0, 0.0, 0.2) and not snap.control.valid
    assert snap.status.mode == Mode.HOLD and not snap.status.armed
    with pytest.raises(AttributeError):
        snap.state = None
    with pytest.raises(AttributeError):
        snap.status.armed = True
    vehicle.publish_home((4.0, 5.0, 6.0))
    assert snap.home.lla == (1.0, 2.0, 3.0) and vehicle.snapshot().home.lla == (4.0, 5.0, 6.0)


class RecordingVehicle:
    """Any object with the Orders interface: the link must need nothing else of the vehicle."""

    def __init__(self):
        sup = Supervisor(SupervisorConfig(), lambda *a: None)
        self._snap = Snapshot(VehicleState(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0),
                                           (0.0, 0.0, 0.0)),
                              ControlOutputs(), sup.status(), None, ImuOffsets(), Home(), None, False)
        self.orders: list = []
        self.events: list = []

    def snapshot(self):
        return self._snap

    def take_events(self):
        out, self.events = self.events, []
        return out

    def arm(self, now, force):
        self.orders.append(("arm", now, force))
        self.events.append(Event("text", "armed by the recorder"))
        return 0, ""

    def __getattr__(self, name):        # any other order: recorded, refused
        def order(*args):
            self.orders.append((name, *args))
            return 2, f"{name} refused"
        return order


def test_the_link_passes_commands_on_as_named_orders_and_reports_the_events_they_caused():
    vehicle = RecordingVehicle()
    link = GcsLink(vehicle)
    parse = mavlink.MAVLink(None)
    (msg,) = parse.parse_buffer(GCS.command_long_encode(1, 1, 400, 0, 1, 21196, 0, 0, 0, 0, 0).pack(GCS))
    out = link.handle(msg, 2.0)
    assert vehicle.orders == [("arm", 2.0, True)]
    assert [m.result for m in out if m.get_type() == "COMMAND_ACK"] == [0]
    assert [m.text for m in out if m.get_type() == "STATUSTEXT"] == ["armed by the recorder"]
    (msg,) = parse.parse_buffer(GCS.command_long_encode(1, 1, 21, 0, 0, 0, 0, 0, 0, 0, 0).pack(GCS))
    out = link.handle(msg, 3.0)
    assert vehicle.orders[-1] == ("land", 3.0)
    assert [m.result for m in out if m.get_type() == "COMMAND_ACK"] == [2]
    assert [m.text for m in out if m.get_type() == "STATUSTEXT"] == ["land refused"]
