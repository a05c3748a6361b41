"""Lean MAVLink 2 codec for the simulator-link hot path.

Messages (common.xml): HEARTBEAT (0), HIL_ACTUATOR_CONTROLS (93), HIL_SENSOR (107), HIL_GPS (113),
HIL_STATE_QUATERNION (115), BATTERY_STATUS (147: the plant's pack, a few times a second), ODOMETRY (331). Byte-for-byte compatible with pymavlink 2.4.x
(MAVLINK20=1, dialect common); the tests check both directions.

Layout rules implemented here (MAVLink 2 serialization):
* the payload carries the base fields sorted by element size, largest first (stable, so XML order
  among equals; arrays sort by their element type), followed by the extension fields in XML order;
* CRC_EXTRA is derived from the message name and the base fields' types and names (extensions do not
  contribute), checked against the hard-coded table at import;
* on send, trailing zero bytes of the payload are cut (the first byte always stays); on receive,
  a short payload is zero-extended to the full length (so old senders and truncation both decode);
* frame = 0xFD, len, incompat_flags, compat_flags, seq, sysid, compid, msgid (3 bytes LE), payload,
  CRC-16/MCRF4XX over everything after the magic plus CRC_EXTRA (little endian).

Encoding: `Encoder(sysid, compid)` keeps the sender's sequence number and has one method per message
taking plain floats/ints/tuples in XML field order (extensions optional, default 0), returning the
frame as bytes. Decoding: `decode_<message>(payload)` or `decode(msgid, payload)` return NamedTuple
records with pymavlink's field names (XML order; arrays as tuples).

Why hand-written beside pymavlink: benchmarks/bench_codec.py measured one lockstep step's codec
work (plant encode, autopilot parse and encode, plant parse) at 3.9x less time than pymavlink's
(48 against 186 µs; encode 4.2-6.4x, parse 3.0-3.9x per message); the GCS side's other
messages go through pymavlink.
"""
from __future__ import annotations

import math
import struct
from collections.abc import Callable, Sequence
from operator import itemgetter
from typing import Any, NamedTuple

# --------------------------------------------------------------------------------------------
# CRC-16/MCRF4XX (X.25 polynomial 0x1021 reflected, init 0xFFFF, no final xor)
# --------------------------------------------------------------------------------------------


def _make_crc_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0x8408 if crc & 1 else crc >> 1
        table.append(crc)
    return tuple(table)


_CRC_TABLE = _make_crc_table()


def crc16_mcrf4xx_py(data: bytes | bytearray | memoryview, initial: int | None = None) -> int:
    """Table-driven pure-Python CRC-16/MCRF4XX (the MAVLink 'X.25' checksum)."""
    crc = 0xFFFF if initial is None else initial
    table = _CRC_TABLE
    for b in bytes(data):
        crc = (crc >> 8) ^ table[(crc ^ b) & 0xFF]
    return crc


try:  # pymavlink >= 2.4.4x depends on fastcrc (Rust), which has this exact algorithm
    from fastcrc.crc16 import mcrf4xx as _fast_mcrf4xx

    crc16_mcrf4xx: Callable[..., int] = _fast_mcrf4xx
    CRC_BACKEND = "fastcrc"
except Exception:  # pragma: no cover - exercised only where fastcrc is missing
    crc16_mcrf4xx = crc16_mcrf4xx_py
    CRC_BACKEND = "python"


def _crc_of_text(text: str, crc: int = 0xFFFF) -> int:
    return crc16_mcrf4xx_py(text.encode("ascii"), crc)


# --------------------------------------------------------------------------------------------
# Message definitions (XML order).  (name, type, array_length, is_extension)
# --------------------------------------------------------------------------------------------

MSG_ID_HEARTBEAT = 0
MSG_ID_HIL_ACTUATOR_CONTROLS = 93
MSG_ID_HIL_SENSOR = 107
MSG_ID_HIL_GPS = 113
MSG_ID_HIL_STATE_QUATERNION = 115
MSG_ID_BATTERY_STATUS = 147
MSG_ID_ODOMETRY = 331

