"""End to end: the plant and the autopilot as two processes over loopback, flown like a vehicle over MAVLink.

Each test flies through gcs_tools.sitl.fly (which starts both processes on free ports, uploads the mission
over MAVLink, arms, starts, waits in the vehicle's time, and stops both by PID) and compares the autopilot's
own full-rate mission summary with the in-process run of the same scenario on the same mission (the
`offline_reference` fixture of tests/conftest.py: flown once per session, shared with the in-process
tests). One flight flies the whole paper mission; the rest fly its first helix (tests/data/missions/),
which proves the same about a transport, bad input or a take-off in a third of the time.
"""
from __future__ import annotations

import dataclasses
import os
import signal
import socket
import threading
import time
from pathlib import Path

import pytest

from gcs_tools.sitl import Ports, SitlOptions, fly
from quav_autopilot.api import load_mission, paper_mission
from quav_telemetry import read_log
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


def _clean_flight(scenario: str, transport: str, mission: Path | None, out: Path) -> dict:
    ports = explicit_ports()
    status, s = fly(SitlOptions(scenario=scenario, transport=transport, out=str(out), ports=ports,
                                quiet=True, profile="paper", mission=None if mission is None else str(mission)))
    return {"status": status, "summary": s, "ports": dataclasses.asdict(ports)}


#: the clean twin of the fuzzed flight (test_fuzzed_lockstep_flight_equals_the_clean_one): flown once per session
CLEAN_TWIN = ("S5", "zenoh", SHORT)


@pytest.mark.parametrize("scenario, transport, mission", [
    pytest.param("S5", "udp", None, id="S5-udp-paper"),      # disturbed, the whole paper mission: estimator converged
    pytest.param("S1", "udp", SHORT, id="S1-udp-short"), pytest.param("S1", "zenoh", SHORT, id="S1-zenoh-short"),
    pytest.param("S5", "zenoh", SHORT, id="S5-zenoh-short"),
    pytest.param("S1", "tcp", SHORT, id="S1-tcp-short")])   # tcp: PX4's simulator protocol
def test_lockstep_flight_matches_the_in_process_run(tmp_path, offline_reference, shared_flight, scenario,
                                                    transport, mission):
    """Each transport flies a scenario as the offline loop does on the same mission. One case flies the whole
    paper mission; the others fly its first helix: that the bytes cross a transport unchanged does not
    need 150 s to show."""
    m = paper_mission() if mission is None else load_mission(mission)
    if (scenario, transport, mission) == CLEAN_TWIN:
        r, tmp_path = shared_flight("S5-zenoh-short", lambda out: _clean_flight(*CLEAN_TWIN, out))
    else:
        r = _clean_flight(scenario, transport, mission, tmp_path)
    status, s, ports = r["status"], r["summary"], Ports(**r["ports"])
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
    # at 1 kHz, most periods of the mission timed: each a control step, or a state passed over for a newer one
    assert ap["jitter"]["samples"] + ap["backlog"]["passed_over"] > 1000 * m.duration * 2 / 3


FUZZ_FRAMES = 20_000          # datagrams per port during the fuzzed flight
GCS_SYSID = 255               # the sysid fly()'s ground station (gcs_tools/connection.py) commands from


def _printed_peaks(s: dict) -> list[str]:
    """The summary's peak lines as `quav-sitl run` prints them (estimate - reference and the truth)."""
    from gcs_tools.summary_format import format_summary
    return [line for line in format_summary(s).splitlines() if line.startswith("peak ")]


def _udp_queues(ports: list[int]) -> dict[int, tuple[int, int]]:
    """{port: (bytes waiting in the receive queue, datagrams the kernel dropped)} of the UDP sockets bound to
    these loopback ports (/proc/net/udp)."""
    out = {}
    with open("/proc/net/udp") as f:
        for line in f.readlines()[1:]:
            cols = line.split()
            port = int(cols[1].split(":")[1], 16)
            if port in ports:
                out[port] = (int(cols[4].split(":")[1], 16), int(cols[-1]))
    return out


