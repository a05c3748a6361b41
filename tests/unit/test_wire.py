"""quav_wire: codec vs pymavlink (both ways), framing (truncation, CRC, garbage, fuzz), links."""
from __future__ import annotations

import math
import os
import random
import struct
import sys
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

try:
    import quav_wire  # noqa: F401
except ImportError:  # an editable install made before quav_wire was added to pyproject
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import pytest
from pymavlink.dialects.v20 import common as mavlink

from quav_wire import codec
from quav_wire.codec import (
    CRC_EXTRA, LAYOUTS, MSG_ID_HIL_ACTUATOR_CONTROLS, MSG_ID_HIL_GPS, MSG_ID_HIL_SENSOR,
    MSG_ID_ODOMETRY, Encoder, HilSensor,
)
from quav_wire.framing import FrameParser
from quav_wire.transport import TcpLink, UdpLink, ZenohLink, check_loopback, free_port

ALL_IDS = sorted(LAYOUTS)
SYS, COMP = 1, 200

# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------

_INT_RANGES = {
    "uint64_t": (0, 2**64 - 1), "uint32_t": (0, 2**32 - 1), "int32_t": (-2**31, 2**31 - 1),
    "uint16_t": (0, 2**16 - 1), "int16_t": (-2**15, 2**15 - 1), "uint8_t": (0, 255),
    "int8_t": (-128, 127), "uint8_t_mavlink_version": (0, 255),
}


def f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def random_values(msgid: int, rng: random.Random, zero_ext: bool = False) -> list:
    """Values in XML order for every field (non-zero extensions unless zero_ext)."""
    values = []
    for name, ftype, alen, ext in codec._DEFS[msgid][1]:
        def one():
            if ext and zero_ext:
                return 0.0 if ftype == "float" else 0
            if ftype == "float":
                return f32(rng.uniform(-1e4, 1e4))
            lo, hi = _INT_RANGES[ftype]
            v = rng.randint(lo, hi)
            return v if v != 0 or not ext else 1   # extensions: non-zero, to see them on the wire
        values.append([one() for _ in range(alen)] if alen else one())
    return values


def pym(seq: int = 0, sysid: int = SYS, compid: int = COMP) -> mavlink.MAVLink:
    m = mavlink.MAVLink(None, sysid, compid)
    m.seq = seq
    m.robust_parsing = True
    return m


def pym_frame(mav: mavlink.MAVLink, msgid: int, values, force_mavlink1: bool = False) -> bytes:
    name = LAYOUTS[msgid].name.lower()
    msg = getattr(mav, name + "_encode")(*values)
    out = msg.pack(mav, force_mavlink1=force_mavlink1)
    mav.seq = (mav.seq + 1) % 256
    return out


def ours(enc: Encoder, msgid: int, values) -> bytes:
    return getattr(enc, LAYOUTS[msgid].name.lower())(*values)


def as_plain(record) -> list:
    return [list(v) if isinstance(v, tuple) else v for v in record]


# --------------------------------------------------------------------------------------------
# codec
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("msgid", ALL_IDS)
def test_layout_matches_pymavlink(msgid):
    lay, cls = LAYOUTS[msgid], mavlink.mavlink_map[msgid]
    assert lay.crc_extra == cls.crc_extra == CRC_EXTRA[msgid]
    assert lay.struct.format == cls.unpacker.format
    assert lay.max_len == cls.unpacker.size
    assert lay.wire_fields == tuple(cls.ordered_fieldnames)
    assert lay.xml_fields == tuple(cls.fieldnames) == codec.RECORDS[msgid]._fields


@pytest.mark.parametrize("msgid", ALL_IDS)
def test_encode_is_byte_identical_to_pymavlink(msgid):
    rng = random.Random(1000 + msgid)
    enc, mav = Encoder(SYS, COMP, seq=250), pym(seq=250)
    for k in range(20):  # crosses the sequence wrap at 255 -> 0
        vals = random_values(msgid, rng, zero_ext=(k % 3 == 0))
        a, b = ours(enc, msgid, vals), pym_frame(mav, msgid, vals)
        assert a == b, f"{LAYOUTS[msgid].name} #{k}: {a.hex()} != {b.hex()}"
    assert enc.seq == (250 + 20) % 256


