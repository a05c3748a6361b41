"""MAVLink 2 signing core (quav_wire/signing.py): round trip, tampering, replay, pymavlink interop."""
from __future__ import annotations

import hashlib
import os

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from quav_wire import signing as sg  # noqa: E402
from quav_wire.codec import pymavlink_crc_table  # noqa: E402
from quav_wire.framing import FrameParser  # noqa: E402

KEY = bytes(range(32))
EXTRAS = sg.crc_extras()
T0 = sg.timestamp_of_unix(1.8e9)


def _unsigned(sysid=255, compid=190, seq=0) -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.seq = seq
    return mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(mav)


def _signer(**kw) -> sg.LinkSigning:
    s = sg.LinkSigning(KEY, crc_extras=EXTRAS, epoch=T0, **kw)
    return s


def _check(s: sg.LinkSigning, raw: bytes):
    frames = FrameParser(decode=False, extra_messages=pymavlink_crc_table()).feed(raw)
    assert len(frames) == 1, "the frame must stay CRC-valid"
    f = frames[0]
    return s.check(f.raw, f.msgid, f.sysid, f.compid, f.version)


def test_round_trip_sets_the_flag_keeps_the_crc_valid_and_verifies():
    tx, rx = _signer(link_id=3), _signer()
    raw = tx.sign(_unsigned())
    assert raw[2] & sg.SIGNED and len(raw) == len(_unsigned()) + sg.SIGNATURE_LEN
    assert raw[-13] == 3 and sg.frame_timestamp(raw) == T0
    assert _check(rx, raw) is None
    assert rx.accepted == 1 and rx.streams == {(255, 190, 3): sg.frame_timestamp(raw)}


def test_outgoing_timestamps_follow_vehicle_time_and_always_increase():
    tx = _signer()
    a = sg.frame_timestamp(tx.sign(_unsigned()))
    b = sg.frame_timestamp(tx.sign(_unsigned()))        # same vehicle time: +1
    tx.now = 2.0
    c = sg.frame_timestamp(tx.sign(_unsigned()))
    assert a == T0 and b == T0 + 1 and c == T0 + 2 * sg.TICKS_PER_S
    tx.check(_signer_at(T0 + 10**9).sign(_unsigned(sysid=7)), 76, 7, 190)   # a GCS far ahead of us
    assert sg.frame_timestamp(tx.sign(_unsigned())) == T0 + 10**9 + 1    # never behind what we accepted


def _signer_at(epoch: int) -> sg.LinkSigning:
    return sg.LinkSigning(KEY, crc_extras=EXTRAS, epoch=epoch)


@pytest.mark.parametrize("where", ["payload", "signature", "timestamp", "link_id"])
def test_a_flipped_bit_is_a_bad_signature(where):
    raw = bytearray(_signer().sign(_unsigned()))
    n = len(raw)
    index = {"payload": 12, "signature": n - 1, "timestamp": n - 10, "link_id": n - 13}[where]
    raw[index] ^= 0x04
    rx = _signer()
    if where == "payload":       # a payload flip breaks the CRC first: the parser drops it
        frames = FrameParser(decode=False, extra_messages=pymavlink_crc_table()).feed(bytes(raw))
        assert frames == []
        return
    assert _check(rx, bytes(raw)) == "bad_signature"
    assert rx.refused["bad_signature"] == 1 and rx.accepted == 0 and rx.streams == {}


def test_payload_changed_with_a_recomputed_crc_is_a_bad_signature():
    signed = _signer().sign(_unsigned())
    body = bytearray(signed[:-13])
    body[12] ^= 0x04
    forged = sg.sign_frame(bytes(body[:-2]) + b"\0\0", KEY, 0, 0, EXTRAS[76])   # a valid CRC...
    forged = forged[:-13] + signed[-13:]                                       # ...with the old signature
    rx = _signer()
    assert _check(rx, forged) == "bad_signature"