#: CRC_EXTRA per message id (common.xml); re-derived from the field lists below at import.
CRC_EXTRA: dict[int, int] = {
    MSG_ID_HEARTBEAT: 50,
    MSG_ID_HIL_ACTUATOR_CONTROLS: 47,
    MSG_ID_HIL_SENSOR: 108,
    MSG_ID_HIL_GPS: 124,
    MSG_ID_HIL_STATE_QUATERNION: 4,
    MSG_ID_BATTERY_STATUS: 154,
    MSG_ID_ODOMETRY: 91,
}

_TYPES: dict[str, tuple[str, int]] = {  # MAVLink type -> (struct char, size)
    "uint64_t": ("Q", 8), "int64_t": ("q", 8), "double": ("d", 8),
    "uint32_t": ("I", 4), "int32_t": ("i", 4), "float": ("f", 4),
    "uint16_t": ("H", 2), "int16_t": ("h", 2),
    "uint8_t": ("B", 1), "int8_t": ("b", 1), "char": ("c", 1),
    "uint8_t_mavlink_version": ("B", 1),
}

_F = "float"
_DEFS: dict[int, tuple[str, tuple[tuple[str, str, int, bool], ...]]] = {
    MSG_ID_HEARTBEAT: ("HEARTBEAT", (
        ("type", "uint8_t", 0, False), ("autopilot", "uint8_t", 0, False),
        ("base_mode", "uint8_t", 0, False), ("custom_mode", "uint32_t", 0, False),
        ("system_status", "uint8_t", 0, False),
        ("mavlink_version", "uint8_t_mavlink_version", 0, False))),
    MSG_ID_HIL_ACTUATOR_CONTROLS: ("HIL_ACTUATOR_CONTROLS", (
        ("time_usec", "uint64_t", 0, False), ("controls", _F, 16, False),
        ("mode", "uint8_t", 0, False), ("flags", "uint64_t", 0, False))),
    MSG_ID_HIL_SENSOR: ("HIL_SENSOR", (
        ("time_usec", "uint64_t", 0, False),
        ("xacc", _F, 0, False), ("yacc", _F, 0, False), ("zacc", _F, 0, False),
        ("xgyro", _F, 0, False), ("ygyro", _F, 0, False), ("zgyro", _F, 0, False),
        ("xmag", _F, 0, False), ("ymag", _F, 0, False), ("zmag", _F, 0, False),
        ("abs_pressure", _F, 0, False), ("diff_pressure", _F, 0, False),
        ("pressure_alt", _F, 0, False), ("temperature", _F, 0, False),
        ("fields_updated", "uint32_t", 0, False), ("id", "uint8_t", 0, True))),
    MSG_ID_HIL_GPS: ("HIL_GPS", (
        ("time_usec", "uint64_t", 0, False), ("fix_type", "uint8_t", 0, False),
        ("lat", "int32_t", 0, False), ("lon", "int32_t", 0, False), ("alt", "int32_t", 0, False),
        ("eph", "uint16_t", 0, False), ("epv", "uint16_t", 0, False), ("vel", "uint16_t", 0, False),
        ("vn", "int16_t", 0, False), ("ve", "int16_t", 0, False), ("vd", "int16_t", 0, False),
        ("cog", "uint16_t", 0, False), ("satellites_visible", "uint8_t", 0, False),
        ("id", "uint8_t", 0, True), ("yaw", "uint16_t", 0, True))),
    MSG_ID_HIL_STATE_QUATERNION: ("HIL_STATE_QUATERNION", (
        ("time_usec", "uint64_t", 0, False), ("attitude_quaternion", _F, 4, False),
        ("rollspeed", _F, 0, False), ("pitchspeed", _F, 0, False), ("yawspeed", _F, 0, False),
        ("lat", "int32_t", 0, False), ("lon", "int32_t", 0, False), ("alt", "int32_t", 0, False),
        ("vx", "int16_t", 0, False), ("vy", "int16_t", 0, False), ("vz", "int16_t", 0, False),
        ("ind_airspeed", "uint16_t", 0, False), ("true_airspeed", "uint16_t", 0, False),
        ("xacc", "int16_t", 0, False), ("yacc", "int16_t", 0, False), ("zacc", "int16_t", 0, False))),
    MSG_ID_BATTERY_STATUS: ("BATTERY_STATUS", (
        ("id", "uint8_t", 0, False), ("battery_function", "uint8_t", 0, False), ("type", "uint8_t", 0, False),
        ("temperature", "int16_t", 0, False), ("voltages", "uint16_t", 10, False),
        ("current_battery", "int16_t", 0, False), ("current_consumed", "int32_t", 0, False),
        ("energy_consumed", "int32_t", 0, False), ("battery_remaining", "int8_t", 0, False),
        ("time_remaining", "int32_t", 0, True), ("charge_state", "uint8_t", 0, True),
        ("voltages_ext", "uint16_t", 4, True), ("mode", "uint8_t", 0, True),
        ("fault_bitmask", "uint32_t", 0, True))),
    MSG_ID_ODOMETRY: ("ODOMETRY", (
        ("time_usec", "uint64_t", 0, False), ("frame_id", "uint8_t", 0, False),
        ("child_frame_id", "uint8_t", 0, False),
        ("x", _F, 0, False), ("y", _F, 0, False), ("z", _F, 0, False), ("q", _F, 4, False),
        ("vx", _F, 0, False), ("vy", _F, 0, False), ("vz", _F, 0, False),
        ("rollspeed", _F, 0, False), ("pitchspeed", _F, 0, False), ("yawspeed", _F, 0, False),
        ("pose_covariance", _F, 21, False), ("velocity_covariance", _F, 21, False),
        ("reset_counter", "uint8_t", 0, True), ("estimator_type", "uint8_t", 0, True),
        ("quality", "int8_t", 0, True))),
}


