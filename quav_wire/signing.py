"""MAVLink 2 message signing, sans-IO: sign frames, verify them with the spec's replay rules, count.

The spec (https://mavlink.io/en/guide/message_signing.html): a signed frame has incompat flag 0x01 and
13 more bytes after the CRC: link id (1), timestamp (6, little-endian, 10 us units since 2015-01-01 GMT)
and the signature, the first 6 bytes of sha256(key + header + payload + crc + link id + timestamp).
Timestamps are checked per stream (sysid, compid, link id): a frame is accepted only if its timestamp is
newer than the last accepted of its stream; the first frame of a new stream only if it is at most one
minute behind our own timestamp. Our timestamp is the newest of what we sent (+1 per frame) and what we
accepted. The spec has no "too far ahead" rule and neither has this module: only a key holder can sign,
and refusing a GCS whose clock is ahead would lock it out.

Unlike pymavlink's `MAVLink.check_signature` the signature is checked before a stream's timestamp is
moved: a frame with a forged signature cannot push a stream's timestamp forward and lock its owner out.

`LinkSigning` is the state of one link (key, our timestamp, the streams, the counters); it reads no
clock: the caller sets `now` (vehicle time [s]) and `epoch` (our timestamp at vehicle time 0).
"""
from __future__ import annotations

import hashlib
import re
import struct
from collections.abc import Iterable, Mapping

from . import codec as _codec

try:
    from fastcrc.crc16 import mcrf4xx as _crc
except Exception:  # pragma: no cover
    _crc = _codec.crc16_mcrf4xx_py

SIGNED = 0x01                  # incompat flag of a signed frame
SIGNATURE_LEN = 13             # link id + timestamp + signature
KEY_LEN = 32
EPOCH_2015_S = 1420070400      # 2015-01-01T00:00:00Z as Unix time
TICKS_PER_S = 100_000          # the timestamp counts 10 us
NEW_STREAM_WINDOW = 60 * TICKS_PER_S   # a new stream may be at most one minute behind us
MAX_TIMESTAMP = (1 << 48) - 1
MAX_STREAMS = 256              # replay state kept for at most this many streams (only key holders make one)
MSG_ID_RADIO_STATUS = 109
#: Accepted unsigned once a key is set: ArduPilot's list (libraries/GCS_MAVLink/GCS_Signing.cpp,
#: accept_list: RADIO_STATUS and RADIO; RADIO, id 166, is not in the common dialect this vehicle speaks).
#: A radio modem injects RADIO_STATUS and cannot sign. PX4 (src/modules/mavlink/mavlink_sign_control.cpp)
#: lets RADIO_STATUS, ADSB_VEHICLE and COLLISION through in older releases, HEARTBEAT and RADIO_STATUS in
#: newer ones: an unsigned HEARTBEAT would make a telemetry peer here, so we keep to ArduPilot's list.
ACCEPT_UNSIGNED = frozenset({MSG_ID_RADIO_STATUS})

_TS = struct.Struct("<Q")
_U16 = struct.Struct("<H")
_BYTE = tuple(bytes((i,)) for i in range(256))
_HEX_KEY = re.compile(r"[0-9a-fA-F]{64}")

#: Why a frame was refused (the keys of `LinkSigning.refused`).
REASONS = ("unsigned", "bad_signature", "replay", "old_stream", "mavlink1")


class SigningKeyError(ValueError):
    """A key text that gives no key."""


def key_from_text(text: str) -> bytes:
    """The 32-byte key a key file's text means: exactly 64 hex digits are the key itself; any other
    (non-empty, first line, surrounding blanks stripped) text is a passphrase, hashed as MAVProxy's
    `signing key <passphrase>` does (sha256 of its ASCII bytes), so both ends can share one file."""
    line = text.strip().splitlines()[0].strip() if text.strip() else ""
    if not line:
        raise SigningKeyError("the key file is empty (64 hex digits, or a passphrase)")
    if _HEX_KEY.fullmatch(line):
        return bytes.fromhex(line)
    try:
        raw = line.encode("ascii")
    except UnicodeEncodeError:
        raise SigningKeyError("a passphrase must be ASCII (as MAVProxy's signing module takes it)") from None
    return hashlib.sha256(raw).digest()


def timestamp_of_unix(unix_s: float) -> int:
    """A signing timestamp (10 us since 2015-01-01) from Unix time [s] (0 before 2015)."""
    return max(0, int((unix_s - EPOCH_2015_S) * TICKS_PER_S))


def signature(key: bytes, signed_part: bytes | bytearray) -> bytes:
    """The 6-byte signature of `signed_part` (the frame from its magic byte to the timestamp)."""
    return hashlib.sha256(key + signed_part).digest()[:6]


def sign_frame(frame: bytes, key: bytes, link_id: int, timestamp: int, crc_extra: int) -> bytes:
    """An unsigned MAVLink 2 frame, signed: SIGNED flag set, CRC redone (the flag is in the CRC), the
    link id, timestamp and signature appended."""
    head = b"%c%c%c" % (frame[0], frame[1], frame[2] | SIGNED) + frame[3:-2]
    body = (head + _U16.pack(_crc(_BYTE[crc_extra & 0xFF], _crc(head[1:]))) + _BYTE[link_id & 0xFF]
            + _TS.pack(timestamp & MAX_TIMESTAMP)[:6])
    return body + hashlib.sha256(key + body).digest()[:6]


