"""MAVLink frame parser for datagrams and byte streams. Never raises on any input.

    parser = FrameParser()                  # datagram mode: each feed() is one whole datagram
    for f in parser.feed(datagram):         # -> list[Frame], in arrival order
        if f.msgid == MSG_ID_HIL_SENSOR: use(f.msg)     # decoded record (or None if not decodable)

Accepts MAVLink 2 (0xFD) and MAVLink 1 (0xFE) frames. Bytes before a magic byte are skipped
(`garbage_bytes`). A candidate frame is rejected, and scanning resumes one byte after its magic, if:
  * its incompat_flags has a bit other than SIGNED (`bad_layout`),
  * it is signed but the 13-byte signature block is missing while the CRC is good (`bad_layout`),
  * a known message has an impossible length (`bad_length`): MAVLink 2 1..full length, MAVLink 1
    base..full length,
  * the CRC (with CRC_EXTRA) does not match (`bad_crc`),
  * it runs past the end of a datagram (`truncated`).
Frames of message ids without a CRC_EXTRA entry pass through with `crc_checked=False`
(`unknown_msgid`): `Frame.raw` can be handed to pymavlink. Pass `extra_messages=
codec.pymavlink_crc_table()` to CRC-check everything pymavlink knows. Signatures are not verified
(`Frame.signed` is set and `raw` keeps the signature block).

In stream mode (TCP, serial) an incomplete frame at the end of the input is kept and completed by
the next feed(); `flush()` discards such a tail (counted `truncated`). Rejected bytes (including
the magic byte of a rejected candidate) all count in `garbage_bytes`, so
bytes_in == frame_bytes + garbage_bytes + pending_bytes holds at all times.
"""
from __future__ import annotations

import re
import struct
from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

from . import codec as _codec

try:
    from fastcrc.crc16 import mcrf4xx as _crc
except Exception:  # pragma: no cover
    _crc = _codec.crc16_mcrf4xx_py


class Frame(NamedTuple):
    msgid: int
    sysid: int
    compid: int
    seq: int
    payload: bytes        # as received (MAVLink 2: possibly truncated; decoders zero-extend)
    version: int          # 2 or 1
    crc_checked: bool     # False only for message ids without a CRC_EXTRA entry
    signed: bool          # signature block present (not verified)
    msg: Any              # decoded record for this codec's messages (if decoding on), else None
    raw: bytes            # the whole frame, e.g. for pymavlink's parse_buffer/decode


class ParserStats:
    """Counters of a FrameParser (plain ints; `as_dict()` for logging).

    frames / frame_bytes: frames found (including unknown-id frames dropped by pass_unknown=False)
    frames_v1: of which MAVLink 1;  signed: of which carried a (not verified) signature block
    bytes_in: bytes fed;  garbage_bytes: bytes skipped (outside frames, or of rejected candidates)
    bad_crc, bad_length, bad_layout, truncated: rejected candidates, by reason
    unknown_msgid: frames passed through without a CRC check (no CRC_EXTRA known)
    seq_lost: frames missing from per-(sysid, compid) sequence numbers (gaps < 128 only)
    decode_errors: internal errors swallowed (expected 0)
    """

    __slots__ = ("frames", "frames_v1", "frame_bytes", "bytes_in", "bad_crc", "truncated",
                 "garbage_bytes", "unknown_msgid", "bad_length", "bad_layout", "signed",
                 "seq_lost", "decode_errors")

    def __init__(self) -> None:
        for name in self.__slots__:
            setattr(self, name, 0)

    def as_dict(self) -> dict[str, int]:
        return {name: getattr(self, name) for name in self.__slots__}

    def __repr__(self) -> str:
        return "ParserStats(" + ", ".join(f"{k}={v}" for k, v in self.as_dict().items()) + ")"


_MAGIC_RE = re.compile(b"[\xfd\xfe]")
_H2 = struct.Struct("<BBBBBBHB")   # after magic: len incompat compat seq sysid compid msgid_lo msgid_hi
_H1 = struct.Struct("<BBBBB")      # after magic: len seq sysid compid msgid
_U16 = struct.Struct("<H")
_EXTRA_BYTE = tuple(bytes((i,)) for i in range(256))
_MAX_FRAME = 10 + 255 + 2 + 13