class MessageLayout(NamedTuple):
    """Wire layout of one message, derived from its XML field list."""

    msgid: int
    name: str
    crc_extra: int
    struct: struct.Struct          # full payload (base + extensions), wire order
    base_len: int                  # payload length without extensions (MAVLink 1 length)
    max_len: int                   # full payload length
    wire_fields: tuple[str, ...]   # field names in wire order
    xml_fields: tuple[str, ...]    # field names in XML order (= record fields)
    to_xml: Callable[[tuple], tuple]  # unpacked wire tuple -> values in XML order (arrays as tuples)


def _layout(msgid: int) -> MessageLayout:
    name, fields = _DEFS[msgid]
    base = [f for f in fields if not f[3]]
    ext = [f for f in fields if f[3]]
    base_sorted = sorted(base, key=lambda f: -_TYPES[f[1]][1])  # stable: XML order among equals
    wire = base_sorted + ext
    fmt = "<"
    keys: dict[str, int | slice] = {}
    pos = 0
    for fname, ftype, alen, _ in wire:
        ch = _TYPES[ftype][0]
        if alen:
            fmt += f"{alen}{ch}"
            keys[fname] = slice(pos, pos + alen)
            pos += alen
        else:
            fmt += ch
            keys[fname] = pos
            pos += 1
    crc = _crc_of_text(name + " ")
    for fname, ftype, alen, _ in base_sorted:
        crc = _crc_of_text(ftype.replace("_mavlink_version", "") + " " + fname + " ", crc)
        if alen:
            crc = crc16_mcrf4xx_py(bytes((alen,)), crc)
    crc_extra = (crc & 0xFF) ^ (crc >> 8)
    s = struct.Struct(fmt)
    base_len = sum(_TYPES[t][1] * (a or 1) for _, t, a, _ in base)
    return MessageLayout(msgid, name, crc_extra, s, base_len, s.size,
                         tuple(f[0] for f in wire), tuple(f[0] for f in fields),
                         itemgetter(*(keys[f[0]] for f in fields)))