def _fuzz_datagrams(seed: int = 20):
    """FUZZ_FRAMES datagrams for each port (quav_wire/fuzz.py): the GCS ones split by the socket they go from,
    "A" (never a valid foreign HEARTBEAT: it stays a stranger to the endpoint) or "H" (the rest: it becomes
    a telemetry peer), so that the endpoint's stranger counters count exactly A's datagrams."""
    from quav_wire.codec import pymavlink_crc_table
    from quav_wire.framing import FrameParser
    from quav_wire.fuzz import Fuzzer
    fz = Fuzzer(seed, vehicle_sysid=1, allowed_sysid=GCS_SYSID)
    probe = FrameParser(decode=False, extra_messages=pymavlink_crc_table(), pass_unknown=False)
    gcs = []
    for _ in range(FUZZ_FRAMES):
        data = fz.gcs_datagram()[1]
        hb = any(f.msgid == 0 and f.sysid != 1 for f in probe.feed(data))
        gcs.append(("H" if hb else "A", data))
    # the same datagrams to both HIL ends: each drops a stranger's datagram by its address, unparsed, so
    # their content is what benchmarks/fuzz_long.py feeds the parsers in process
    hil = [fz.hil_datagram()[1] for _ in range(FUZZ_FRAMES)]
    return fz, gcs, {"plant": hil, "autopilot": hil}


def _fuzz_sender(ports: Ports, gcs, hil, done: threading.Event, burst: int = 20, queued_max: int = 32_768) -> None:
    """Bursts of `burst` datagrams per port, each sent once no receiver has more than `queued_max` bytes
    waiting (the GCS socket's default buffer is ~200 kB): however loaded the machine, the kernel drops nothing."""
    socks = {k: socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for k in ("A", "H", "hil")}
    watched = [ports.gcs_vehicle, ports.plant, ports.hil_autopilot]
    try:
        for i in range(0, FUZZ_FRAMES, burst):
            while max(q for q, _ in _udp_queues(watched).values()) > queued_max:
                time.sleep(0.002)
            for which, data in gcs[i:i + burst]:
                socks[which].sendto(data, ("127.0.0.1", ports.gcs_vehicle))
            for data in hil["plant"][i:i + burst]:
                socks["hil"].sendto(data, ("127.0.0.1", ports.plant))
            for data in hil["autopilot"][i:i + burst]:
                socks["hil"].sendto(data, ("127.0.0.1", ports.hil_autopilot))
            time.sleep(0.005)
    finally:
        for sock in socks.values():
            sock.close()
        done.set()


def _expected_at_the_gcs_port(gcs) -> dict:
    """What the vehicle's GCS side must count for the fuzz datagrams: its own frame parser's counters (the
    same parser: this checks that each datagram arrived once and whole), pymavlink's decodes, and the orders
    the allowed-GCS list must refuse (quav_autopilot/link/authority.py's rule, applied here message by message)."""
    from quav_autopilot.link.authority import Authority
    from quav_autopilot.link.telemetry import QUERY_COMMANDS
    from quav_wire.codec import pymavlink_crc_table
    from quav_wire.framing import FrameParser
    parser = FrameParser(decode=False, extra_messages=pymavlink_crc_table(), pass_unknown=False)
    mav = mavlink.MAVLink(None)
    authority = Authority(lambda: (GCS_SYSID, 0, 0, 0), QUERY_COMMANDS)
    decoded = undecodable = refused = 0
    for _, data in gcs:
        for f in parser.feed(data):
            try:
                m = mav.decode(bytearray(f.raw))
            except Exception:  # noqa: BLE001 - as the endpoint: pymavlink raises assorted errors
                undecodable += 1
                continue
            decoded += 1
            name = m.get_type()
            if (m.get_srcSystem(), m.get_srcComponent()) == (1, 1) or name == "BAD_DATA":
                continue
            if getattr(m, "target_system", 0) not in (0, 1) or getattr(m, "target_component", 0) not in (0, 1):
                continue
            if authority.refuses(name, m, m.get_srcSystem()) is not None:
                refused += 1
            elif name == "SETUP_SIGNING" and not authority.may_command(m.get_srcSystem()):
                refused += 1                # refused by the GCS link itself (quav_autopilot/link/gcs.py)
    return {"frames": parser.stats.as_dict(), "decoded": decoded, "undecodable": undecodable, "refused": refused}