class FrameParser:
    """Splits bytes into MAVLink frames; see the module docstring.

    Args:
        stream: False (default) = each feed() is one complete datagram (a partial frame at its end
            is dropped as truncated); True = a byte stream (partial frames carried over).
        decode: decode this codec's messages into `Frame.msg` (records of quav_wire.codec).
        extra_messages: more {msgid: (crc_extra, min_len, max_len)} to CRC-check (e.g.
            `codec.pymavlink_crc_table()`); their frames come out with msg=None.
        pass_unknown: yield frames of unknown message ids (crc unchecked); False drops them
            (still counted in unknown_msgid).
    """

    def __init__(self, *, stream: bool = False, decode: bool = True,
                 extra_messages: Mapping[int, tuple[int, int, int]] | None = None,
                 pass_unknown: bool = True) -> None:
        self.stream = stream
        self.pass_unknown = pass_unknown
        self.stats = ParserStats()
        table: dict[int, tuple[bytes, int, int, Callable[[bytes], Any] | None]] = {}
        if extra_messages:
            for mid, (extra, lo, hi) in extra_messages.items():
                table[int(mid)] = (_EXTRA_BYTE[extra & 0xFF], lo, hi, None)
        for mid, lay in _codec.LAYOUTS.items():
            table[mid] = (_EXTRA_BYTE[lay.crc_extra], lay.base_len, lay.max_len,
                          _codec.DECODERS[mid] if decode else None)
        self._table = table
        self._pending = b""
        self._last_seq: dict[int, int] = {}

    @property
    def pending_bytes(self) -> int:
        return len(self._pending)

    def reset(self) -> None:
        """Forget a carried-over partial frame (its bytes count as garbage) and the sequence
        history, e.g. after a TCP reconnect."""
        self.stats.garbage_bytes += len(self._pending)
        self._pending = b""
        self._last_seq.clear()

    def flush(self) -> None:
        """Stream mode: give up on a carried-over partial frame (counted truncated + garbage)."""
        if self._pending:
            self.stats.truncated += 1
            self.stats.garbage_bytes += len(self._pending)
            self._pending = b""

    def feed(self, data: bytes | bytearray | memoryview) -> list[Frame]:
        """All complete frames in `data` (plus a carried-over tail in stream mode)."""
        if type(data) is not bytes:
            if not isinstance(data, (bytes, bytearray, memoryview)):
                return []
            try:
                data = bytes(data)
            except Exception:
                return []
        st = self.stats
        st.bytes_in += len(data)
        if self._pending:
            buf = self._pending + data
            self._pending = b""
        else:
            buf = data
        out: list[Frame] = []
        try:
            self._parse(buf, st, out)
        except Exception:  # pragma: no cover - defensive: a bug here must not kill the link
            st.decode_errors += 1
        return out

    def _parse(self, buf: bytes, st: ParserStats, out: list[Frame]) -> None:
        n = len(buf)
        i = 0
        table = self._table
        stream = self.stream
        last_seq = self._last_seq
        h2 = _H2.unpack_from
        h1 = _H1.unpack_from
        u16 = _U16.unpack_from
        crc = _crc
        append = out.append
        tnew = tuple.__new__
        nframes = nbytes = 0
        while i < n:
            stx = buf[i]
            if stx == 0xFD:
                if n - i < 12:
                    if stream:
                        break
                    st.truncated += 1
                    st.garbage_bytes += 1
                    i += 1
                    continue
                plen, incompat, _compat, seq, sysid, compid, mlo, mhi = h2(buf, i + 1)
                if incompat & 0xFE:
                    st.bad_layout += 1
                    st.garbage_bytes += 1
                    i += 1
                    continue
                end = i + 12 + plen          # end of CRC
                fend = end + 13 if incompat else end
                msgid = mlo | (mhi << 16)
                info = table.get(msgid)
                if fend > n:
                    if stream:
                        break
                    if (incompat and end <= n and info is not None
                            and crc(info[0], crc(buf[i + 1:end - 2])) == u16(buf, end - 2)[0]):
                        st.bad_layout += 1   # signed, CRC good, signature block missing
                    else:
                        st.truncated += 1
                    st.garbage_bytes += 1
                    i += 1
                    continue
                if info is None:
                    checked = False
                    st.unknown_msgid += 1
                else:
                    checked = True
                    if plen < 1 or plen > info[2]:
                        st.bad_length += 1
                        st.garbage_bytes += 1
                        i += 1
                        continue
                    if crc(info[0], crc(buf[i + 1:end - 2])) != u16(buf, end - 2)[0]:
                        st.bad_crc += 1
                        st.garbage_bytes += 1
                        i += 1
                        continue
                payload = buf[i + 10:end - 2]
                version = 2
            elif stx == 0xFE:
                if n - i < 8:
                    if stream:
                        break
                    st.truncated += 1
                    st.garbage_bytes += 1
                    i += 1
                    continue
                plen, seq, sysid, compid, msgid = h1(buf, i + 1)
                end = fend = i + 8 + plen
                incompat = 0
                info = table.get(msgid)
                if fend > n:
                    if stream:
                        break
                    st.truncated += 1
                    st.garbage_bytes += 1
                    i += 1
                    continue
                if info is None:
                    checked = False
                    st.unknown_msgid += 1
                else:
                    checked = True
                    if plen < info[1] or plen > info[2]:
                        st.bad_length += 1
                        st.garbage_bytes += 1
                        i += 1
                        continue
                    if crc(info[0], crc(buf[i + 1:end - 2])) != u16(buf, end - 2)[0]:
                        st.bad_crc += 1
                        st.garbage_bytes += 1
                        i += 1
                        continue
                payload = buf[i + 6:end - 2]
                version = 1
            else:
                m = _MAGIC_RE.search(buf, i)
                j = n if m is None else m.start()
                st.garbage_bytes += j - i
                i = j
                continue
            # accepted frame buf[i:fend]
            key = (sysid << 8) | compid
            prev = last_seq.get(key, -1)
            if prev >= 0 and seq != ((prev + 1) & 0xFF):
                gap = (seq - prev - 1) & 0xFF
                if gap < 128:
                    st.seq_lost += gap
            last_seq[key] = seq
            nframes += 1
            nbytes += fend - i
            if version == 1:
                st.frames_v1 += 1
            if incompat:
                st.signed += 1
            msg = None
            if checked:
                dec = info[3]
                if dec is not None:
                    try:
                        msg = dec(payload)
                    except Exception:  # pragma: no cover - decoders accept any length
                        st.decode_errors += 1
            elif not self.pass_unknown:
                i = fend
                continue
            append(tnew(Frame, (msgid, sysid, compid, seq, payload, version, checked,
                                incompat == 1, msg, buf[i:fend])))
            i = fend
        st.frames += nframes
        st.frame_bytes += nbytes
        if i < n:  # stream mode: keep the incomplete tail (at most one maximal frame long)
            tail = buf[i:]
            if len(tail) > _MAX_FRAME:  # cannot happen (a candidate is at most _MAX_FRAME)
                st.garbage_bytes += len(tail) - _MAX_FRAME  # pragma: no cover
                tail = tail[-_MAX_FRAME:]  # pragma: no cover
            self._pending = tail