LAYOUTS: dict[int, MessageLayout] = {mid: _layout(mid) for mid in _DEFS}
for _mid, _lay in LAYOUTS.items():
    if _lay.crc_extra != CRC_EXTRA[_mid]:  # pragma: no cover - a typo in _DEFS
        raise AssertionError(f"{_lay.name}: derived CRC_EXTRA {_lay.crc_extra} != {CRC_EXTRA[_mid]}")


# --------------------------------------------------------------------------------------------
# Records (field names and order as pymavlink's `fieldnames`)
# --------------------------------------------------------------------------------------------


class Heartbeat(NamedTuple):
    type: int
    autopilot: int
    base_mode: int
    custom_mode: int
    system_status: int
    mavlink_version: int = 3


class HilActuatorControls(NamedTuple):
    time_usec: int
    controls: tuple[float, ...]  # 16
    mode: int
    flags: int


class HilSensor(NamedTuple):
    time_usec: int
    xacc: float
    yacc: float
    zacc: float
    xgyro: float
    ygyro: float
    zgyro: float
    xmag: float
    ymag: float
    zmag: float
    abs_pressure: float
    diff_pressure: float
    pressure_alt: float
    temperature: float
    fields_updated: int
    id: int = 0


class HilGps(NamedTuple):
    time_usec: int
    fix_type: int
    lat: int
    lon: int
    alt: int
    eph: int
    epv: int
    vel: int
    vn: int
    ve: int
    vd: int
    cog: int
    satellites_visible: int
    id: int = 0
    yaw: int = 0


class HilStateQuaternion(NamedTuple):
    time_usec: int
    attitude_quaternion: tuple[float, float, float, float]
    rollspeed: float
    pitchspeed: float
    yawspeed: float
    lat: int
    lon: int
    alt: int
    vx: int
    vy: int
    vz: int
    ind_airspeed: int
    true_airspeed: int
    xacc: int
    yacc: int
    zacc: int


class BatteryStatus(NamedTuple):
    id: int
    battery_function: int
    type: int
    temperature: int
    voltages: tuple[int, ...]               # 10, mV
    current_battery: int                    # cA
    current_consumed: int                   # mAh
    energy_consumed: int                    # hJ
    battery_remaining: int                  # %
    time_remaining: int = 0
    charge_state: int = 0
    voltages_ext: tuple[int, ...] = (0, 0, 0, 0)
    mode: int = 0
    fault_bitmask: int = 0


class Odometry(NamedTuple):
    time_usec: int
    frame_id: int
    child_frame_id: int
    x: float
    y: float
    z: float
    q: tuple[float, float, float, float]
    vx: float
    vy: float
    vz: float
    rollspeed: float
    pitchspeed: float
    yawspeed: float
    pose_covariance: tuple[float, ...]      # 21
    velocity_covariance: tuple[float, ...]  # 21
    reset_counter: int = 0
    estimator_type: int = 0
    quality: int = 0


RECORDS: dict[int, type] = {
    MSG_ID_HEARTBEAT: Heartbeat,
    MSG_ID_HIL_ACTUATOR_CONTROLS: HilActuatorControls,
    MSG_ID_HIL_SENSOR: HilSensor,
    MSG_ID_HIL_GPS: HilGps,
    MSG_ID_HIL_STATE_QUATERNION: HilStateQuaternion,
    MSG_ID_BATTERY_STATUS: BatteryStatus,
    MSG_ID_ODOMETRY: Odometry,
}
MSG_ID_OF: dict[type, int] = {cls: mid for mid, cls in RECORDS.items()}
for _mid, _cls in RECORDS.items():
    if _cls._fields != LAYOUTS[_mid].xml_fields:  # pragma: no cover
        raise AssertionError(f"record {_cls.__name__} fields differ from {LAYOUTS[_mid].name}")

