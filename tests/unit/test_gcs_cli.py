"""quav-gcs: the offline parts (export formats, file and usage errors, exit codes), and the online
commands against an in-process vehicle: the real GcsLink + Supervisor on loopback UDP, its clock
running ~10x faster than the wall clock (no plant, a state estimate held at the paper's start)."""
from __future__ import annotations

import json
import os
import socket
import threading
import time

os.environ.setdefault("MAVLINK20", "1")

import pytest
from pymavlink.dialects.v20 import common as mavlink

from gcs_tools import cli
from gcs_tools import mission_files as mf
from quav_autopilot.estimation.state import VehicleState
from quav_autopilot.link.gcs import GcsLink
from quav_autopilot.vehicle import Vehicle
from quav_autopilot.link.mission_encoding import mission_from_items
from quav_autopilot.link import mission_items as mi
from quav_autopilot.link.mission_protocol import MissionServer
from quav_autopilot.runtime.calibration import CalibrationService
from quav_autopilot.runtime.failure_injection import FailureInjection
from quav_autopilot.runtime.supervisor import Supervisor, SupervisorConfig
from quav_sitl_plant.faults import FaultSchedule
from quav_sitl_plant.faults.mavlink_commands import FaultCommands
from quav_wire import hil_commands as hc
from quav_wire.geodesy import global_from_ned
from quav_wire.transport import free_port


def run(capsys, *argv) -> tuple[int, str, str]:
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


# ---- mission export (offline) ---------------------------------------------------------------------

def test_export_paper_as_wpl_to_stdout_is_what_mission_files_writes(capsys):
    code, out, err = run(capsys, "mission", "export", "paper", "--format", "wpl")
    assert code == 0 and err == ""
    assert out == mf.export_mission("paper", "wpl")
    lines = out.splitlines()
    assert lines[0] == "QGC WPL 110" and len(lines) == 4
    for i, line in enumerate(lines[1:]):
        cols = line.split("\t")
        assert len(cols) == 12 and cols[0] == str(i)          # 12 tab-separated columns, seq 0 first
    assert mf.wpl_to_items(out) == mf.paper_items()


def test_export_format_defaults_to_wpl_and_follows_the_output_extension(tmp_path, capsys):
    code, out, _ = run(capsys, "mission", "export", "paper")
    assert code == 0 and out.startswith("QGC WPL 110\n")
    js = tmp_path / "paper.json"
    code, out, _ = run(capsys, "mission", "export", "paper", "-o", str(js))
    assert code == 0 and "3 items" in out and str(js) in out
    data = json.loads(js.read_text())
    assert [d["command"] for d in data] == ["helix", "line", "helix"]
    # an explicit --format wins over the extension
    txt = tmp_path / "paper.waypoints"
    assert run(capsys, "mission", "export", "paper", "--format", "json", "-o", str(txt))[0] == 0
    assert json.loads(txt.read_text()) == data


def test_export_ground_mission_as_json(capsys):
    code, out, _ = run(capsys, "mission", "export", "ground", "--format", "json")
    assert code == 0
    names = [d["command"] for d in json.loads(out)]
    assert names == ["takeoff", "helix", "line", "helix", "land"]


def test_export_round_trips_a_file_between_formats(tmp_path, capsys):
    wpl, js, back = tmp_path / "m.txt", tmp_path / "m.json", tmp_path / "back.txt"
    assert run(capsys, "mission", "export", "ground", "-o", str(wpl))[0] == 0
    assert run(capsys, "mission", "export", str(wpl), "-o", str(js))[0] == 0
    assert run(capsys, "mission", "export", str(js), "-o", str(back))[0] == 0
    assert back.read_text() == wpl.read_text()
    assert mf.read_mission_file(js) == mf.ground_items()


# ---- file and usage errors: exit 2, naming the file and field ------------------------------------

def test_missing_file_is_exit_2_naming_it(tmp_path, capsys):
    missing = tmp_path / "nope.txt"
    code, out, err = run(capsys, "mission", "export", str(missing))
    assert code == 2 and out == ""
    assert str(missing) in err and "cannot read" in err


