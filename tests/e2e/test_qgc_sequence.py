"""QGroundControl's initial connect sequence, replayed by a script against the two-process SITL.

QGC (InitialConnectStateMachine) asks, in order: AUTOPILOT_VERSION (REQUEST_MESSAGE 148), component
metadata and the standard modes (REQUEST_MESSAGE 397 / 435: answering UNSUPPORTED lets it move on),
the whole parameter list (and, for PX4, the _HASH_CHECK of its parameter cache), the mission, then
the fence and the rally points (asked because
AUTOPILOT_VERSION says MISSION_FENCE / MISSION_RALLY). Each step must finish, or its progress bar
stalls. Then it expects the usual streams, and (for ArduPilot-like vehicles) a legacy stream request
must not be NACK-spammed. Every wait is on the vehicle's clock.
"""
from __future__ import annotations

import struct

import pytest

from gcs_tools.mission_files import mission_items
from quav_autopilot.params import load_definitions
from quav_wire.transport import free_port

pytestmark = pytest.mark.e2e

MAV_CMD_REQUEST_MESSAGE = 512
CAP_MISSION_INT, CAP_COMMAND_INT, CAP_PARAM_BYTEWISE = 4, 8, 16
CAP_MAVLINK2, CAP_FENCE, CAP_RALLY = 8192, 16384, 32768


def cache_crc(params) -> int:
    """QGC's _tryCacheHashLoad CRC over a cached list: names sorted, each name's bytes then the value's 4
    bytes, CRC-32 (reflected 0xEDB88320) from 0, no final inversion."""
    crc = 0
    for name in sorted(params):
        p = params[name]
        raw = struct.pack("<i", p.value) if p.type == 6 else struct.pack("<f", p.value)
        for byte in name.encode() + raw:
            crc ^= byte
            for _ in range(8):
                crc = (crc >> 1) ^ (0xEDB88320 if crc & 1 else 0)
    return crc


def test_qgc_connect_sequence_completes(sitl):
    port = free_port("udp")
    vehicle = sitl(scenario="S1", speed=0.0, gcs_ports=[port])
    with vehicle.connection(port) as v:
        assert v.wait_heartbeat(20.0), vehicle.dead()
        hb = v.heartbeat
        assert (hb.type, hb.autopilot) == (2, 12)                    # a PX4 quadrotor
        v.send(v.mav.heartbeat_encode(6, 8, 0, 0, 4, 3))             # QGC's own heartbeat (GCS, invalid AP)
        v.upload_mission(mission_items("paper"))                    # something to download

        # 1. AUTOPILOT_VERSION
        got = []
        v._listeners.append(lambda m: got.append(m) if m.get_type() == "AUTOPILOT_VERSION" else None)
        assert v.command(MAV_CMD_REQUEST_MESSAGE, [148]) == 0
        assert v.wait(lambda: bool(got), 2.0), "no AUTOPILOT_VERSION"
        caps = got[0].capabilities
        for bit in (CAP_MISSION_INT, CAP_COMMAND_INT, CAP_PARAM_BYTEWISE, CAP_MAVLINK2, CAP_FENCE, CAP_RALLY):
            assert caps & bit, (bit, caps)
        assert got[0].uid != 0

        # 2. component metadata, standard modes: refused at once (no timeout on QGC's side)
        for msgid in (397, 435):
            assert v.command(MAV_CMD_REQUEST_MESSAGE, [msgid], timeout_s=1.0, retries=0) == 3   # UNSUPPORTED

        # 3. the parameter list, complete and consistent
        params = v.fetch_params(timeout_s=10.0)
        assert set(params) == {d.name for d in load_definitions()}
        assert {p.count for p in params.values()} == {len(params)}
        assert sorted(p.index for p in params.values()) == list(range(len(params)))
        # 3b. PX4's parameter-cache check, as QGC makes it: the vehicle's _HASH_CHECK against the CRC
        #     QGC computes over the list it just cached; a match is answered with PARAM_SET _HASH_CHECK
        before = len(v.texts)
        h = v.read_param("_HASH_CHECK")
        assert h is not None and h.type == 5 and h.index == 65535 and h.count == len(params), h
        assert h.value == cache_crc(params)
        v.send(v.mav.param_set_encode(1, 1, b"_HASH_CHECK", 0.0, 5))
        v.pump(0.2)
        assert not [t for _, sev, t in v.texts[before:] if sev <= 4], v.texts[before:]   # no warnings

        # 4. mission, fence, rally
        assert len(v.download_mission(0, timeout_s=10.0)) == 3
        assert v.download_mission(1, timeout_s=10.0) == []
        assert v.download_mission(2, timeout_s=10.0) == []

        # 5. the streams QGC shows, with sensible contents
        seen = {}
        v._listeners.append(lambda m: seen.setdefault(m.get_type(), m))
        want = {"SYS_STATUS", "ATTITUDE", "ATTITUDE_QUATERNION", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED",
                "GPS_RAW_INT", "VFR_HUD", "EXTENDED_SYS_STATE", "HOME_POSITION", "MISSION_CURRENT",
                "BATTERY_STATUS", "ALTITUDE", "SERVO_OUTPUT_RAW", "SYSTEM_TIME"}
        assert v.wait(lambda: want <= set(seen), 5.0), want - set(seen)
        assert seen["GPS_RAW_INT"].fix_type == 3 and seen["GPS_RAW_INT"].lat == seen["GLOBAL_POSITION_INT"].lat
        assert seen["VFR_HUD"].alt == pytest.approx(seen["GLOBAL_POSITION_INT"].alt / 1000.0, abs=0.01)
        assert 14.0 < seen["BATTERY_STATUS"].voltages[0] * 4 / 1000.0 <= 16.8
        assert seen["SYS_STATUS"].battery_remaining == 100
        assert seen["ALTITUDE"].altitude_relative == pytest.approx(2.0, abs=0.01)   # held at the paper start

        # 6. a legacy stream request is answered, not NACKed, and changes no rate
        streams = []
        v._listeners.append(lambda m: streams.append(m) if m.get_type() == "DATA_STREAM" else None)
        before = len(v.acks)
        v.send(v.mav.request_data_stream_encode(1, 1, 0, 4, 1))
        assert v.wait(lambda: len(streams) >= 7, 2.0), streams
        assert len(v.acks) == before
        count = {"ATTITUDE": 0}
        t0 = v.vehicle_time
        v._listeners.append(lambda m: count.__setitem__("ATTITUDE", count["ATTITUDE"] + 1)
                            if m.get_type() == "ATTITUDE" else None)
        v.wait(lambda: v.vehicle_time >= t0 + 1.0, 5.0)
        assert count["ATTITUDE"] >= 45                           # still 50 Hz, not 4
    assert vehicle.stop() == {"autopilot": 0, "plant": 0}
    gcs = vehicle.autopilot_stats()["gcs"]
    assert gcs["handler_errors"] == 0, gcs["last_error"]
    assert gcs["commands"].get("UNSUPPORTED") == 2 and "REQUEST_DATA_STREAM" not in gcs["unknown_types"]