# --------------------------------------------------------------------------------------------
# Constants used by the MAVLink SITL link
# --------------------------------------------------------------------------------------------

MAVLINK_STX_V2 = 0xFD
MAVLINK_STX_V1 = 0xFE
MAVLINK_IFLAG_SIGNED = 0x01
MAVLINK_SIGNATURE_LEN = 13
HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP = 1
#: the base_mode flags (MAV_MODE_FLAG) the plant reads from HIL_ACTUATOR_CONTROLS.mode
MAV_MODE_FLAG_AUTO_ENABLED = 4
MAV_MODE_FLAG_SAFETY_ARMED = 128
#: HIL_SENSOR.fields_updated groups as PX4 consumes them (all bits of a group are required)
HIL_SENSOR_ACCEL = 0x007
HIL_SENSOR_GYRO = 0x038
HIL_SENSOR_MAG = 0x1C0
HIL_SENSOR_BARO = 0x1A00  # abs_pressure | pressure_alt | temperature
HIL_SENSOR_DIFF_PRESS = 0x400
HIL_SENSOR_RESET = 1 << 31
#: "covariance unknown" per common.xml: NaN in the first element
COVARIANCE_UNKNOWN: tuple[float, ...] = (math.nan,) + (0.0,) * 20

# --------------------------------------------------------------------------------------------
# Framing helpers
# --------------------------------------------------------------------------------------------

_HDR2 = struct.Struct("<BBBBBBBHB")  # stx len incompat compat seq sysid compid msgid_lo16 msgid_hi8
_HDR1 = struct.Struct("<BBBBBB")     # stx len seq sysid compid msgid
_CRC = struct.Struct("<H")
_hdr2_pack = _HDR2.pack
_crc_pack = _CRC.pack
_EXTRA_BYTE = tuple(bytes((i,)) for i in range(256))
_ZERO = b"\x00"


def truncate_payload(payload: bytes) -> bytes:
    """MAVLink 2 payload truncation: drop trailing zero bytes, always keeping the first byte."""
    return payload.rstrip(_ZERO) or _ZERO


def encode_frame(msgid: int, payload: bytes, *, seq: int = 0, sysid: int = 1, compid: int = 1,
                 crc_extra: int | None = None, version: int = 2, truncate: bool = True,
                 incompat_flags: int = 0) -> bytes:
    """Frame an already packed payload (any message; `crc_extra` defaults to this codec's table).

    version=1 gives a MAVLink 1 frame (msgid < 256, no truncation). `incompat_flags` is written
    as given (a signature block is *not* appended; tests use it to build bad-layout frames)."""
    if crc_extra is None:
        crc_extra = CRC_EXTRA[msgid]
    if version == 1:
        if not 0 <= msgid <= 255:
            raise ValueError(f"msgid {msgid} does not fit a MAVLink 1 frame")
        body = _HDR1.pack(MAVLINK_STX_V1, len(payload), seq & 0xFF, sysid, compid, msgid) + payload
    else:
        if truncate:
            payload = truncate_payload(payload)
        body = _hdr2_pack(MAVLINK_STX_V2, len(payload), incompat_flags, 0, seq & 0xFF, sysid,
                          compid, msgid & 0xFFFF, msgid >> 16) + payload
    return body + _crc_pack(crc16_mcrf4xx(_EXTRA_BYTE[crc_extra], crc16_mcrf4xx(body[1:])))


# --------------------------------------------------------------------------------------------
# Payload packing (full length, untruncated) and decoding
# --------------------------------------------------------------------------------------------