def test_bad_wpl_is_exit_2_naming_file_line_and_field(tmp_path, capsys):
    bad = tmp_path / "bad.waypoints"
    text = mf.export_mission("paper", "wpl").splitlines()
    cols = text[2].split("\t")
    cols[4] = "fast"                                        # param1 of item 1 (line 3)
    text[2] = "\t".join(cols)
    bad.write_text("\n".join(text) + "\n")
    code, _, err = run(capsys, "mission", "export", str(bad))
    assert code == 2
    assert str(bad) in err and "line 3" in err and "param1" in err and "'fast'" in err


def test_bad_header_and_wrong_column_count(tmp_path, capsys):
    f = tmp_path / "m.txt"
    f.write_text("QGC WPL 100x\n")
    code, _, err = run(capsys, "mission", "export", str(f))
    assert code == 2 and "line 1" in err and "QGC WPL 110" in err
    f.write_text("QGC WPL 110\n0 0 2 31010 40 15 0 0.5 1 18849556\n")
    code, _, err = run(capsys, "mission", "export", str(f))
    assert code == 2 and "line 2" in err and "expected 12 values" in err


def test_bad_json_is_exit_2_naming_item_and_field(tmp_path, capsys):
    f = tmp_path / "m.json"
    data = json.loads(mf.export_mission("paper", "json"))
    data[1]["duration"] = -1.0
    f.write_text(json.dumps(data))
    code, _, err = run(capsys, "mission", "export", str(f))
    assert code == 2 and str(f) in err and "item[1].duration" in err
    f.write_text("[{\"command\": \"helix\",")
    code, _, err = run(capsys, "mission", "export", str(f))
    assert code == 2 and "not valid JSON" in err


def test_unwritable_output_is_exit_2(tmp_path, capsys):
    code, _, err = run(capsys, "mission", "export", "paper", "-o", str(tmp_path / "no" / "dir" / "m.txt"))
    assert code == 2 and "m.txt" in err


def test_upload_of_a_bad_file_fails_before_listening_for_the_vehicle(tmp_path, capsys):
    t0 = time.monotonic()
    code, _, err = run(capsys, "mission", "upload", str(tmp_path / "none.json"), "--connect-timeout", "30")
    assert code == 2 and "none.json" in err
    assert time.monotonic() - t0 < 5.0                    # never waited for a heartbeat


@pytest.mark.parametrize("argv, words", [
    (["mode", "stabilized"], ["unknown", "hold", "mission", "rtl"]),
    (["takeoff", "-3"], ["altitude"]),
    (["takeoff", "high"], ["altitude"]),
    (["start", "--first", "1.5"], ["whole number"]),
    (["--listen", "localhost:port", "status"], ["HOST:PORT"]),
    (["--sysid", "0", "status"], ["1..255"]),
    (["wait", "--for", "sunrise"], ["invalid choice"]),
    (["status", "--timeout", "0"], ["> 0"]),
    (["mission", "download", "--format", "xml"], ["invalid choice"]),
    (["fly"], ["invalid choice"]),
    ([], ["required"]),
])
def test_usage_errors_exit_2(capsys, argv, words):
    try:
        code = cli.main(argv)
    except SystemExit as exc:              # argparse
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2, err
    for w in words:
        assert w in err, (w, err)


def test_unknown_mode_is_refused_before_listening(capsys):
    code, _, err = run(capsys, "mode", "acro", "--connect-timeout", "30")
    assert code == 2 and "'acro'" in err


def test_no_vehicle_is_exit_3(capsys):
    port = free_port("udp")
    t0 = time.monotonic()
    code, out, err = run(capsys, "--listen", f"127.0.0.1:{port}", "--connect-timeout", "0.3", "status")
    assert code == 3 and out == ""
    assert "no heartbeat from system 1" in err and str(port) in err
    assert time.monotonic() - t0 < 3.0


def test_port_in_use_is_exit_2(capsys):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        code, _, err = run(capsys, "--listen", f"127.0.0.1:{port}", "--connect-timeout", "0.3", "arm")
    assert code == 2 and f"127.0.0.1:{port}" in err


# ---- online, against an in-process vehicle -------------------------------------------------------

