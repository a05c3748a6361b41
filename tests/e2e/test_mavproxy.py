"""MAVProxy, a third-party wall-clock ground station, flies our vehicle.

The plant runs at --speed 1 (real time: MAVProxy's timeouts are wall clock) in scenario S1 (held at the
paper's start, 2 m up); the autopilot sends telemetry to MAVProxy's udpin port and to this test's own
VehicleConnection. MAVProxy, headless and driven through stdin, loads the paper mission exported by
`quav-gcs mission export paper --format wpl` (`wp load`), lists it back (`wp list`), arms
(`arm throttle`) and starts it (`long MISSION_START 0 0`). The test checks, on the vehicle's clock,
what the vehicle did: the mission it stores is the file's, it armed, entered AUTO.MISSION, and for
~20 s of vehicle time flew the first helix as the downloaded items define it.

Skipped when MAVProxy is not installed: `scripts/install-interop.sh` installs it headless (no GUI deps).
"""
from __future__ import annotations

import importlib.util
import math
import struct
import sys
import time
from pathlib import Path

import pytest

from gcs_tools import cli
from gcs_tools.mission_files import read_mission_file
from quav_autopilot.link import modes
from quav_autopilot.link.mission_encoding import mission_from_items
from quav_autopilot.runtime.supervisor import Mode

from quav_wire.transport import free_port

pytestmark = pytest.mark.e2e

FLY_S = 20.0                       # vehicle seconds of the first helix to watch
MAVPROXY_MODULES = "wp,cmdlong,mode,arm,param,misc,link,signing,output,rally,fence"


def mavproxy_argv() -> list[str]:
    script = Path(sys.executable).with_name("mavproxy.py")
    if script.exists():
        return [sys.executable, str(script)]
    return [sys.executable, "-m", "MAVProxy.mavproxy"]