_S_HB = LAYOUTS[MSG_ID_HEARTBEAT].struct
_S_HAC = LAYOUTS[MSG_ID_HIL_ACTUATOR_CONTROLS].struct
_S_HS = LAYOUTS[MSG_ID_HIL_SENSOR].struct
_S_GPS = LAYOUTS[MSG_ID_HIL_GPS].struct
_S_HSQ = LAYOUTS[MSG_ID_HIL_STATE_QUATERNION].struct
_S_ODO = LAYOUTS[MSG_ID_ODOMETRY].struct
_S_BAT = LAYOUTS[MSG_ID_BATTERY_STATUS].struct
_ZERO16 = (0.0,) * 16


def _controls16(controls: Sequence[float]) -> Sequence[float]:
    n = len(controls)
    if n == 16:
        return controls
    if n > 16:
        raise ValueError(f"HIL_ACTUATOR_CONTROLS carries 16 controls, got {n}")
    return tuple(controls) + _ZERO16[n:]


def pack_payload(record: Any) -> bytes:
    """Full-length (untruncated) payload of a record of this module."""
    lay = LAYOUTS[MSG_ID_OF[type(record)]]
    values = []
    for name in lay.wire_fields:
        v = getattr(record, name)
        if isinstance(v, (tuple, list)):
            if name == "controls":
                v = _controls16(v)
            values.extend(v)
        else:
            values.append(v)
    return lay.struct.pack(*values)


def _make_decoder(msgid: int) -> Callable[[bytes], Any]:
    lay = LAYOUTS[msgid]
    size = lay.max_len
    unpack_from = lay.struct.unpack_from
    to_xml = lay.to_xml
    cls = RECORDS[msgid]
    new = tuple.__new__   # what NamedTuple._make does, minus a Python-level call
    zeros = bytes(size)
    n_values = len(lay.struct.unpack(zeros))

    if lay.wire_fields == lay.xml_fields and n_values == len(lay.xml_fields):
        def decoder(payload: bytes) -> Any:   # wire order is XML order, no arrays
            if len(payload) < size:  # MAVLink 2 zero-extension (truncated or older sender)
                payload = bytes(payload) + zeros[len(payload):]
            return new(cls, unpack_from(payload))
    else:
        def decoder(payload: bytes) -> Any:
            if len(payload) < size:  # MAVLink 2 zero-extension (truncated or older sender)
                payload = bytes(payload) + zeros[len(payload):]
            return new(cls, to_xml(unpack_from(payload)))

    decoder.__name__ = "decode_" + lay.name.lower()
    decoder.__qualname__ = decoder.__name__
    decoder.__doc__ = f"Payload bytes (any length; short ones are zero-extended) -> {RECORDS[msgid].__name__}."
    return decoder


decode_heartbeat: Callable[[bytes], Heartbeat] = _make_decoder(MSG_ID_HEARTBEAT)
decode_hil_actuator_controls: Callable[[bytes], HilActuatorControls] = _make_decoder(MSG_ID_HIL_ACTUATOR_CONTROLS)
decode_hil_sensor: Callable[[bytes], HilSensor] = _make_decoder(MSG_ID_HIL_SENSOR)
decode_hil_gps: Callable[[bytes], HilGps] = _make_decoder(MSG_ID_HIL_GPS)
decode_hil_state_quaternion: Callable[[bytes], HilStateQuaternion] = _make_decoder(MSG_ID_HIL_STATE_QUATERNION)
decode_odometry: Callable[[bytes], Odometry] = _make_decoder(MSG_ID_ODOMETRY)
decode_battery_status: Callable[[bytes], BatteryStatus] = _make_decoder(MSG_ID_BATTERY_STATUS)

DECODERS: dict[int, Callable[[bytes], Any]] = {
    MSG_ID_HEARTBEAT: decode_heartbeat,
    MSG_ID_HIL_ACTUATOR_CONTROLS: decode_hil_actuator_controls,
    MSG_ID_HIL_SENSOR: decode_hil_sensor,
    MSG_ID_HIL_GPS: decode_hil_gps,
    MSG_ID_HIL_STATE_QUATERNION: decode_hil_state_quaternion,
    MSG_ID_ODOMETRY: decode_odometry,
    MSG_ID_BATTERY_STATUS: decode_battery_status,
}


