"""End to end: the plant and the autopilot as two processes over loopback, flown like a vehicle over MAVLink.

Each test flies through gcs_tools.sitl.fly (which starts both processes on free ports, uploads the mission
over MAVLink, arms, starts, waits in the vehicle's time, and stops both by PID) and compares the autopilot's
own full-rate mission summary with the in-process run of the same scenario on the same mission (the
`offline_reference` fixture of tests/conftest.py: flown once per session, shared with the in-process
tests). One flight flies the whole paper mission; the rest fly its first helix (tests/data/missions/),
which proves the same about a transport, bad input or a take-off in a third of the time.
"""
from __future__ import annotations

import os
import random
import signal
import socket
import threading
import time
from pathlib import Path

import pytest

from gcs_tools.sitl import Ports, SitlOptions, fly
from quav_autopilot.api import load_mission, paper_mission
from quav_telemetry import read_log
from quav_wire.codec import Encoder
from quav_wire.transport import free_port

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

MISSIONS = Path(__file__).parent.parent / "data" / "missions"
#: the paper mission's first item (its 40 s helix) with a 2 s hold: 42 s instead of 150 s, for the checks
#: whose proof does not grow with the length of the flight (transport identity, bad input)
SHORT = MISSIONS / "paper_start.toml"
GROUND_SHORT = MISSIONS / "ground_paper_start.json"     # takeoff, that helix, land
#: the paper mission's helix and line with 2 s holds (64 s), for the real-time stall test
SHORT_LINE = MISSIONS / "paper_start_line.toml"

def assert_close_to_offline(s: dict, ref: dict, rel: float = 0.05, floor: float = 1e-5) -> None:
    """Peaks within rel of the in-process run wherever they are above floor (below it, the float32 wire
    and the autopilot's position smoothing set the level: both must then stay below 2 x floor)."""
    for group in ("pos", "att"):
        for ours, theirs in zip(s["peak"][group], ref["peak"][group]):
            if theirs > floor:
                assert ours == pytest.approx(theirs, rel=rel), (group, s["peak"][group], ref["peak"][group])
            else:
                assert ours < 2 * floor, (group, s["peak"][group], ref["peak"][group])


def port_free(port: int, kind=socket.SOCK_DGRAM) -> bool:
    with socket.socket(socket.AF_INET, kind) as sock:
        try:
            sock.bind(("127.0.0.1", port))
            return True
        except OSError:
            return False


def check_clean_exit(s: dict, ports: Ports | None = None) -> None:
    assert s["completed"], s.get("error")
    assert s["autopilot_exit"] == 0 and s["plant_exit"] == 0
    if ports is not None:
        assert port_free(ports.plant) and port_free(ports.gcs_vehicle) and port_free(ports.gcs_listen)
        if ports.tcp:
            assert port_free(ports.tcp, socket.SOCK_STREAM)


def explicit_ports() -> Ports:
    return Ports(free_port("udp"), free_port("tcp"), free_port("udp"), free_port("udp"), free_port("udp"),
                 tcp=free_port("tcp"))


@pytest.mark.parametrize("scenario, transport, mission", [
    pytest.param("S5", "udp", None, id="S5-udp-paper"),      # disturbed, the whole paper mission: estimator converged
    pytest.param("S1", "udp", SHORT, id="S1-udp-short"), pytest.param("S1", "zenoh", SHORT, id="S1-zenoh-short"),
    pytest.param("S5", "zenoh", SHORT, id="S5-zenoh-short"),
    pytest.param("S1", "tcp", SHORT, id="S1-tcp-short")])   # tcp: PX4's simulator protocol