def frame_timestamp(raw: bytes) -> int:
    """The timestamp of a signed frame (its last 13 bytes are the signature block)."""
    return int.from_bytes(raw[-12:-6], "little")


class LinkSigning:
    """Signing state of one link. key None: signing off (nothing checked, nothing signed).

    crc_extras: msgid -> CRC_EXTRA of every message this link sends (to redo the CRC when signing).
    accept_unsigned: message ids let through unsigned once a key is set (default ACCEPT_UNSIGNED).
    epoch: our timestamp at vehicle time 0; now: vehicle time [s], set by the caller.
    """

    def __init__(self, key: bytes | None = None, *, link_id: int = 0, crc_extras: Mapping[int, int] | None = None,
                 accept_unsigned: Iterable[int] = ACCEPT_UNSIGNED, epoch: int = 0) -> None:
        self.link_id = link_id & 0xFF
        self.crc_extras = dict(crc_extras or {})
        self.accept_unsigned = frozenset(accept_unsigned)
        self.epoch = int(epoch)
        self.now = 0.0
        self.timestamp = 0                  # the newest timestamp we sent or accepted
        self.streams: dict[tuple[int, int, int], int] = {}
        self.key: bytes | None = None
        self.accepted = self.unsigned_allowed = self.signed_out = self.keys_set = 0
        self.refused = dict.fromkeys(REASONS, 0)
        self.set_key(key)

    def __repr__(self) -> str:               # never the key
        return f"LinkSigning(on={self.key is not None}, link_id={self.link_id})"

    def set_key(self, key: bytes | None, timestamp: int = 0) -> bool:
        """Use `key` from now on (None, or all zero with timestamp 0: signing off, as ArduPilot's and
        PX4's SETUP_SIGNING take it); our timestamp moves up to `timestamp`. True if signing is on."""
        if key is not None:
            key = bytes(key)
            if len(key) != KEY_LEN:
                raise SigningKeyError(f"a signing key is {KEY_LEN} bytes, not {len(key)}")
            if timestamp == 0 and not any(key):
                key = None
        if key != self.key:
            self.streams.clear()
        self.key = key
        self.timestamp = max(self.timestamp, min(int(timestamp), MAX_TIMESTAMP))
        self.keys_set += 1
        return key is not None

    @property
    def stats(self) -> dict:
        """Counters (JSON-able; never the key)."""
        return {"on": self.key is not None, "accepted": self.accepted, "unsigned_allowed": self.unsigned_allowed,
                "refused": dict(self.refused), "refused_total": sum(self.refused.values()),
                "signed_out": self.signed_out, "streams": len(self.streams), "keys_set": self.keys_set}

    # ------------------------------------------------------------------ receive

    def check(self, raw: bytes, msgid: int, sysid: int, compid: int, version: int = 2) -> str | None:
        """Why a received frame (CRC-checked, `raw` whole) is refused, or None if it may pass; counted.
        Call only with a key set."""
        key = self.key
        if version != 2 or not raw[2] & SIGNED:
            if msgid in self.accept_unsigned:
                self.unsigned_allowed += 1
                return None
            return self._refuse("mavlink1" if version != 2 else "unsigned")
        if len(raw) < 12 + SIGNATURE_LEN or signature(key, raw[:-6]) != raw[-6:]:
            return self._refuse("bad_signature")
        ts = frame_timestamp(raw)
        stream = (sysid, compid, raw[-13])
        last = self.streams.get(stream)
        if last is not None:
            if ts <= last:
                return self._refuse("replay")
        elif ts + NEW_STREAM_WINDOW < self.local_timestamp():
            return self._refuse("old_stream")
        elif len(self.streams) >= MAX_STREAMS:
            self.streams.pop(next(iter(self.streams)))
        self.streams[stream] = ts
        if ts > self.timestamp:
            self.timestamp = ts
        self.accepted += 1
        return None

    def _refuse(self, reason: str) -> str:
        self.refused[reason] += 1
        return reason

    # ------------------------------------------------------------------ send

    def local_timestamp(self) -> int:
        """Our clock in signing units: the epoch plus vehicle time, never behind what we sent or accepted."""
        return max(self.timestamp, self.epoch + int(self.now * TICKS_PER_S))

    def sign(self, frame: bytes) -> bytes:
        """One outgoing unsigned MAVLink 2 frame, signed with the next timestamp (call with a key set).
        A frame of a message without a known CRC_EXTRA goes out as it is (counted nowhere: we send none)."""
        extra = self.crc_extras.get(frame[7] | (frame[8] << 8) | (frame[9] << 16))
        if extra is None or frame[0] != 0xFD:
            return frame
        ts = max(self.timestamp + 1, self.epoch + int(self.now * TICKS_PER_S))
        self.timestamp = ts
        self.signed_out += 1
        return sign_frame(frame, self.key, self.link_id, ts, extra)


def crc_extras(dialect: str = "common") -> dict[int, int]:
    """msgid -> CRC_EXTRA of every message of a pymavlink dialect."""
    return {mid: extra for mid, (extra, _lo, _hi) in _codec.pymavlink_crc_table(dialect).items()}
