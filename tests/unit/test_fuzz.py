"""The structure-aware fuzzer (quav_wire/fuzz.py) against the receivers without processes: the autopilot's
HIL socket pairs with its plant, the HIL and GCS decoding paths survive every message of the common dialect
with extreme fields, the plant's fault service refuses malformed requests. The in-flight run is
tests/e2e/test_sitl_flight.py:test_fuzzed_lockstep_flight_equals_the_clean_one; the long one
benchmarks/fuzz_long.py."""
import dataclasses
import json
import os
import socket

import pytest

from quav_autopilot.app import Autopilot
from quav_autopilot.config import autopilot_config
from quav_autopilot.control.config import controller_config
from quav_autopilot.gcs_endpoint import GcsEndpoint
from quav_autopilot.link.gcs import GcsLink
from quav_sitl_plant.dynamics import Plant
from quav_sitl_plant.faults import FaultSchedule
from quav_sitl_plant.faults.service import FaultService, encode
from quav_sitl_plant.hil import HilLink
from quav_sitl_plant.vehicle import load_vehicle
from quav_wire.fuzz import NEVER, ORDERS, SPECS, Fuzzer
from quav_wire.transport import UdpLink

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402


def test_the_fuzzer_is_deterministic_and_covers_every_common_message():
    a, b = Fuzzer(seed=3), Fuzzer(seed=3)
    da = [a.gcs_datagram() for _ in range(300)] + [a.hil_datagram() for _ in range(300)]
    db = [b.gcs_datagram() for _ in range(300)] + [b.hil_datagram() for _ in range(300)]
    assert da == db and da != [Fuzzer(seed=4).gcs_datagram() for _ in range(600)]
    for _ in range(20_000):
        a.gcs_datagram()
    assert set(a.by_message) >= set(SPECS) - NEVER        # every message of pymavlink's common dialect
    assert all(a.counts[k] > 0 for k in ("foreign", "allowed", "inject_failure", "bitflip", "truncated",
                                         "random", "multi"))


def test_the_allowed_gcs_id_sends_no_order():
    fz = Fuzzer(seed=5, allowed_sysid=255)
    mav = mavlink.MAVLink(None)
    mav.robust_parsing = True
    sent = set()
    for _ in range(5000):
        kind, data = fz.gcs_datagram()
        if kind == "allowed":
            for m in mav.parse_buffer(data) or []:
                assert m.get_srcSystem() == 255
                sent.add(m.get_type())
    assert sent and not sent & ORDERS and "COMMAND_LONG" not in sent and "HEARTBEAT" not in sent