@pytest.mark.parametrize("msgid", ALL_IDS)
def test_ours_to_pymavlink_decode(msgid):
    rng = random.Random(2000 + msgid)
    enc, rx = Encoder(7, 42), pym()
    for _ in range(10):
        vals = random_values(msgid, rng)
        msgs = rx.parse_buffer(ours(enc, msgid, vals))
        assert msgs and len(msgs) == 1
        m = msgs[0]
        assert m.get_msgId() == msgid and m.get_srcSystem() == 7 and m.get_srcComponent() == 42
        got = [getattr(m, f) for f in LAYOUTS[msgid].xml_fields]
        assert got == vals   # includes the extension fields (HIL_SENSOR id, HIL_GPS id/yaw, ...)


@pytest.mark.parametrize("msgid", ALL_IDS)
def test_pymavlink_to_ours_decode(msgid):
    rng = random.Random(3000 + msgid)
    mav, parser = pym(seq=3, sysid=9, compid=99), FrameParser()
    for k in range(10):
        vals = random_values(msgid, rng, zero_ext=(k % 2 == 1))
        frames = parser.feed(pym_frame(mav, msgid, vals))
        assert len(frames) == 1
        f = frames[0]
        assert (f.msgid, f.sysid, f.compid, f.seq, f.version) == (msgid, 9, 99, (3 + k) % 256, 2)
        assert f.crc_checked and not f.signed
        assert type(f.msg) is codec.RECORDS[msgid]
        assert as_plain(f.msg) == vals
        assert codec.decode(msgid, f.payload) == f.msg
    assert parser.stats.frames == 10 and parser.stats.bad_crc == 0 and parser.stats.seq_lost == 0


def test_generic_encode_equals_specific_methods():
    rng = random.Random(5)
    for msgid in ALL_IDS:
        vals = random_values(msgid, rng)
        rec = codec.RECORDS[msgid](*[tuple(v) if isinstance(v, list) else v for v in vals])
        assert Encoder(3, 4).encode(rec) == ours(Encoder(3, 4), msgid, vals)
        assert codec.decode(msgid, codec.pack_payload(rec)) == rec


def test_truncation_on_send_and_zero_extension_on_receive():
    enc = Encoder(SYS, COMP)
    # all-zero payload keeps exactly one byte
    f = enc.hil_actuator_controls(0, [0.0] * 16, 0, 0)
    assert f[1] == 1 and len(f) == 10 + 1 + 2
    m = pym().parse_buffer(f)[0]
    assert m.time_usec == 0 and m.controls == [0.0] * 16 and m.flags == 0
    # HIL_SENSOR with id=0: the extension byte and the zero upper bytes of fields_updated vanish
    f = enc.hil_sensor(123, *([1.5] * 13), 0x1FFF, 0)
    assert f[1] == 62
    m = pym().parse_buffer(f)[0]
    assert m.id == 0 and m.fields_updated == 0x1FFF and m.temperature == 1.5
    # 4 motors of 16 controls: mode (last on the wire) keeps the unused controls on the wire...
    f = enc.hil_actuator_controls(10, (0.1, 0.2, 0.3, 0.4), 129, 1)
    assert f[1] == 81 and pym().parse_buffer(f)[0].mode == 129
    f = enc.hil_actuator_controls(10, (0.1, 0.2, 0.3, 0.4), 0, 1)
    assert f[1] == 8 + 8 + 4 * 4   # mode 0 and controls 4..15 truncated
    assert FrameParser().feed(f)[0].msg.controls == (f32(0.1), f32(0.2), f32(0.3), f32(0.4)) + (0.0,) * 12
    # receive side: a short payload (an old sender without extensions) is zero-extended
    full = codec.pack_payload(HilSensor(5, *([2.0] * 13), 7, 2))
    base = full[:LAYOUTS[MSG_ID_HIL_SENSOR].base_len]
    assert codec.decode_hil_sensor(base) == HilSensor(5, *([2.0] * 13), 7, 0)
    assert codec.decode_hil_sensor(full[:9]).xacc == 0.0 and codec.decode_hil_sensor(b"").time_usec == 0
    # pymavlink-truncated frames decode with us, and extension defaults are 0
    frames = FrameParser().feed(pym_frame(pym(), MSG_ID_HIL_GPS, random_values(MSG_ID_HIL_GPS, random.Random(1), zero_ext=True)))
    assert frames[0].payload and len(frames[0].payload) <= LAYOUTS[MSG_ID_HIL_GPS].base_len
    assert frames[0].msg.id == 0 and frames[0].msg.yaw == 0