def mavproxy_starts_mission(mav, wpl, pump, timeout_s: float) -> None:
    """MAVProxy loads the mission file wpl, arms and starts it, each answer awaited (timeout_s each)."""
    for command, answer in ((f"wp load {wpl}", r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED"),
                            ("arm throttle", r"COMPONENT_ARM_DISARM: ACCEPTED"),
                            ("long MISSION_START 0 0", r"MISSION_START: ACCEPTED")):
        mark = len(mav.lines)
        mav.send(command)
        mav.expect(answer, timeout_s, since=mark, idle=pump)


def f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def same_item(a, b) -> bool:
    """Equal as the wire carries them (params and z are float32; NaN equals NaN)."""
    def eq(x, y):
        x, y = f32(x), f32(y)
        return (math.isnan(x) and math.isnan(y)) or x == y
    return (a.seq, a.frame, a.command, a.autocontinue, a.x, a.y) == \
        (b.seq, b.frame, b.command, b.autocontinue, b.x, b.y) and \
        all(eq(x, y) for x, y in zip((a.param1, a.param2, a.param3, a.param4, a.z),
                                     (b.param1, b.param2, b.param3, b.param4, b.z)))


@pytest.fixture(scope="module")
def mavproxy_installed():
    if importlib.util.find_spec("MAVProxy") is None:
        pytest.skip("MAVProxy is not installed in this venv (run scripts/install-interop.sh: "
                    "pip install --no-deps mavproxy + its headless dependencies)")


def test_mavproxy_uploads_arms_and_starts_the_paper_mission(mavproxy_installed, sitl, processes, tmp_path,
                                                             capsys):
    wall0 = time.monotonic()
    # the paper mission as a QGC WPL 110 file, written by our CLI (offline)
    wpl = tmp_path / "paper.txt"
    assert cli.main(["mission", "export", "paper", "--format", "wpl", "-o", str(wpl)]) == 0
    file_items = read_mission_file(wpl)
    assert len(file_items) == 3

    mav_port, my_port = free_port("udp"), free_port("udp")
    vehicle = sitl(scenario="S1", speed=1.0, gcs_ports=[mav_port, my_port], name="sitl")
    with vehicle.connection(my_port) as v:
        assert v.wait_heartbeat(20.0), vehicle.dead() or "no heartbeat from the autopilot"
        assert v.wait(lambda: "LOCAL_POSITION_NED" in v.latest, 10.0), "no position telemetry"

        # what the vehicle says while MAVProxy works: every heartbeat's mode, every position
        modes_seen: list[tuple[float, Mode | None, bool]] = []
        track: list[tuple[float, float, float, float]] = []

        def record(m):
            kind = m.get_type()
            if kind == "HEARTBEAT":
                modes_seen.append((v.vehicle_time, modes.decode(m.custom_mode), bool(m.base_mode & 128)))
            elif kind == "LOCAL_POSITION_NED":
                track.append((m.time_boot_ms * 1e-3, m.x, m.y, m.z))
        v._listeners.append(record)

        mav = processes("mavproxy", mavproxy_argv() + [
            f"--master=udpin:127.0.0.1:{mav_port}", "--no-state", f"--default-modules={MAVPROXY_MODULES}"],
            tmp_path / "mavproxy.log", cwd=tmp_path)
        pump = lambda: v.pump(0.05)          # keep our socket drained while MAVProxy works  # noqa: E731

        mav.expect(r"Detected vehicle 1:1", 20.0, idle=pump)
        mav.expect(r"Mode LOITER", 10.0, idle=pump)          # MAVProxy names our HOLD by PX4's table

        # upload: MAVProxy sends every line of the file, line 0 included
        mark = len(mav.lines)
        mav.send(f"wp load {wpl}")
        mav.expect(r"Sent all 3 waypoints", 15.0, since=mark, idle=pump)
        mav.expect(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", 15.0, since=mark, idle=pump)
        assert not mav.find(r"(?i)error|failed|timeout", since=mark)

        # list: MAVProxy downloads it back and prints one line per item
        mark = len(mav.lines)
        mav.send("wp list")
        mav.expect(r"Requesting 3 waypoints", 10.0, since=mark, idle=pump)
        mav.expect(r"^31010 2 3\.0+ 9424778\.0+ -1\.5", 15.0, since=mark, idle=pump)
        listed = [ln for _, ln in mav.lines[mark:] if ln.startswith(("31010 ", "31011 "))]
        assert len(listed) == 3, listed

        # our own download (vehicle time) is exactly the file, as MAVProxy uploaded it
        stored = v.download_mission(timeout_s=10.0)
        assert len(stored) == len(file_items)
        for got, want in zip(stored, file_items):
            assert same_item(got, want), (got, want)
        assert stored[0].current == 1 and not any(it.current for it in stored[1:])

        # arm
        mark = len(mav.lines)
        mav.send("arm throttle")
        mav.expect(r"COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED", 10.0, since=mark, idle=pump)
        assert v.wait(lambda: v.armed, 5.0), "the vehicle did not report armed"

        # start the mission: MISSION_START (not `mode MISSION`: pymavlink 2.4.50 cannot pack it for PX4)
        mark = len(mav.lines)
        mav.send("long MISSION_START 0 0")
        mav.expect(r"COMMAND_ACK: MISSION_START: ACCEPTED", 10.0, since=mark, idle=pump)
        assert v.wait(lambda: any(m == Mode.MISSION for _, m, _ in modes_seen), 5.0), modes_seen
        mav.expect(r"Mode MISSION", 10.0, since=mark, idle=pump)
        t_mission = next(t for t, m, _ in modes_seen if m == Mode.MISSION)
        # where the mission starts from: the hold point (the estimate at the last sample before it)
        before = [s for s in track if s[0] <= t_mission]
        start = before[-1][1:] if before else track[0][1:]

        # fly ~20 s of vehicle time (wall clock: speed 1)
        assert v.wait(lambda: v.vehicle_time >= t_mission + FLY_S, FLY_S + 10.0), "vehicle clock stalled"
        mc = v.latest["MISSION_CURRENT"]
        assert (mc.seq, mc.total, mc.mission_state, mc.mission_mode) == (0, 3, 3, 1), mc   # item 0 ACTIVE
        assert v.armed and modes.decode(v.heartbeat.custom_mode) == Mode.MISSION
        assert not [t for t in v.texts if t[1] <= 4], v.texts       # no warnings or errors

        # the track follows the first helix of the downloaded items (fit the start instant to the
        # ~20 ms telemetry grid: the mode heartbeat carries no timestamp)
        ref = mission_from_items(stored, start, 0.0)
        flown = [s for s in track if t_mission - 0.1 <= s[0] <= t_mission + FLY_S]
        assert len(flown) > 40 * FLY_S, f"only {len(flown)} position samples"

        def worst(t0: float) -> float:
            return max(math.dist(s[1:], ref.sample(s[0] - t0).p) for s in flown if s[0] >= t0)
        t0 = min((t_mission - 0.06 + 0.002 * k for k in range(41)), key=worst)
        err = worst(t0)
        end = ref.sample(flown[-1][0] - t0).p
        last = flown[-1][1:]
        moved = math.dist(last, start)
        assert err < 0.01, f"track is {err:.4f} m off the helix (t0 {t0:.3f}, mode at {t_mission:.3f})"
        assert moved > 1.0 and last[0] > 0.5, f"barely moved: {start} -> {last} (reference {end})"

        mav_lines = [ln for _, ln in mav.lines]
        # no fence uploaded: MAVProxy must not be told of a breach (SYS_STATUS's fence bit is healthy)
        assert not [ln for ln in mav_lines if "fence breach" in ln], mav_lines
    codes = vehicle.stop()
    assert codes == {"autopilot": 0, "plant": 0}, codes
    stats = vehicle.autopilot_stats() or {}
    gcs = stats.get("gcs", {})
    assert gcs.get("handler_errors", 0) == 0, gcs.get("last_error")
    with capsys.disabled():
        print(f"\n[mavproxy e2e] wall {time.monotonic() - wall0:.1f} s; helix error {err * 1e3:.2f} mm over "
              f"{len(flown)} samples; moved {moved:.2f} m; vehicle GCS link: commands {gcs.get('commands')}, "
              f"unknown {gcs.get('unknown_types')}; MAVProxy said: "
              + " | ".join(sorted({ln for ln in mav_lines if ln.startswith(("AP:", "fence", "Arming"))})))


def test_mavproxy_hold_mid_mission_holds_the_vehicle(mavproxy_installed, sitl, processes, tmp_path):
    """`mode LOITER` (AUTO.LOITER = our HOLD) by name 2 s into the first helix, through
    gcs_tools.mavproxy_px4modes (MAVProxy's own `mode` cannot send PX4 modes): the vehicle must stop and
    stay near where it was (here: within 0.1 m for 2 s of vehicle time); then `mode MISSION` resumes."""
    wpl = tmp_path / "paper.txt"
    assert cli.main(["mission", "export", "paper", "-o", str(wpl)]) == 0
    mav_port, my_port = free_port("udp"), free_port("udp")
    vehicle = sitl(scenario="S1", speed=1.0, gcs_ports=[mav_port, my_port], name="sitl")
    with vehicle.connection(my_port) as v:
        assert v.wait_heartbeat(20.0), vehicle.dead() or "no heartbeat from the autopilot"
        mav = processes("mavproxy", mavproxy_argv() + [
            f"--master=udpin:127.0.0.1:{mav_port}", "--no-state", f"--default-modules={MAVPROXY_MODULES}",
            "--load-module=gcs_tools.mavproxy_px4modes"],
            tmp_path / "mavproxy.log", cwd=tmp_path)
        pump = lambda: v.pump(0.05)          # noqa: E731
        mav.expect(r"Detected vehicle 1:1", 20.0, idle=pump)
        mavproxy_starts_mission(mav, wpl, pump, 15.0)
        assert v.wait(lambda: modes.decode(v.heartbeat.custom_mode) == Mode.MISSION, 5.0)
        t_start = v.vehicle_time
        v.wait(lambda: v.vehicle_time >= t_start + 2.0, 10.0)
        mark = len(mav.lines)
        mav.send("mode LOITER")
        mav.expect(r"DO_SET_MODE: ACCEPTED", 10.0, since=mark, idle=pump)
        assert v.wait(lambda: modes.decode(v.heartbeat.custom_mode) == Mode.HOLD, 5.0)
        here = v.latest["LOCAL_POSITION_NED"]
        t_hold = v.vehicle_time
        worst = [0.0]

        def record(m):
            if m.get_type() == "LOCAL_POSITION_NED":
                worst[0] = max(worst[0], math.dist((m.x, m.y, m.z), (here.x, here.y, here.z)))
        v._listeners.append(record)
        v.wait(lambda: v.vehicle_time >= t_hold + 2.0, 10.0)
        mc = v.latest["MISSION_CURRENT"]
        assert mc.mission_state == 4, mc                    # PAUSED
        assert worst[0] < 0.1, f"the vehicle left its hold point by {worst[0]:.1f} m"
        mark = len(mav.lines)
        mav.send("mode MISSION")                            # and on with the mission, by name too
        mav.expect(r"DO_SET_MODE: ACCEPTED", 10.0, since=mark, idle=pump)
        assert v.wait(lambda: modes.decode(v.heartbeat.custom_mode) == Mode.MISSION, 5.0)
        assert v.wait(lambda: v.latest["MISSION_CURRENT"].mission_state == 3, 5.0)   # ACTIVE again


def test_mavproxy_fetches_shows_and_sets_parameters(mavproxy_installed, sitl, processes, tmp_path):
    """MAVProxy downloads the parameter list on connect; `param show` prints a gain; `param set` changes
    it (the vehicle broadcasts the new value); an out-of-range set is refused (the old value comes back,
    and MAVProxy shows the vehicle's reason); an INT32 parameter set from MAVProxy arrives intact; the
    vehicle saves its parameters with PREFLIGHT_STORAGE and a new vehicle starts from that file."""
    from quav_autopilot.params import load_definitions

    pfile = tmp_path / "vehicle.params"
    mav_port, my_port = free_port("udp"), free_port("udp")
    vehicle = sitl(scenario="S1", speed=1.0, gcs_ports=[mav_port, my_port], name="sitl",     # Table V's gains
                   autopilot_args=["--params", str(pfile), "--profile", "paper"])
    with vehicle.connection(my_port) as v:
        assert v.wait_heartbeat(20.0), vehicle.dead() or "no heartbeat from the autopilot"
        values: dict[str, float] = {}

        def record(m):
            if m.get_type() == "PARAM_VALUE":
                values[m.param_id] = m.param_value
        v._listeners.append(record)
        mav = processes("mavproxy", mavproxy_argv() + [
            f"--master=udpin:127.0.0.1:{mav_port}", "--no-state", f"--default-modules={MAVPROXY_MODULES}"],
            tmp_path / "mavproxy.log", cwd=tmp_path)
        pump = lambda: v.pump(0.05)          # noqa: E731
        mav.expect(r"Detected vehicle 1:1", 20.0, idle=pump)
        mark = len(mav.lines)
        mav.send("param fetch")
        mav.expect(r"Received (\d+) parameters", 20.0, since=mark, idle=pump)
        n_params = int(mav.find(r"Received (\d+) parameters", since=mark).group(1))
        assert n_params == len(load_definitions())

        mark = len(mav.lines)
        mav.send("param show ISMC_ATT_K1_R")
        mav.expect(r"ISMC_ATT_K1_R\s+220", 10.0, since=mark, idle=pump)

        mark = len(mav.lines)
        mav.send("param set ISMC_ATT_K1_R 150")
        assert v.wait(lambda: values.get("ISMC_ATT_K1_R") == 150.0, 10.0), values.get("ISMC_ATT_K1_R")
        mav.send("param show ISMC_ATT_K1_R")              # MAVProxy took the vehicle's broadcast
        mav.expect(r"ISMC_ATT_K1_R\s+150", 10.0, since=mark, idle=pump)

        mark = len(mav.lines)
        mav.send("param set ISMC_ATT_K1_R -5")
        mav.expect(r"param set refused: ISMC_ATT_K1_R", 10.0, since=mark, idle=pump)
        v.pump(0.5)
        assert values["ISMC_ATT_K1_R"] == 150.0

        mark = len(mav.lines)
        mav.send("param set EST_ORDER 2")
        assert v.wait(lambda: "EST_ORDER" in values and struct.unpack("<i", struct.pack("<f", values["EST_ORDER"]))[0] == 2,
                      10.0), values.get("EST_ORDER")

        mark = len(mav.lines)
        mav.send("long PREFLIGHT_STORAGE 1")
        mav.expect(r"PREFLIGHT_STORAGE: ACCEPTED", 10.0, since=mark, idle=pump)
    codes = vehicle.stop()
    assert codes == {"autopilot": 0, "plant": 0}, codes
    saved = dict(line.split("\t") for line in pfile.read_text().splitlines() if not line.startswith("#"))
    assert float(saved["ISMC_ATT_K1_R"]) == 150.0 and saved["EST_ORDER"] == "2"
    stats = vehicle.autopilot_stats() or {}
    assert stats["params"]["sets_accepted"] >= 2 and stats["params"]["sets_refused"] >= 1, stats["params"]
    # a new vehicle starts from the saved file: both changes are in force before it flies
    again = sitl(scenario="S1", gcs_ports=[free_port("udp")], name="again",
                 autopilot_args=["--params", str(pfile), "--profile", "paper"])
    with again.connection(again.gcs_ports[0]) as v2:
        assert v2.wait_heartbeat(20.0), again.dead()
    assert again.stop() == {"autopilot": 0, "plant": 0}
    log = (tmp_path / "again" / "autopilot.log").read_text()
    assert f"parameters from {pfile}: 2 changed" in log, log
