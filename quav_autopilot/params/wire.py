"""Parameter values bit-exact on the wire (PARAM_VALUE, PARAM_SET), for both ends of the link.

pymavlink unpacks a message's float fields into Python floats and packs them back from floats, and a
float32 whose bits form a signalling NaN comes back quieted (bit 22 set). Byte-wise INT32 parameters
and the _HASH_CHECK value travel as such bits: HOME_LON = -5000000 (-0.5 deg, west of Greenwich) is
0xFFB3B4C0, a signalling NaN, and would arrive as -805696. So the 4 value bytes are read from the
received payload and written into the sent one directly; every other field goes through pymavlink.
Both messages put param_value first in their payload.
"""
from __future__ import annotations

import struct

from pymavlink.dialects.v20 import common as mavlink

__all__ = ["value_bits", "param_value_message", "param_set_message", "float_bits", "int_bits", "bits_int"]


def float_bits(value: float) -> bytes:
    return struct.pack("<f", value)


def int_bits(value: int) -> bytes:
    """An INT32 (or UINT32 when >= 2**31) as its 4 little-endian bytes."""
    value = int(value)
    return struct.pack("<I" if value >= 2 ** 31 else "<i", value)


def bits_int(bits: bytes, unsigned: bool = False) -> int:
    return struct.unpack("<I" if unsigned else "<i", bits)[0]


def value_bits(msg) -> bytes:
    """The 4 bytes of a received PARAM_VALUE / PARAM_SET's param_value, as sent (MAVLink 2 may have
    trimmed trailing zeros off the payload: put back). Read from the frame itself (pymavlink 2.4's
    get_payload() starts 4 bytes early for MAVLink 2); a message never packed falls back to its float."""
    raw = getattr(msg, "value_raw", None)              # one of ours, not packed yet
    if raw is not None:
        return raw
    buf = msg.get_msgbuf() if hasattr(msg, "get_msgbuf") else None
    if buf and len(buf) > 1 and buf[0] in (0xFD, 0xFE):
        start = 10 if buf[0] == 0xFD else 6            # MAVLink 2 / 1 header
        return bytes(buf[start:start + min(4, buf[1])]).ljust(4, b"\x00")
    return float_bits(msg.param_value)


class _ExactValue:
    """Mixin: pack param_value from `value_raw` (4 bytes) instead of from the float."""

    value_raw: bytes

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        fmt = "<4s" + self.unpacker.format[2:]          # same layout, the float taken as 4 bytes
        fields = [self.value_raw] + [getattr(self, _RAW.get(n, n)) for n in self._pack_order[1:]]
        return self._pack(mav, self.crc_extra, struct.pack(fmt, *fields), force_mavlink1=force_mavlink1)


_RAW = {"param_id": "_param_id_raw"}


class _ExactParamValue(_ExactValue, mavlink.MAVLink_param_value_message):
    _pack_order = ("param_value", "param_count", "param_index", "param_id", "param_type")


class _ExactParamSet(_ExactValue, mavlink.MAVLink_param_set_message):
    _pack_order = ("param_value", "target_system", "target_component", "param_id", "param_type")


def param_value_message(name: str, bits: bytes, param_type: int, count: int, index: int):
    """A PARAM_VALUE whose value is exactly `bits`."""
    m = _ExactParamValue(name.encode("ascii")[:16], struct.unpack("<f", bits)[0], param_type, count, index)
    m.value_raw = bytes(bits)
    return m


def param_set_message(target: tuple[int, int], name: str, bits: bytes, param_type: int):
    """A PARAM_SET whose value is exactly `bits`."""
    m = _ExactParamSet(target[0], target[1], name.encode("ascii")[:16], struct.unpack("<f", bits)[0], param_type)
    m.value_raw = bytes(bits)
    return m