def test_odometry_defaults_and_unknown_covariance():
    f = Encoder().odometry(1, 1, 8, 1.0, 2.0, 3.0, (1.0, 0.0, 0.0, 0.0), 0.1, 0.2, 0.3, 0, 0, 0,
                           estimator_type=6, quality=-1)
    m = pym().parse_buffer(f)[0]
    assert math.isnan(m.pose_covariance[0]) and m.pose_covariance[1:] == [0.0] * 20
    assert (m.reset_counter, m.estimator_type, m.quality) == (0, 6, -1)
    rec = FrameParser().feed(f)[0].msg
    assert math.isnan(rec.velocity_covariance[0]) and rec.quality == -1 and rec.q == (1.0, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError):
        Encoder().odometry(1, 1, 8, 0, 0, 0, (1, 0, 0, 0), 0, 0, 0, 0, 0, 0, (0.0,) * 20)
    with pytest.raises(ValueError):
        Encoder().hil_actuator_controls(0, [0.0] * 17, 0, 0)


def test_crc_fallback_matches_fastcrc():
    rng = random.Random(9)
    for n in (0, 1, 2, 17, 64, 255):
        data = bytes(rng.randrange(256) for _ in range(n))
        assert codec.crc16_mcrf4xx_py(data) == codec.crc16_mcrf4xx(data)
        assert codec.crc16_mcrf4xx_py(data, 0x1234) == codec.crc16_mcrf4xx(data, 0x1234)
    assert codec.crc16_mcrf4xx_py(b"123456789") == 0x6F91   # CRC-16/MCRF4XX check value


# --------------------------------------------------------------------------------------------
# framing
# --------------------------------------------------------------------------------------------


def _sample_frames(enc: Encoder) -> list[bytes]:
    rng = random.Random(77)
    return [ours(enc, mid, random_values(mid, rng)) for mid in
            (MSG_ID_HIL_SENSOR, MSG_ID_ODOMETRY, MSG_ID_HIL_GPS, MSG_ID_HIL_ACTUATOR_CONTROLS, 0, 115)]


def test_multi_frame_datagram_with_garbage():
    enc = Encoder(SYS, COMP)
    frames = _sample_frames(enc)
    junk = [b"\x00\x01garbage", b"", b"\xfd", b"\xfe\x05", b"xyz", b"", b"\x55" * 30]
    dgram = b"".join(j + f for j, f in zip(junk, frames)) + b"tail\xfd\x10"
    p = FrameParser()
    out = p.feed(dgram)
    assert [f.raw for f in out] == frames
    assert [f.seq for f in out] == list(range(len(frames)))
    st = p.stats
    assert st.frames == len(frames) and st.bad_crc == 0
    assert st.garbage_bytes == len(dgram) - sum(map(len, frames))
    assert st.bytes_in == st.frame_bytes + st.garbage_bytes and p.pending_bytes == 0
    # the plant's real datagram: HIL_SENSOR + ODOMETRY
    out = FrameParser().feed(frames[0] + frames[1])
    assert [f.msgid for f in out] == [MSG_ID_HIL_SENSOR, MSG_ID_ODOMETRY]