def test_fuzzed_lockstep_flight_equals_the_clean_one(tmp_path, offline_reference, shared_flight):
    """S5 on the paper's first helix (42 s) with the allowed-GCS list set, while 20 000 fuzzed datagrams
    (quav_wire/fuzz.py: every common message with extreme fields, HIL forgeries with the vehicle's own ids,
    INJECT_FAILURE, bit flips, truncations, random bytes) go to each of the GCS port and both ends of the HIL
    link. Lockstep is deterministic: the peaks equal the clean flight's to every printed digit; both
    processes live to the end; every datagram is counted once, where it should be."""
    fz, gcs, hil = _fuzz_datagrams()
    ports = explicit_ports()
    params = tmp_path / "params.txt"
    params.write_text(f"MAV_GCS_ALLOW1 {GCS_SYSID}\n")
    done, drops = threading.Event(), {}
    sender = threading.Thread(target=_fuzz_sender, args=(ports, gcs, hil, done), daemon=True)

    watched = [ports.gcs_vehicle, ports.plant, ports.hil_autopilot]

    def during(v, _pids):
        sender.start()
        assert v.wait(done.is_set, 60.0), "the fuzz sender did not finish within 60 s of vehicle time"
        sender.join()
        # every datagram read before the processes stop (in vehicle time: the receivers run on it)
        assert v.wait(lambda: all(q == 0 for q, _ in _udp_queues(watched).values()), 5.0)
        drops.update({p: d for p, (_, d) in _udp_queues(watched).items()})

    status, s = fly(SitlOptions(scenario="S5", out=str(tmp_path / "fuzzed"), ports=ports, during_flight=during,
                                quiet=True, profile="paper", mission=str(SHORT),
                                autopilot_args=["--params", str(params)]))
    assert status == 0, s.get("error")
    check_clean_exit(s, ports)          # both processes alive to the end and exited 0
    assert s["sim_s"] == pytest.approx(load_mission(SHORT).duration, abs=0.5)
    assert set(drops) == set(watched), drops
    ap, plant = s["autopilot_stats"], s["plant_stats"]
    assert ap["loop_errors"] == {} and ap["gcs"]["handler_errors"] == 0, (ap["loop_errors"], ap["gcs"]["last_error"])
    # both ends of the HIL link: every stranger's datagram dropped unread by its source address, nothing parsed
    assert plant["dropped"]["foreign_source"] + drops[ports.plant] == FUZZ_FRAMES
    assert ap["hil_link"]["foreign"] + drops[ports.hil_autopilot] == FUZZ_FRAMES
    assert plant["dropped"]["wrong_sysid"] == plant["dropped"]["foreign_compid"] == 0
    hp = ap["hil_parser"]
    assert hp["bad_crc"] == hp["garbage_bytes"] == hp["truncated"] == ap["wrong_sysid"] == 0
    assert ap["state_source"]["nonfinite"] == 0 and ap["time_jumps"] == 0 and ap["backwards_samples"] == 0
    # the GCS port: what the endpoint counted is exactly what the fuzzer sent, plus the ground station's frames
    ep, link = ap["gcs_endpoint"], ap["gcs"]
    a = [d for w, d in gcs if w == "A"]
    assert drops[ports.gcs_vehicle] == 0, "the GCS socket dropped datagrams: the sender's pacing failed"
    assert ep["stranger_datagrams"] == len(a) and ep["stranger_bytes_in"] == sum(map(len, a))
    want = _expected_at_the_gcs_port(gcs)
    got = ep["frames"]
    for key in ("bad_crc", "bad_length", "bad_layout", "truncated", "garbage_bytes", "unknown_msgid", "signed",
                "frames_v1"):
        assert got[key] == want["frames"][key], (key, got, want["frames"])
    ground = got["frames"] - want["frames"]["frames"]        # the ground station's own frames (all valid)
    assert 0 < ground < 1000 and got["bytes_in"] == got["frame_bytes"] + got["garbage_bytes"]
    assert ep["undecodable"] == want["undecodable"]
    assert link["received"] == want["decoded"] + ground      # each decoded frame handled once
    assert sum(link["refused_not_allowed"].values()) == want["refused"] > 500
    assert fz.counts["inject_failure"] > 0 and link["refused_not_allowed"].get("COMMAND_LONG", 0) > 0
    # lockstep: the fuzzed flight is the clean one
    # the clean twin: test_lockstep_flight_matches_the_in_process_run[S5-zenoh-short]'s flight, flown once
    clean = shared_flight("S5-zenoh-short", lambda out: _clean_flight(*CLEAN_TWIN, out))[0]
    assert clean["status"] == 0 and clean["summary"]["completed"]
    print(f"[fuzzed S5] {FUZZ_FRAMES} datagrams per port in {s['wall_s']:.1f} s of flight wall time; kernel drops "
          f"{drops}; plant foreign_source {plant['dropped']['foreign_source']}, autopilot hil foreign "
          f"{ap['hil_link']['foreign']}; GCS: {got['frames']} frames ({ground} the ground station's), bad_crc "
          f"{got['bad_crc']}, truncated {got['truncated']}, unknown {got['unknown_msgid']}, undecodable "
          f"{ep['undecodable']}, refused {sum(link['refused_not_allowed'].values())}, not_for_us {link['not_for_us']}")
    assert _printed_peaks(s) == _printed_peaks(clean["summary"])
    assert_close_to_offline(s, offline_reference("S5", SHORT))