def test_lockstep_flight_matches_the_in_process_run(tmp_path, offline_reference, scenario, transport, mission):
    """Each transport flies a scenario as the offline loop does on the same mission. One case flies the whole
    paper mission; the others fly its first helix: that the bytes cross a transport unchanged does not
    need 150 s to show."""
    ports = explicit_ports()
    m = paper_mission() if mission is None else load_mission(mission)
    status, s = fly(SitlOptions(scenario=scenario, transport=transport, out=str(tmp_path), ports=ports,
                                quiet=True, profile="paper", mission=None if mission is None else str(mission)))
    assert status == 0
    check_clean_exit(s, ports)
    assert s["transport"] == transport and s["sim_s"] == pytest.approx(m.duration, abs=0.5)
    assert s["duration_s"] == pytest.approx(m.duration, abs=0.5)
    assert_close_to_offline(s, offline_reference(scenario, mission))
    if scenario == "S5" and mission is None:
        assert s["final"]["f_e"][2] == pytest.approx(2.0, rel=0.01)
        assert s["final"]["tau_e"] == pytest.approx([0.05, 0.05, 0.05], rel=0.01)
    # the logs open and hold every channel, at the log rate (100 Hz) through the whole mission
    ap = read_log(tmp_path / "autopilot.mcap")
    for topic in ("/autopilot/estimate", "/autopilot/setpoint", "/autopilot/errors", "/autopilot/control",
                  "/autopilot/estimator"):
        assert topic in ap.topics and ap.count(topic) > 0.9 * 100.0 * m.duration, topic
    plant = read_log(tmp_path / "plant.mcap")
    assert "/plant/truth" in plant.topics and plant.count("/plant/truth") > 0.9 * 100.0 * m.duration
    assert "summary" in ap.metadata
    # what Foxglove / Lichtblick draw as they are: poses, the NED frame, the planned path
    for log, topic, schema in ((ap, "/autopilot/pose", "foxglove.PoseInFrame"),
                               (plant, "/plant/pose", "foxglove.PoseInFrame"),
                               (ap, "/autopilot/reference_path", "foxglove.PosesInFrame"),
                               (ap, "/tf", "foxglove.FrameTransform"), (plant, "/tf", "foxglove.FrameTransform")):
        assert log.channels[topic].schema_name == schema and log.count(topic) >= 1, topic
    assert ap.count("/autopilot/pose") == ap.count("/autopilot/estimate")
    paths = [msg for _, msg in ap.messages("/autopilot/reference_path")]      # hold, mission, hold
    longest = max(paths, key=lambda msg: len(msg["poses"]))
    assert len(longest["poses"]) >= int(10 * m.duration) and longest["frame_id"] == "ned"  # the whole mission at 10 Hz


def test_ground_start_takes_off_flies_lands_and_disarms(tmp_path):
    """From the ground: takeoff to the paper's start height, its first helix, land, disarm (the climb and the
    landing are what this proves; the rest of the paper mission is flown by the paper-start tests)."""
    status, s = fly(SitlOptions(scenario="ground", mission=str(GROUND_SHORT), out=str(tmp_path), free_ports=True,
                                quiet=True))
    assert status == 0
    check_clean_exit(s)
    helix = load_mission(SHORT)           # the mission between takeoff and land
    top = min(helix.sample(0.01 * k).p[2] for k in range(int(100 * helix.duration) + 1))
    end = helix.sample(helix.duration).p
    truth = read_log(tmp_path / "plant.mcap").series("/plant/truth")
    z = truth["p"][:, 2]
    assert z[0] == pytest.approx(0.0, abs=1e-9)          # starts on the ground
    assert z.min() < top + 0.1                            # climbs through the mission (its helix tops at -2.5)
    assert z[-1] == pytest.approx(0.0, abs=0.02)          # back on the ground
    assert max(abs(truth["p"][-1, i] - end[i]) for i in (0, 1)) < 0.01    # below the mission's end
    assert max(abs(truth["v"][-1])) < 0.05
    events = [m["kind"] for _, m in read_log(tmp_path / "plant.mcap").messages("/plant/events")]
    assert "lift-off" in events and "touchdown" in events


def _pause(pid: int, seconds: float) -> None:
    """SIGSTOP a process for a while, as a loaded host deschedules it."""
    os.kill(pid, signal.SIGSTOP)
    try:
        time.sleep(seconds)
    finally:
        os.kill(pid, signal.SIGCONT)


@pytest.mark.serial
def test_free_running_at_real_time_flies_s5_stably_through_host_stalls(tmp_path):
    """No lockstep: both processes on their own clocks at wall-clock speed, as two machines would, with
    the default gain profile (the paper's gains tolerate about one period of latency; see profiles/).
    The mission: the paper's helix and line with short holds (64 s; tests/data/missions/paper_start_line.toml).
    Every 5 s of the mission the plant, and 2.5 s later the autopilot, is paused for 40 ms (SIGSTOP), on top of
    whatever this machine does to them: the plant then re-bases its clock (simulated time slips) and
    the autopilot keeps its last command until a new state arrives. The 24 pauses fit in the first 60 s."""
    pauses = []
    m = load_mission(SHORT_LINE)

    def during(v, pids):
        for _ in range(12):
            for name in ("plant", "autopilot"):
                v.wait(lambda: False, 2.5)
                _pause(pids[name], 0.04)
                pauses.append(name)

    status, s = fly(SitlOptions(scenario="S5", lockstep=False, speed=1.0, out=str(tmp_path), free_ports=True,
                                quiet=True, during_flight=during, mission=str(SHORT_LINE)))
    assert status == 0 and s["profile"] == "default"
    assert len(pauses) == 24
    check_clean_exit(s)
    assert s["sim_s"] == pytest.approx(m.duration, rel=0.01)
    ap, plant = s["autopilot_stats"], s["plant_stats"]
    assert plant["jitter"]["resyncs"] >= 12 and plant["jitter"]["period_us"]["max"] > 35_000
    # each plant pause: the autopilot ran on, keeping its last command, until the state it held was at least
    # 30 ms old (40 ms, less up to 1.5 periods before it noticed and a sample in flight at the stop). Host
    # stalls of its own may add stretches; the count of held periods varies with them, so is not a bound.
    assert ap["holds"]["over_30ms"] >= 12 and ap["clock_sync"]["resets"] == 0
    assert ap["clock_sync"]["plant_lag_s"] >= 12 * 0.035
    # Measured on the whole paper mission with 40 ms pauses every 5 s (default profile, one run): after the first 2 s peaks of
    # 1.2 mm / 2.6e-4 rad, whole flight 7.6 mm (the truth: 13.8 mm); the robust profile gave 1e-5 m after
    # 2 s. Before the real-time fixes the same pauses gave 0.1 m / 0.48 rad, and CI once failed at 0.52 rad.
    print(f"[free-running S5] after-2 s peak {max(s['after_2s_peak']['pos']):.2e} m, peak {max(s['peak']['pos']):.2e} m,"
          f" truth max {s['truth_check']['max_position_error_m']:.2e} m")
    assert max(s["after_2s_peak"]["pos"]) < 2e-3 and max(s["after_2s_peak"]["att"]) < 1e-2
    assert max(s["peak"]["pos"]) < 0.02
    assert max(s["rms"]["pos"]) < 2e-3
    assert s["final"]["f_e"][2] == pytest.approx(2.0, rel=0.02)
    assert ap["jitter"]["samples"] > 1000 * m.duration * 2 / 3     # at 1 kHz, most periods of the mission timed