def test_bad_crc_and_bad_length_are_counted_and_dropped():
    enc = Encoder(SYS, COMP)
    good = enc.hil_sensor(1, *([0.5] * 13), 0x1FFF, 1)
    bad = bytearray(good)
    bad[20] ^= 0x40
    p = FrameParser()
    assert p.feed(bytes(bad)) == [] and p.stats.bad_crc == 1
    wrong_extra = codec.encode_frame(MSG_ID_HIL_SENSOR, good[10:-2], crc_extra=1)
    assert p.feed(wrong_extra) == [] and p.stats.bad_crc == 2
    # a bad frame in front does not hide the good one behind it
    out = p.feed(bytes(bad) + good)
    assert len(out) == 1 and out[0].raw == good and p.stats.bad_crc == 3
    # a HEARTBEAT claiming 20 payload bytes (max 9), valid CRC: bad length
    hb = codec.encode_frame(0, bytes(range(1, 21)))
    assert p.feed(hb) == [] and p.stats.bad_length == 1
    # truncated datagram
    assert p.feed(good[:-3]) == [] and p.stats.truncated >= 1


def test_mavlink1_frames_and_unknown_messages():
    rng = random.Random(4)
    mav = pym()
    vals = random_values(MSG_ID_HIL_SENSOR, rng)
    v1 = pym_frame(mav, MSG_ID_HIL_SENSOR, vals, force_mavlink1=True)
    att = mav.attitude_encode(1000, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0).pack(mav)  # not in our codec
    ours_v1 = codec.encode_frame(0, codec.pack_payload(codec.Heartbeat(2, 12, 128, 0, 4))[:9], version=1)
    p = FrameParser()
    out = p.feed(v1 + att + ours_v1)
    assert [f.version for f in out] == [1, 2, 1]
    assert as_plain(out[0].msg) == vals and out[0].crc_checked
    assert out[1].msgid == 30 and not out[1].crc_checked and out[1].msg is None
    assert pym().parse_buffer(out[1].raw)[0].roll == pytest.approx(0.1)   # hand-off to pymavlink
    assert out[2].msg.autopilot == 12 and pym().parse_buffer(out[2].raw)[0].base_mode == 128
    assert p.stats.unknown_msgid == 1 and p.stats.frames_v1 == 2
    # with pymavlink's table, the same frame is CRC-checked, and a corrupted one rejected
    p2 = FrameParser(extra_messages=codec.pymavlink_crc_table())
    f = p2.feed(att)[0]
    assert f.crc_checked and f.msg is None
    assert p2.feed(att[:-1] + bytes([att[-1] ^ 1])) == [] and p2.stats.bad_crc == 1
    assert FrameParser(pass_unknown=False).feed(att) == []


def test_signed_frames():
    mav = pym()
    mav.signing.secret_key = bytes(range(32))
    mav.signing.sign_outgoing = True
    mav.signing.timestamp = 1
    signed = mav.hil_sensor_encode(1, *([0.25] * 13), 0x3F, 0).pack(mav)
    assert signed[2] & 1 and len(signed) == 10 + signed[1] + 2 + 13
    p = FrameParser()
    out = p.feed(signed)
    assert len(out) == 1 and out[0].signed and out[0].raw == signed and out[0].msg.zgyro == 0.25
    assert p.stats.signed == 1
    # signature block missing (CRC good): bad layout, not a frame
    assert p.feed(signed[:-13]) == [] and p.stats.bad_layout == 1
    # unknown incompat flags: bad layout (even with room for a signature block behind)
    for k, flags in enumerate((0x02, 0x03, 0x80)):
        weird = codec.encode_frame(0, b"\x01\x02", incompat_flags=flags) + bytes(13)
        assert p.feed(weird) == [] and p.stats.bad_layout == 2 + k
    assert p.stats.frames == 1


def test_stream_mode_reassembles_any_chunking():
    enc = Encoder(SYS, COMP)
    frames = _sample_frames(enc) * 3
    stream = b"".join(b"\x00" * (i % 3) + f for i, f in enumerate(frames))
    rng = random.Random(11)
    for _ in range(5):
        p = FrameParser(stream=True)
        got, i = [], 0
        while i < len(stream):
            k = rng.randint(1, 60)
            got += p.feed(stream[i:i + k])
            i += k
        assert [f.raw for f in got] == frames
        assert p.stats.bytes_in == p.stats.frame_bytes + p.stats.garbage_bytes + p.pending_bytes
    p = FrameParser(stream=True)
    assert p.feed(frames[0][:30]) == [] and p.pending_bytes == 30
    p.flush()
    assert p.pending_bytes == 0 and p.stats.truncated == 1