def test_wrong_key_unsigned_and_mavlink1_are_refused_radio_status_passes_unsigned():
    rx = _signer()
    other = sg.LinkSigning(bytes(32 * [7]), crc_extras=EXTRAS, epoch=T0)
    assert _check(rx, other.sign(_unsigned())) == "bad_signature"
    assert _check(rx, _unsigned()) == "unsigned"
    mav1 = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    v1 = mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(mav1, force_mavlink1=True)
    assert _check(rx, v1) == "mavlink1"
    radio = mavlink.MAVLink_radio_status_message(1, 2, 3, 4, 5, 6, 7).pack(mav1)
    assert _check(rx, radio) is None and rx.unsigned_allowed == 1
    hb = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mav1)
    assert _check(rx, hb) == "unsigned"      # an unsigned HEARTBEAT is not let through
    assert rx.refused == {"unsigned": 2, "bad_signature": 1, "replay": 0, "old_stream": 0, "mavlink1": 1}


def test_replay_and_an_old_stream_are_refused():
    tx, rx = _signer(), _signer()
    first = tx.sign(_unsigned())
    second = tx.sign(_unsigned(seq=1))
    assert _check(rx, first) is None and _check(rx, second) is None
    assert _check(rx, first) == "replay" and _check(rx, second) == "replay"
    # a new stream (another link id) more than a minute behind our timestamp
    old = _signer_at(T0 - sg.NEW_STREAM_WINDOW - 10)
    old.link_id = 5
    assert _check(rx, old.sign(_unsigned())) == "old_stream"
    recent = _signer_at(T0 - sg.NEW_STREAM_WINDOW + 10)
    recent.link_id = 6
    assert _check(rx, recent.sign(_unsigned())) is None
    assert rx.refused["replay"] == 2 and rx.refused["old_stream"] == 1 and rx.accepted == 3


def test_a_forged_frame_does_not_move_its_streams_timestamp():
    rx = _signer()
    far = bytearray(_signer_at(T0 + 10**8).sign(_unsigned()))
    far[-1] ^= 1                                    # bad signature, timestamp far ahead
    assert _check(rx, bytes(far)) == "bad_signature"
    assert _check(rx, _signer().sign(_unsigned())) is None     # the real GCS is not locked out


def test_zero_key_with_timestamp_zero_is_off_and_a_new_key_forgets_the_streams():
    s = _signer()
    _check(s, _signer().sign(_unsigned()))
    assert s.streams
    assert s.set_key(bytes(32), 0) is False and s.key is None and s.streams == {}
    assert s.set_key(bytes(32), 5) is True          # zero key with a timestamp: a (weak) key, as the spec says
    with pytest.raises(sg.SigningKeyError):
        s.set_key(b"short")
    s.set_key(KEY, 2**64 - 1)                       # a SETUP_SIGNING's uint64: kept to the 48 bits
    assert s.timestamp == sg.MAX_TIMESTAMP
    assert KEY.hex() not in repr(s) and str(KEY) not in repr(s)
    assert KEY.hex() not in str(s.stats) and str(list(KEY)) not in str(s.stats)


def test_key_text_hex_or_passphrase_as_mavproxy_derives_it():
    assert sg.key_from_text(KEY.hex() + "\n") == KEY
    assert sg.key_from_text("  secret phrase \n") == hashlib.sha256(b"secret phrase").digest()
    for bad in ("", "  \n"):
        with pytest.raises(sg.SigningKeyError):
            sg.key_from_text(bad)


def test_pymavlink_verifies_ours_and_we_verify_pymavlinks():
    # ours -> pymavlink
    rx = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    rx.signing.secret_key = KEY
    tx = _signer(link_id=2)
    for seq in range(3):
        m = rx.decode(bytearray(tx.sign(_unsigned(seq=seq))))
        assert m.get_type() == "COMMAND_LONG" and m.get_signed() and m.get_link_id() == 2
    assert rx.signing.goodsig_count == 3 and rx.signing.badsig_count == 0
    bad = bytearray(tx.sign(_unsigned(seq=4)))
    bad[-2] ^= 0x10
    with pytest.raises(mavlink.MAVError):
        rx.decode(bad)
    # pymavlink -> ours
    pm = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    pm.signing.secret_key, pm.signing.sign_outgoing = KEY, True
    pm.signing.timestamp, pm.signing.link_id = T0 + 123, 9
    ours = _signer()
    for seq in range(3):
        pm.seq = seq
        raw = mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(pm)
        assert _check(ours, raw) is None
    assert ours.accepted == 3 and ours.streams == {(255, 190, 9): T0 + 125}
    assert _check(ours, raw) == "replay"