def decode(msgid: int, payload: bytes) -> Any:
    """Decode a payload of one of this codec's messages; None for other message ids."""
    dec = DECODERS.get(msgid)
    return None if dec is None else dec(payload)


# --------------------------------------------------------------------------------------------
# Encoder
# --------------------------------------------------------------------------------------------


class Encoder:
    """Frames messages from one sender (sysid, compid), keeping its MAVLink sequence number.

    Every method returns one complete MAVLink 2 frame (bytes, payload zero-truncated); several
    frames can simply be concatenated into one datagram. Arguments follow the XML field order
    (= pymavlink's `<msg>_encode` order); integers must be in range for their field (struct raises
    `struct.error` otherwise), arrays are any sequences of the right length.
    """

    __slots__ = ("sysid", "compid", "seq")

    def __init__(self, sysid: int = 1, compid: int = 1, seq: int = 0) -> None:
        if not (0 <= sysid <= 255 and 0 <= compid <= 255):
            raise ValueError("sysid and compid must be 0..255")
        self.sysid = sysid
        self.compid = compid
        self.seq = seq & 0xFF

    def _frame(self, msgid_lo: int, msgid_hi: int, extra: bytes, payload: bytes) -> bytes:
        payload = payload.rstrip(_ZERO) or _ZERO
        seq = self.seq
        self.seq = (seq + 1) & 0xFF
        body = _hdr2_pack(0xFD, len(payload), 0, 0, seq, self.sysid, self.compid,
                          msgid_lo, msgid_hi) + payload
        return body + _crc_pack(crc16_mcrf4xx(extra, crc16_mcrf4xx(body[1:])))

    def frame(self, msgid: int, payload: bytes, crc_extra: int | None = None) -> bytes:
        """Frame an already packed payload of any message (crc_extra needed for foreign ids)."""
        if crc_extra is None:
            crc_extra = CRC_EXTRA[msgid]
        return self._frame(msgid & 0xFFFF, msgid >> 16, _EXTRA_BYTE[crc_extra], payload)

    def encode(self, record: Any) -> bytes:
        """Frame any record of this module (generic, slower than the per-message methods)."""
        msgid = MSG_ID_OF[type(record)]
        return self._frame(msgid & 0xFFFF, msgid >> 16, _EXTRA_BYTE[CRC_EXTRA[msgid]],
                           pack_payload(record))

    def heartbeat(self, type: int, autopilot: int, base_mode: int, custom_mode: int,
                  system_status: int, mavlink_version: int = 3) -> bytes:
        return self._frame(0, 0, b"\x32", _S_HB.pack(
            custom_mode, type, autopilot, base_mode, system_status, mavlink_version))

    def hil_actuator_controls(self, time_usec: int, controls: Sequence[float], mode: int,
                              flags: int) -> bytes:
        if len(controls) != 16:
            controls = _controls16(controls)
        return self._frame(93, 0, b"\x2f", _S_HAC.pack(time_usec, flags, *controls, mode))

    def hil_sensor(self, time_usec: int, xacc: float, yacc: float, zacc: float, xgyro: float,
                   ygyro: float, zgyro: float, xmag: float, ymag: float, zmag: float,
                   abs_pressure: float, diff_pressure: float, pressure_alt: float,
                   temperature: float, fields_updated: int, id: int = 0) -> bytes:
        return self._frame(107, 0, b"\x6c", _S_HS.pack(
            time_usec, xacc, yacc, zacc, xgyro, ygyro, zgyro, xmag, ymag, zmag, abs_pressure,
            diff_pressure, pressure_alt, temperature, fields_updated, id))

    def hil_gps(self, time_usec: int, fix_type: int, lat: int, lon: int, alt: int, eph: int,
                epv: int, vel: int, vn: int, ve: int, vd: int, cog: int, satellites_visible: int,
                id: int = 0, yaw: int = 0) -> bytes:
        return self._frame(113, 0, b"\x7c", _S_GPS.pack(
            time_usec, lat, lon, alt, eph, epv, vel, vn, ve, vd, cog, fix_type,
            satellites_visible, id, yaw))

    def hil_state_quaternion(self, time_usec: int, attitude_quaternion: Sequence[float],
                             rollspeed: float, pitchspeed: float, yawspeed: float, lat: int,
                             lon: int, alt: int, vx: int, vy: int, vz: int, ind_airspeed: int,
                             true_airspeed: int, xacc: int, yacc: int, zacc: int) -> bytes:
        qw, qx, qy, qz = attitude_quaternion
        return self._frame(115, 0, b"\x04", _S_HSQ.pack(
            time_usec, qw, qx, qy, qz, rollspeed, pitchspeed, yawspeed, lat, lon, alt, vx, vy,
            vz, ind_airspeed, true_airspeed, xacc, yacc, zacc))

    def odometry(self, time_usec: int, frame_id: int, child_frame_id: int, x: float, y: float,
                 z: float, q: Sequence[float], vx: float, vy: float, vz: float, rollspeed: float,
                 pitchspeed: float, yawspeed: float,
                 pose_covariance: Sequence[float] = COVARIANCE_UNKNOWN,
                 velocity_covariance: Sequence[float] = COVARIANCE_UNKNOWN,
                 reset_counter: int = 0, estimator_type: int = 0, quality: int = 0) -> bytes:
        if len(pose_covariance) != 21 or len(velocity_covariance) != 21:
            raise ValueError("ODOMETRY covariances carry 21 elements")
        qw, qx, qy, qz = q
        return self._frame(331 & 0xFFFF, 0, b"\x5b", _S_ODO.pack(
            time_usec, x, y, z, qw, qx, qy, qz, vx, vy, vz, rollspeed, pitchspeed, yawspeed,
            *pose_covariance, *velocity_covariance, frame_id, child_frame_id, reset_counter,
            estimator_type, quality))

    def battery_status(self, id: int, battery_function: int, type: int, temperature: int,
                       voltages: Sequence[int], current_battery: int, current_consumed: int,
                       energy_consumed: int, battery_remaining: int, time_remaining: int = 0,
                       charge_state: int = 0, voltages_ext: Sequence[int] = (0, 0, 0, 0), mode: int = 0,
                       fault_bitmask: int = 0) -> bytes:
        if len(voltages) != 10 or len(voltages_ext) != 4:
            raise ValueError("BATTERY_STATUS carries 10 voltages and 4 voltages_ext")
        return self._frame(147, 0, b"\x9a", _S_BAT.pack(
            current_consumed, energy_consumed, temperature, *voltages, current_battery, id, battery_function,
            type, battery_remaining, time_remaining, charge_state, *voltages_ext, mode, fault_bitmask))


# --------------------------------------------------------------------------------------------
# Borrowing pymavlink's table for messages this codec does not decode
# --------------------------------------------------------------------------------------------


def pymavlink_crc_table(dialect: str = "common") -> dict[int, tuple[int, int, int]]:
    """{msgid: (crc_extra, min_len, max_len)} from a pymavlink v2 dialect (imported on call).

    Lets `FrameParser(extra_messages=...)` CRC-check messages that only pymavlink decodes. pymavlink
    does not record where extensions start, so min_len is 1 (any truncation accepted)."""
    import importlib
    import os

    os.environ.setdefault("MAVLINK20", "1")
    mod = importlib.import_module(f"pymavlink.dialects.v20.{dialect}")
    return {mid: (cls.crc_extra, 1, cls.unpacker.size) for mid, cls in mod.mavlink_map.items()}