def test_sequence_gaps_counted():
    enc = Encoder(SYS, COMP)
    p = FrameParser()
    for k in range(10):
        f = enc.heartbeat(2, 12, 0, 0, 4)
        if k not in (3, 4, 7):
            p.feed(f)
    assert p.stats.seq_lost == 3 and p.stats.frames == 7


def test_fuzz_never_raises():
    rng = random.Random(1234)
    enc = Encoder(SYS, COMP)
    valid = _sample_frames(enc)
    for p in (FrameParser(), FrameParser(stream=True),
              FrameParser(extra_messages=codec.pymavlink_crc_table(), pass_unknown=False)):
        found = 0
        for it in range(1500):
            kind = it % 4
            if kind == 0:   # random bytes, magic-rich
                n = rng.randint(0, 300)
                data = bytes(rng.choice((0xFD, 0xFE, rng.randrange(256))) for _ in range(n))
            else:           # mutated valid frames
                data = bytearray(b"".join(rng.sample(valid, rng.randint(1, 3))))
                for _ in range(rng.randint(1, 4)):
                    op = rng.randrange(4)
                    pos = rng.randrange(len(data)) if data else 0
                    if op == 0 and data:
                        data[pos] ^= 1 << rng.randrange(8)
                    elif op == 1:
                        del data[pos:pos + rng.randint(1, 20)]
                    elif op == 2:
                        data[pos:pos] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 10)))
                    elif data:
                        data[pos] = rng.choice((0xFD, 0xFE, 0, 255))
                data = bytes(data)
            for f in p.feed(data):
                found += 1
                assert f.raw[0] in (0xFD, 0xFE)
                if f.crc_checked and f.msg is not None:
                    assert type(f.msg) is codec.RECORDS[f.msgid]
            st = p.stats
            assert st.bytes_in == st.frame_bytes + st.garbage_bytes + p.pending_bytes
        assert found > 100
        assert p.stats.bad_crc > 0 and p.stats.garbage_bytes > 0
    for junk in (None, 5, "text", [1, 2], b"", bytearray(b"\xfd" * 300), memoryview(valid[0])):
        FrameParser().feed(junk)


# --------------------------------------------------------------------------------------------
# transport
# --------------------------------------------------------------------------------------------


def test_udp_link_pair_and_reply_to_source():
    enc = Encoder(SYS, COMP)
    dgram = enc.hil_sensor(1, *([0.0] * 13), 0x3F) + enc.odometry(
        1, 1, 8, 0, 0, 0, (1, 0, 0, 0), 0, 0, 0, 0, 0, 0)
    with UdpLink(("127.0.0.1", 0)) as ap, UdpLink(("127.0.0.1", 0), remote=None) as other:
        assert ap.send(b"nowhere") is False and ap.stats.dropped == 1  # no peer yet (PX4 -u)
        assert not ap.wait_connected()
        with UdpLink(("127.0.0.1", 0), remote=ap.local_address) as plant:
            assert ap.recv(0.0) is None
            t0 = time.monotonic()
            assert ap.recv(0.02) is None and time.monotonic() - t0 >= 0.015
            assert plant.send(dgram)
            got = ap.recv(1.0)
            assert got == dgram and ap.peer == plant.local_address
            assert [f.msgid for f in FrameParser().feed(got)] == [MSG_ID_HIL_SENSOR, MSG_ID_ODOMETRY]
            reply = Encoder(1, 1).hil_actuator_controls(1, (0.5,) * 4, 129, 1)
            assert ap.send(reply) and plant.recv(1.0) == reply
            for k in range(50):
                plant.send(bytes([k]) * 10)
            assert [ap.recv(1.0) for _ in range(50)] == [bytes([k]) * 10 for k in range(50)]
            # replies follow the most recent source
            other_link = UdpLink(("127.0.0.1", 0), remote=ap.local_address)
            with other_link:
                other_link.send(b"from other")
                assert ap.recv(1.0) == b"from other" and ap.peer == other_link.local_address
                ap.send(b"to other")
                assert other_link.recv(1.0) == b"to other" and plant.recv(0.01) is None
            assert plant.stats.sent == 51 and plant.stats.received == 1
            assert ap.stats.received == 52 and ap.stats.bytes_received == len(dgram) + 500 + 10
            assert ap.stats.bytes == ap.stats.bytes_sent + ap.stats.bytes_received
    assert ap.recv(0.0) is None  # closed: no exception