def _garbage_sender(ports: Ports, stop: threading.Event, counts: dict) -> None:
    """Mid-mission: garbage, bad CRCs, truncated frames, other sysids and NaN fields on HIL and GCS ports."""
    rng = random.Random(4)
    enc_other, enc = Encoder(7, 1), Encoder(1, 200)
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    nan = float("nan")
    good_odo = enc.odometry(0, 1, 1, nan, 0.0, -2.0, (1.0, 0.0, 0.0, 0.0), 0, 0, 0, 0, 0, 0)
    act = enc_other.hil_actuator_controls(0, [1.0] * 16, 129, 1)
    cmd_other = mavlink.MAVLink_command_long_message(9, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav)
    # arm/disarm with a NaN state is no command at all: DENIED, nothing changes
    cmd_nan = mavlink.MAVLink_command_long_message(1, 1, 400, 0, nan, 0, 0, 0, 0, 0, 0).pack(mav)
    bad_crc = bytearray(act)
    bad_crc[-1] ^= 0xFF
    payloads = [bytes(rng.getrandbits(8) for _ in range(n)) for n in (1, 7, 40, 300)]
    payloads += [bytes(bad_crc), act[:-5], act, good_odo, b"\xfd" * 20]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        while not stop.is_set():
            for data in payloads:
                for port in (ports.plant, ports.hil_autopilot):
                    sock.sendto(data, ("127.0.0.1", port))
                    counts["hil"] += 1
            for data in (payloads[0], payloads[2], cmd_other, cmd_nan, bytes(bad_crc)):
                sock.sendto(data, ("127.0.0.1", ports.gcs_vehicle))
                counts["gcs"] += 1
            stop.wait(0.02)


def test_bad_input_mid_mission_is_dropped_and_counted(tmp_path, offline_reference):
    """S5 on the paper's first helix (42 s), under fire for 30 s of it; flown as the offline loop flies it."""
    ports = explicit_ports()
    stop, counts = threading.Event(), {"hil": 0, "gcs": 0}
    sender = threading.Thread(target=_garbage_sender, args=(ports, stop, counts), daemon=True)

    def during(v, _pids):
        sender.start()
        v.wait(lambda: False, 30.0)      # 30 s of the mission under fire
        stop.set()
        sender.join()

    status, s = fly(SitlOptions(scenario="S5", out=str(tmp_path), ports=ports, during_flight=during, quiet=True,
                                profile="paper", mission=str(SHORT)))
    assert status == 0
    check_clean_exit(s, ports)
    assert s["sim_s"] == pytest.approx(load_mission(SHORT).duration, abs=0.5)
    assert counts["hil"] > 1000 and counts["gcs"] > 100
    ap, plant = s["autopilot_stats"], s["plant_stats"]
    parser = ap["hil_parser"]
    assert parser["garbage_bytes"] > 0 and parser["bad_crc"] > 0
    assert ap["state_source"]["nonfinite"] > 0
    assert sum(plant["dropped"].values()) > 0
    assert ap["gcs"]["not_for_us"] > 0 and ap["gcs_endpoint"]["bad"] > 0
    assert ap["gcs"]["commands"].get("DENIED", 0) > 0
    assert_close_to_offline(s, offline_reference("S5", SHORT))