class FakeVehicle:
    """GcsLink + Supervisor on loopback UDP, sending telemetry to `gcs_port`; its clock advances by
    `step` vehicle seconds per ~1 ms of wall time. The state estimate is held at `p`, at rest."""

    def __init__(self, gcs_port: int, p=(0.0, 0.0, -2.0), step: float = 0.01, sysid: int = 1, mission=None):
        self.sup = Supervisor(SupervisorConfig(), lambda items, start, yaw: mission_from_items(items, start, yaw))
        # INJECT_FAILURE goes to a plant: the real plant-side handling over a fault schedule (no physics)
        self.failure_enabled = False
        self.failure = FailureInjection(lambda: self.failure_enabled, self.sup.text, plant=(sysid, 200))
        self.faults, self.fault_commands = FaultSchedule(), FaultCommands()
        self.vehicle = Vehicle(self.sup, failure=self.failure)
        self.link = GcsLink(self.vehicle, sysid=sysid, mission=mission)
        self.cal_params: dict[str, float] = {}
        self.gyro = (0.01, -0.02, 0.005)     # what its (noise-free) gyro reads at rest
        self.vehicle.attach_calibration(CalibrationService(
            set_params=lambda values, now: self.cal_params.update(values), say=self.sup.text,
            armed=lambda: self.sup.armed, attitude=lambda: (1.0, 0.0, 0.0, 0.0),
            config={"gyro_cal_s": 2.0, "accel_cal_s": 2.0}))
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.dest = ("127.0.0.1", gcs_port)
        self.p, self.step = p, step
        self.now = 0.0
        self.peers: set = set()
        self.mav = mavlink.MAVLink(None)
        self.mav.robust_parsing = True
        self.stop_flag = threading.Event()
        self.frozen = False                   # True: the clock stops (telemetry stops with it)
        self.texts_late = False               # True: STATUSTEXTs go out one cycle after what came with them
        self._late: list = []
        self.thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop_flag.set()
        self.thread.join(5.0)
        self.sock.close()

    def _run(self) -> None:
        while not self.stop_flag.is_set():
            if not self.frozen:
                self.now += self.step
            s = VehicleState(self.now, self.p, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
            self.sup.observe(s)
            self.vehicle.publish_state(s)
            if self.sup.armed:
                self.sup.reference(self.now, s)
            if self.vehicle.calibration.active and not self.frozen:
                self.vehicle.calibration.sample(self.now, (0.0, 0.0, -9.81), self.gyro)
            if self.failure.outbox:         # the HIL link: forwarded, answered by the plant one step on
                forwarded = list(self.failure.outbox)
                self.failure.sent(self.now)
                for payload in forwarded:
                    cmd = hc.unpack_command_long(payload)
                    result, reason, _ = self.fault_commands.handle(cmd.command, cmd.params, self.faults, self.now)
                    for text in hc.pack_statustext(4, reason) if reason else []:
                        self.failure.from_plant(hc.MSG_ID_STATUSTEXT, text, self.now)
                    self.failure.from_plant(hc.MSG_ID_COMMAND_ACK, hc.pack_command_ack(
                        cmd.command, result, 1, 1, cmd.confirmation), self.now)
            out = []
            while True:
                try:
                    data, addr = self.sock.recvfrom(65535)
                except BlockingIOError:
                    break
                self.peers.add(addr)
                for m in self.mav.parse_buffer(data) or []:
                    out += self.link.handle(m, self.now)
            out += self.link.tick(self.now) if not self.frozen else []
            if self.texts_late:       # as a vehicle may order them (or the network deliver them)
                out, self._late = self._late + [m for m in out if m.get_type() != "STATUSTEXT"], \
                    [m for m in out if m.get_type() == "STATUSTEXT"]
            for m in out:
                buf = self.link.encode(m)
                for a in {self.dest, *self.peers}:
                    self.sock.sendto(buf, a)
            time.sleep(0.001)


@pytest.fixture
def vehicle():
    port = free_port("udp")
    with FakeVehicle(port) as v:
        v.cli_port = port
        yield v


def gcs(capsys, vehicle, *argv) -> tuple[int, str, str]:
    return run(capsys, "--listen", f"127.0.0.1:{vehicle.cli_port}", "--connect-timeout", "5", *argv)


def test_status_snapshot_text_and_json(capsys, vehicle):
    code, out, err = gcs(capsys, vehicle, "status")
    assert code == 0, err
    assert "AUTO.LOITER (hold)" in out and "disarmed" in out and "IN_AIR" in out
    assert "mission    none (NO_MISSION)" in out and "D -2.000 m" in out
    code, out, err = gcs(capsys, vehicle, "status", "--json", "--once")
    assert code == 0, err
    d = json.loads(out)
    assert d["sysid"] == 1 and d["mode"] == "hold" and d["mode_px4"] == "AUTO.LOITER" and d["armed"] is False
    assert d["landed_state"] == "IN_AIR" and d["position_ned_m"] == [0.0, 0.0, -2.0]
    assert d["mission"] == {"seq": 0, "total": 0, "state": "NO_MISSION", "mode": "SUSPENDED"}
    assert d["vehicle_time_s"] > 0 and d["global"]["relative_alt_m"] == pytest.approx(2.0)


def test_upload_download_clear(tmp_path, capsys, vehicle):
    code, out, err = gcs(capsys, vehicle, "mission", "upload", "paper")
    assert code == 0, err
    assert "uploaded 3 items" in out
    assert [it.command for it in vehicle.sup.plan_items] == [it.command for it in mf.paper_items()]
    # download to stdout (WPL) and to a JSON file
    code, out, err = gcs(capsys, vehicle, "mission", "download")
    assert code == 0, err
    got = mf.wpl_to_items(out)
    assert [(it.command, it.x, it.y) for it in got] == [(it.command, it.x, it.y) for it in mf.paper_items()]
    js = tmp_path / "down.json"
    code, out, err = gcs(capsys, vehicle, "mission", "download", "-o", str(js))
    assert code == 0 and "3 items" in out, err
    assert [d["command"] for d in json.loads(js.read_text())] == ["helix", "line", "helix"]
    code, out, _ = gcs(capsys, vehicle, "status", "--json")
    assert json.loads(out)["mission"]["total"] == 3
    assert gcs(capsys, vehicle, "mission", "clear")[0] == 0
    assert vehicle.sup.plan_items == []


def test_upload_from_files_of_both_formats(tmp_path, capsys, vehicle):
    for name in ("m.txt", "m.json"):
        f = tmp_path / name
        mf.export_mission("ground", mf.format_of(f), f)
        code, out, err = gcs(capsys, vehicle, "mission", "upload", str(f))
        assert code == 0, err
        assert len(vehicle.sup.plan_items) == 5


def test_refusals_are_exit_1_with_the_vehicles_reason(capsys, vehicle):
    code, _, err = gcs(capsys, vehicle, "start")
    assert code == 1 and "mission start refused: DENIED" in err and "not armed" in err
    code, _, err = gcs(capsys, vehicle, "takeoff", "3")
    assert code == 1 and "takeoff refused" in err and "not armed" in err
    code, out, err = gcs(capsys, vehicle, "arm")
    assert code == 0 and "armed" in out, err
    code, _, err = gcs(capsys, vehicle, "start")
    assert code == 1 and "no mission uploaded" in err
    code, _, err = gcs(capsys, vehicle, "disarm")
    assert code == 1 and "disarm refused: DENIED" in err and "refusing to disarm in the air" in err
    code, _, err = gcs(capsys, vehicle, "takeoff", "500")
    assert code == 1 and "out of range" in err
    code, out, err = gcs(capsys, vehicle, "disarm", "--force")
    assert code == 0 and "disarmed (forced)" in out, err
    assert not vehicle.sup.armed


def test_fly_a_short_mission_and_wait_for_it(tmp_path, capsys, vehicle):
    # a 3 s hold item: done in ~0.3 s of wall time on the fake vehicle's clock
    f = tmp_path / "short.json"
    f.write_text(json.dumps([{"command": "hold", "time": 3.0}]))
    assert gcs(capsys, vehicle, "mission", "upload", str(f))[0] == 0
    assert gcs(capsys, vehicle, "arm")[0] == 0
    code, out, err = gcs(capsys, vehicle, "start", "--first", "0")
    assert code == 0 and "mission started from item 0" in out, err
    code, out, err = gcs(capsys, vehicle, "status", "--json")
    d = json.loads(out)
    assert d["mode"] == "mission" and d["armed"] and d["mission"]["state"] == "ACTIVE", d
    code, out, err = gcs(capsys, vehicle, "wait", "--for", "complete", "--timeout", "20")
    assert code == 0 and out.startswith("complete at vehicle time"), err
    code, out, err = gcs(capsys, vehicle, "wait", "--for", "hold", "--timeout", "5")
    assert code == 0, err


def test_calibrate_shows_progress_then_the_offsets_and_refuses_when_armed(capsys, vehicle):
    code, out, err = gcs(capsys, vehicle, "calibrate", "gyro")
    assert code == 0, err
    lines = out.splitlines()
    progress = [int(x.split()[-1].rstrip("%")) for x in lines if x.startswith("gyro calibration: ")]
    assert len(progress) >= 2 and progress == sorted(progress) and progress[0] == 0, out
    assert lines[-1].startswith("gyro calibrated (vehicle: ") and "+0.0100 -0.0200 +0.0050 rad/s" in lines[-1]
    assert "[cal] progress" not in lines[-1]
    assert vehicle.cal_params == pytest.approx({"CAL_GYRO0_XOFF": 0.01, "CAL_GYRO0_YOFF": -0.02,
                                                "CAL_GYRO0_ZOFF": 0.005})
    code, out, err = gcs(capsys, vehicle, "calibrate", "cancel")
    assert code == 0 and "calibration cancelled (vehicle: calibration: none running)" in out, err
    assert gcs(capsys, vehicle, "arm")[0] == 0
    code, _, err = gcs(capsys, vehicle, "calibrate", "accel")
    assert code == 1 and "accel calibration refused: DENIED (calibration: disarm first)" in err


def test_calibrate_waits_for_the_result_text_that_comes_after_the_final_ack(capsys, vehicle):
    vehicle.texts_late = True
    code, out, err = gcs(capsys, vehicle, "calibrate", "gyro")
    assert code == 0, err
    assert out.splitlines()[-1] == ("gyro calibrated (vehicle: [cal] calibration started: 2 gyro; "
                                    "gyro offsets +0.0100 -0.0200 +0.0050 rad/s; [cal] calibration done: gyro)")


def fence_plan(tmp_path, half_m: float, inclusion: bool = True, name: str = "fence.plan"):
    """A QGC .plan whose geoFence is a square of +-half_m about the default home (where the fake vehicle is)."""
    from gcs_tools.plan_files import DEFAULT_HOME
    square = [list(global_from_ned(n, e, DEFAULT_HOME))
              for n, e in ((-half_m, -half_m), (-half_m, half_m), (half_m, half_m), (half_m, -half_m))]
    doc = {"fileType": "Plan", "version": 1, "mission": {"version": 2, "items": []},
           "geoFence": {"version": 2, "circles": [], "polygons": [{"inclusion": inclusion, "version": 1,
                                                                   "polygon": square}]}}
    f = tmp_path / name
    f.write_text(json.dumps(doc))
    return f


def test_fence_upload_download_clear_and_what_it_does_to_arming(tmp_path, capsys, vehicle):
    code, out, err = gcs(capsys, vehicle, "fence", "upload", str(fence_plan(tmp_path, 10.0)))
    assert code == 0 and "(1 polygon, 0 circles)" in out, err
    zones = vehicle.sup.fence.zones
    assert len(zones) == 1 and zones[0].inclusion and len(zones[0].vertices) == 4
    assert max(abs(c) for v in zones[0].vertices for c in v) == pytest.approx(10.0, abs=0.05)
    code, out, err = gcs(capsys, vehicle, "fence", "download", "-o", str(tmp_path / "back.plan"))
    assert code == 0 and "1 polygon" in out, err
    back = json.loads((tmp_path / "back.plan").read_text())["geoFence"]["polygons"][0]["polygon"]
    sent = json.loads(fence_plan(tmp_path, 10.0).read_text())["geoFence"]["polygons"][0]["polygon"]
    assert back == [[pytest.approx(a, abs=1e-7), pytest.approx(b, abs=1e-7)] for a, b in sent]
    # the vehicle (at home) inside an exclusion square: arming is refused, saying why
    assert gcs(capsys, vehicle, "fence", "upload", str(fence_plan(tmp_path, 3.0, inclusion=False)))[0] == 0
    time.sleep(0.2)
    code, _, err = gcs(capsys, vehicle, "arm")
    assert code == 1 and "pre-arm: geofence: inside an exclusion polygon" in err
    code, out, err = gcs(capsys, vehicle, "fence", "clear")
    assert code == 0 and "cleared the fence" in out and not vehicle.sup.fence_active
    assert gcs(capsys, vehicle, "arm")[0] == 0


def test_bad_fence_files_are_exit_2_naming_the_field(tmp_path, capsys):
    f = tmp_path / "bad.plan"
    f.write_text(json.dumps({"fileType": "Plan", "geoFence": {"polygons": [{"polygon": [[1, 2], [3, 4]]}]}}))
    code, _, err = run(capsys, "fence", "upload", str(f))
    assert code == 2 and "geoFence.polygons[0].polygon" in err and "at least 3" in err
    f.write_text(json.dumps({"fileType": "Plan", "geoFence": {"circles": [{"circle": {"center": [1, 2],
                                                                                        "radius": -5}}]}}))
    code, _, err = run(capsys, "fence", "upload", str(f))
    assert code == 2 and "geoFence.circles[0].circle.radius" in err
    f.write_text(json.dumps({"fileType": "Plan", "mission": {"items": []}}))
    code, _, err = run(capsys, "fence", "upload", str(f))
    assert code == 2 and "no geoFence" in err


def test_modes_by_any_name(capsys, vehicle):
    assert gcs(capsys, vehicle, "arm")[0] == 0
    code, out, err = gcs(capsys, vehicle, "mode", "Takeoff")
    assert code == 0 and "mode AUTO.TAKEOFF" in out, err
    code, out, err = gcs(capsys, vehicle, "mode", "LOITER")
    assert code == 0 and "mode AUTO.LOITER" in out, err
    code, _, err = gcs(capsys, vehicle, "mode", "mission")
    assert code == 1 and "no mission uploaded" in err
    code, out, err = gcs(capsys, vehicle, "mode", "auto.rtl")
    assert code == 0, err
    assert vehicle.sup.mode.name == "RTL"


def test_wait_timeout_is_exit_1_in_vehicle_time(capsys, vehicle):
    t0 = time.monotonic()
    code, _, err = gcs(capsys, vehicle, "wait", "--for", "landed", "--timeout", "2")
    assert code == 1 and "not reached within 2 s of vehicle time" in err
    assert time.monotonic() - t0 < 5.0             # 2 vehicle s at ~10x


def test_vehicle_going_silent_is_exit_3(capsys, vehicle):
    threading.Timer(0.5, lambda: setattr(vehicle, "frozen", True)).start()
    t0 = time.monotonic()
    code, _, err = run(capsys, "--listen", f"127.0.0.1:{vehicle.cli_port}", "--connect-timeout", "1",
                       "wait", "--for", "landed", "--timeout", "100000")
    assert code == 3 and "vehicle not heard" in err and "no MAVLink from system 1" in err
    assert time.monotonic() - t0 < 5.0
    code, _, err = run(capsys, "--listen", f"127.0.0.1:{vehicle.cli_port}", "--connect-timeout", "0.5", "status")
    assert code == 3 and "no heartbeat" in err


def test_rejected_upload_is_exit_1_naming_the_mission_result(capsys):
    port = free_port("udp")
    refuse = MissionServer(1, 1, validate=lambda item: mi.MAV_MISSION_UNSUPPORTED_FRAME)
    with FakeVehicle(port, mission=refuse) as v:
        v.cli_port = port
        code, _, err = gcs(capsys, v, "mission", "upload", "paper")
    assert code == 1 and "mission upload failed" in err and "UNSUPPORTED_FRAME" in err


def test_wrong_sysid_is_not_heard(capsys, vehicle):
    code, _, err = gcs(capsys, vehicle, "--sysid", "2", "--connect-timeout", "0.5", "status")
    assert code == 3 and "no heartbeat from system 2" in err


def test_upload_of_a_line_that_keeps_its_yaw(tmp_path, capsys, vehicle):
    """'yaw': null travels as NaN in param3 of MAV_CMD_USER_2; the vehicle must accept it (its first
    validator allowed NaN only in param4 of NAV_* items and answered INVALID_PARAM3)."""
    f = tmp_path / "keep_yaw.json"
    f.write_text(json.dumps([{"command": "line", "delta": [1.0, 0.0, 0.0], "duration": 3.0, "yaw": None}]))
    assert mf.read_mission_file(f)[0].param3 != mf.read_mission_file(f)[0].param3     # NaN on the wire
    code, _, err = gcs(capsys, vehicle, "mission", "upload", str(f))
    assert code == 0, err


def test_instance_selects_its_system_id(capsys):
    from gcs_tools.cli import _defaults, build_parser
    args = _defaults(build_parser().parse_args(["status", "--instance", "41"]))
    assert args.sysid == 42
    args = _defaults(build_parser().parse_args(["--instance", "0", "status", "--sysid", "1"]))
    assert args.sysid == 1
    with pytest.raises(SystemExit) as e:
        cli.main(["status", "--instance", "3", "--sysid", "2"])
    assert e.value.code == 2 and "--instance 3 is system id 4" in capsys.readouterr().err


# ---- fault: MAV_CMD_INJECT_FAILURE -----------------------------------------------------------------

def test_fault_list_is_the_plants_mapping_table_offline(capsys):
    code, out, err = run(capsys, "fault", "list")
    assert code == 0, err
    rows = [line.split()[:4] for line in out.splitlines()]
    assert ["motor", "off", "rotor_off", "on"] in rows and ["gps", "wrong", "gps_jump", "on"] in rows
    assert "battery" not in out and "(loss 0.5)" in out and "(tau_s 0.1)" in out
    code, out, _ = run(capsys, "fault", "list", "--all", "--json")
    table = {(r["unit"], r["type"]): r for r in json.loads(out)}
    assert table[("vio", "off")]["becomes"] == [{"kind": "sensor_off", "target": "odometry", "params": {}}]
    assert table[("battery", "off")]["becomes"] is None and "not simulated" in table[("battery", "off")]["why"]


@pytest.mark.parametrize("argv, words", [
    (["fault", "inject", "wing", "off"], ["unknown failure unit 'wing'", "motor", "gyro"]),
    (["fault", "inject", "motor", "melted"], ["unknown failure type 'melted'", "wrong", "slow"]),
    (["fault", "clear", "rotor"], ["unknown failure unit 'rotor'"]),
])
def test_fault_names_are_checked_before_listening(capsys, argv, words):
    t0 = time.monotonic()
    code, _, err = run(capsys, *argv, "--connect-timeout", "30")
    assert code == 2 and all(w in err for w in words), err
    assert time.monotonic() - t0 < 5.0


def test_fault_inject_and_clear_show_the_vehicles_answer(capsys, vehicle):
    code, _, err = gcs(capsys, vehicle, "fault", "inject", "motor", "off", "--instance", "2")
    assert code == 1 and "DENIED" in err and "SYS_FAILURE_EN" in err          # off by default, as PX4
    assert vehicle.faults.pending == [] and vehicle.faults.active == {}
    vehicle.failure_enabled = True
    code, out, err = gcs(capsys, vehicle, "fault", "inject", "motor", "off", "--instance", "2")
    assert code == 0 and "motor off (instance 2): ACCEPTED" in out, err
    assert [f.id for f, _ in vehicle.faults.pending] == ["mavlink.motor.2"]
    code, _, err = gcs(capsys, vehicle, "fault", "inject", "motor", "off", "--instance", "7")
    assert code == 1 and "DENIED" in err and "motors 1-4 (0: all), not 7" in err
    code, _, err = gcs(capsys, vehicle, "fault", "inject", "battery", "off")
    assert code == 1 and "UNSUPPORTED" in err and "SYSTEM_BATTERY is not simulated" in err
    assert [f.id for f, _ in vehicle.faults.pending] == ["mavlink.motor.2"]     # refusals changed nothing
    code, out, err = gcs(capsys, vehicle, "fault", "clear", "motor", "--instance", "2")
    assert code == 0 and "motor cleared (instance 2): ACCEPTED" in out, err
    assert vehicle.faults.pending == []