def test_udp_link_with_a_peer_its_owner_chooses():
    """follow_source=False (the plant's end): a datagram does not re-target the replies; only `peer` does."""
    with UdpLink(("127.0.0.1", 0), follow_source=False) as sim, \
            UdpLink(("127.0.0.1", 0), remote=None) as ap, UdpLink(("127.0.0.1", 0), remote=None) as stray:
        assert sim.stream is False and sim.describe == f"udp 127.0.0.1:{sim.local_address[1]}"
        assert sim.send(b"sample 0") is False and sim.stats.dropped == 1     # no peer chosen yet
        ap.peer = sim.local_address
        assert ap.send(b"kick") and sim.recv(1.0) == b"kick"
        assert sim.last_source == ap.local_address and sim.peer is None      # heard, not followed
        sim.peer = sim.last_source
        stray.peer = sim.local_address
        assert stray.send(b"garbage") and sim.recv(1.0) == b"garbage"
        assert sim.last_source == stray.local_address and sim.peer == ap.local_address
        assert sim.send(b"sample 1") and ap.recv(1.0) == b"sample 1" and stray.recv(0.05) is None


def test_tcp_link_pair_stream_framing():
    port = free_port("tcp")
    with TcpLink(("127.0.0.1", port), listen=True) as sim:
        assert not sim.connected and sim.send(b"x") is False and sim.recv(0.01) is None
        with TcpLink(("127.0.0.1", port), listen=False, connect_timeout_s=2.0) as px4:
            assert sim.wait_connected(1.0)
            enc = Encoder(SYS, COMP)
            frames = [enc.hil_sensor(k, *([0.1 * k] * 13), 0x1FFF) for k in range(100)]
            for f in frames:
                assert sim.send(f)
            parser, got = FrameParser(stream=True), []
            while len(got) < 100:
                chunk = px4.recv(1.0)
                assert chunk is not None
                got += parser.feed(chunk)
            assert [f.raw for f in got] == frames and parser.stats.bad_crc == 0
            act = Encoder(1, 1).hil_actuator_controls(5, (0.2,) * 4, 129, 1)
            assert px4.send(act)
            rx = FrameParser(stream=True).feed(sim.recv(1.0))
            assert rx[0].msg.time_usec == 5
            assert px4.stats.received >= 1 and sim.stats.sent == 100
        # the client closed: the server notices, and accepts the next client
        assert sim.recv(1.0) is None and sim.peer_closed and not sim.connected
        with TcpLink(("127.0.0.1", port), listen=False) as px4b:
            px4b.send(b"again")
            assert sim.recv(1.0) == b"again"


def test_tcp_client_times_out_without_server():
    port = free_port("tcp")
    t0 = time.monotonic()
    with pytest.raises(TimeoutError):
        TcpLink(("127.0.0.1", port), listen=False, connect_timeout_s=0.05)
    assert time.monotonic() - t0 < 5.0