def test_the_autopilots_hil_socket_takes_only_its_plants_datagrams():
    """A stranger's datagram on the autopilot's HIL port (even a CRC-valid sample with the plant's ids) is
    dropped unread and counted; the plant's still comes through (on the commit before, recv() returned
    any source's datagram and Autopilot.on_hil took a stranger's sample as its plant's)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as plant, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as stranger:
        plant.bind(("127.0.0.1", 0))
        link = UdpLink(("127.0.0.1", 0), plant.getsockname(), only_remote=True)
        try:
            me = link.local_address
            for i in range(5):
                stranger.sendto(b"stranger %d" % i, me)
            plant.sendto(b"plant", me)
            assert link.recv(2.0) == b"plant"
            assert link.stats.foreign == 5 and link.stats.received == 1
            stranger.sendto(b"late", me)
            assert link.recv(0.05) is None and link.stats.foreign == 6
            assert link.send(b"reply") and plant.recv(100) == b"reply"
        finally:
            link.close()
    with pytest.raises(ValueError):
        UdpLink(("127.0.0.1", 0), only_remote=True)


def _autopilot():
    cfg = dataclasses.replace(autopilot_config(), lockstep=True)
    ap = Autopilot(cfg, controller_config())
    ap.attach_gcs(GcsLink(ap.vehicle, sysid=cfg.sysid, compid=cfg.compid, params=ap.param_service))
    return ap


def test_fuzzed_hil_datagrams_never_raise_out_of_on_hil_or_the_plants_feed():
    """Every HIL message with extreme fields, bit flips, truncations, random bytes, with the vehicle's own
    ids (what a stranger would forge) at both ends, between real samples."""
    ap = _autopilot()
    plant = Plant(load_vehicle(), controller_config().dt, position=(0.0, 0.0, -2.0), held=True)
    link = HilLink(plant, sysid=1)
    fz = Fuzzer(seed=11)
    src = ("127.0.0.1", 9)
    for i in range(3000):
        ap.on_hil(link.sample())
        ap.after_step(ap.clock.now)
        link.feed(ap.actuator_message(ap.clock.now_us), src, awaiting_us=link.time_us)
        link.advance()
        _, data = fz.hil_datagram()
        ap.on_hil(data)                   # raises nothing (the run loop's net is not needed)
        link.feed(data, src, awaiting_us=link.time_us)
    st = ap.parser.stats
    assert st.decode_errors == 0 and st.bad_crc > 0 and st.frames > 3000
    assert link.counts()["received"]["datagrams"] == 6000


def test_fuzzed_gcs_datagrams_are_handled_without_an_error():
    """Every common message, extreme fields, from foreign ids with the allowed-GCS list set: no handler
    error, every decoded message handled once, the orders refused."""
    ap = _autopilot()
    gcs = ap.gcs
    assert ap.param_service.set_local({"MAV_GCS_ALLOW1": 255.0}, 0.0) is None
    ep = GcsEndpoint(0, [], own_sysid=1)
    try:
        fz = Fuzzer(seed=12)
        decoded = 0
        now = 1.0
        for i in range(5000):
            _, data = fz.gcs_datagram()
            msgs = ep._decode(data)
            decoded += len(msgs)
            for m in msgs:
                for out in gcs.handle(m, now):
                    gcs.encode(out)
            if i % 16 == 0:
                now += 0.004
                for out in gcs.tick(now):
                    gcs.encode(out)
        assert gcs.handler_errors == 0, gcs.last_error
        assert gcs.received == decoded > 2000
        assert sum(gcs.authority.refused.values()) > 100          # the foreign ids' orders
    finally:
        ep.close()


def test_malformed_fault_requests_are_refused_with_a_reason_and_change_nothing():
    """The plant's fault service (the Zenoh key quav/<sysid>/fault/request) on fuzzed payloads: every
    answer encodes, a refusal names its reason, nothing is scheduled by a malformed request."""
    sch = FaultSchedule(seed=0, dt=0.001)
    svc = FaultService(sch)
    fz = Fuzzer(seed=13)
    for _ in range(2000):
        payload = fz.fault_payload()
        before = sch.describe()
        answer = svc.handle(payload, 1.0)
        json.loads(encode(answer))
        if not answer["ok"]:
            assert isinstance(answer["error"], str) and answer["error"]
            assert sch.describe() == before
    assert svc.refused > 1500


def test_a_deeply_nested_fault_request_is_refused_not_raised():
    """Found by the fuzzer: json's recursion limit raised RecursionError out of FaultService.handle (and so
    out of ZenohFaultServer.poll, ending the plant) on the commit before."""
    svc = FaultService(FaultSchedule(seed=0, dt=0.001))
    answer = svc.handle(b'{"op": "list", "x": ' + b"[" * 20_000 + b"}", 0.0)
    assert answer == {"ok": False, "error": "not a JSON request (nested too deeply)"} and svc.refused == 1


def test_the_gcs_endpoint_counts_every_fuzzed_datagram_and_frame_once():
    """Over loopback: stranger datagrams and bytes, the frame parser's counters and pymavlink's undecodable
    frames in GcsEndpoint.stats add up to what was sent (the e2e flight checks the same in flight)."""
    from quav_wire.codec import pymavlink_crc_table
    from quav_wire.framing import FrameParser
    fz = Fuzzer(seed=14, weights={"foreign": 0})   # no foreign HEARTBEAT: the sender stays a stranger
    sent = [fz.gcs_datagram()[1] for _ in range(400)]
    oracle = FrameParser(decode=False, extra_messages=pymavlink_crc_table(), pass_unknown=False)
    frames = [f for d in sent for f in oracle.feed(d)]
    ep = GcsEndpoint(0, [], own_sysid=1)
    got = []
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            for i in range(0, len(sent), 50):
                for d in sent[i:i + 50]:
                    sock.sendto(d, ("127.0.0.1", ep.port))
                for _ in range(100):
                    got += ep.receive(0.0)
                    if ep.received == min(i + 50, len(sent)):
                        break
    finally:
        ep.close()
    st = ep.stats
    assert st["received"] == st["stranger_datagrams"] == len(sent) == len(got)
    assert st["stranger_bytes_in"] == sum(map(len, sent))
    assert st["frames"] == oracle.stats.as_dict()
    assert st["frames"]["frames"] - st["frames"]["unknown_msgid"] == len(frames) > 100     # unknown ids dropped
    assert sum(len(d.messages) for d in got) + st["undecodable"] == len(frames)