def test_zenoh_link_pair_exchanges_100_messages():
    ep = f"tcp/127.0.0.1:{free_port('tcp')}"
    with ZenohLink(1, "plant", ep, listen=True) as plant, \
            ZenohLink(1, "autopilot", ep, listen=False) as ap:
        assert plant.pub_key == "quav/1/hil/sensor" and plant.sub_key == "quav/1/hil/actuator"
        assert ap.pub_key == "quav/1/hil/actuator" and ap.sub_key == "quav/1/hil/sensor"
        assert plant.wait_connected(5.0) and ap.wait_connected(5.0)
        enc_p, enc_a = Encoder(1, 200), Encoder(1, 1)
        pp, pa = FrameParser(), FrameParser()
        for k in range(100):
            assert plant.send(enc_p.hil_sensor(k, *([0.0] * 13), 0x3F) +
                              enc_p.odometry(k, 1, 8, 0, 0, -k, (1, 0, 0, 0), 0, 0, 0, 0, 0, 0))
            frames = pa.feed(ap.recv(2.0))
            assert [f.msg.time_usec for f in frames] == [k, k]
            assert ap.send(enc_a.hil_actuator_controls(k, (0.5,) * 4, 129, 1))
            assert pp.feed(plant.recv(2.0))[0].msg.time_usec == k
        assert plant.stats.sent == 100 and plant.stats.received == 100 == ap.stats.received
        assert pa.stats.seq_lost == 0 and pp.stats.seq_lost == 0
        t0 = time.monotonic()
        assert plant.recv(0.03) is None and ap.recv(0.0) is None
        assert 0.02 <= time.monotonic() - t0 < 5.0   # generous: only "it does time out"
        ap.send(b"after timeout")
        assert plant.recv(1.0) == b"after timeout"  # the wake-up sample is never returned


def test_zenoh_pair_without_low_latency_transport():
    ep = f"tcp/127.0.0.1:{free_port('tcp')}"
    with ZenohLink(3, "autopilot", ep, listen=True, low_latency=False) as ap, \
            ZenohLink(3, "plant", ep, listen=False, low_latency=False) as plant:
        assert ap.pub_key == "quav/3/hil/actuator" and plant.wait_connected(5.0)
        for k in range(20):
            plant.send(bytes([k]) * 50)
            assert ap.recv(2.0) == bytes([k]) * 50
            ap.send(bytes([k]))
            assert plant.recv(2.0) == bytes([k])


@pytest.mark.parametrize("host", ["0.0.0.0", "8.8.8.8", "192.168.1.10", "example.com", "", "::"])
def test_non_loopback_addresses_refused(host):
    with pytest.raises(ValueError, match="loopback"):
        check_loopback(host)
    with pytest.raises(ValueError):
        UdpLink((host, 0))
    with pytest.raises(ValueError):
        UdpLink(("127.0.0.1", 0), remote=(host, 14540))
    with pytest.raises(ValueError):
        TcpLink((host, 4560), listen=True)
    with pytest.raises(ValueError):
        ZenohLink(1, "plant", f"tcp/{host}:7447", listen=True)


def test_loopback_forms_accepted():
    assert check_loopback("localhost") == "127.0.0.1"
    assert check_loopback("127.0.0.5") == "127.0.0.5" and check_loopback("::1") == "::1"
    with pytest.raises(ValueError):
        ZenohLink(1, "gcs", "tcp/127.0.0.1:7447", listen=True)
    with pytest.raises(ValueError):
        ZenohLink(1, "plant", "127.0.0.1:7447", listen=True)   # locator needs a protocol


def test_integer_fields_clamp_nan_inf_and_out_of_range():
    import math
    from quav_wire.ints import INT16, INT64, UINT64, boot_ms, clamp_int, time_ns, time_us
    assert [clamp_int(v, *INT16) for v in (math.nan, math.inf, -math.inf, 1e300, 2.5, -40000)] == \
        [0, 32767, -32768, 32767, 2, -32768]
    assert clamp_int(math.nan, 1, 5) == 1
    assert time_us(1.5) == 1_500_000 and time_us(1e300) == UINT64[1] and time_us(-1.0) == 0
    assert time_ns(9.3e9) == INT64[1] and time_ns(2.5) == 2_500_000_000
    assert boot_ms(1.0019) == 1001 and boot_ms(2 ** 32 / 1000 + 0.005) == 5 and boot_ms(math.inf) == 0xFFFFFFFF
