"""Commands over the HIL link: COMMAND_LONG (autopilot -> plant), COMMAND_ACK and STATUSTEXT (back).

The autopilot forwards MAV_CMD_INJECT_FAILURE to the plant as a COMMAND_LONG addressed to the plant's
(sysid, compid) inside the datagram of its next HIL_ACTUATOR_CONTROLS (UDP, Zenoh) or the byte stream
(TCP); the plant answers with a COMMAND_ACK, and a STATUSTEXT with the reason when it refuses, inside
the datagram of its next sample. Both sides frame these with their own `codec.Encoder` (one sequence
number per sender) and parse them with `FrameParser(extra_messages=EXTRA_MESSAGES)`, so a frame is
CRC-checked before it is read. Payloads are packed here as pymavlink 2.4 packs them (common.xml,
base fields by size, then extensions; tested against pymavlink), so neither process needs pymavlink
on the HIL path.
"""
from __future__ import annotations

import struct
from typing import NamedTuple

MSG_ID_COMMAND_LONG = 76
MSG_ID_COMMAND_ACK = 77
MSG_ID_STATUSTEXT = 253
CRC_EXTRA = {MSG_ID_COMMAND_LONG: 152, MSG_ID_COMMAND_ACK: 143, MSG_ID_STATUSTEXT: 83}

_CL = struct.Struct("<7fHBBB")       # param1..7, command, target_system, target_component, confirmation
_ACK = struct.Struct("<HBBiBB")      # command, result | progress, result_param2, target_system, target_component
_TXT = struct.Struct("<B50sHB")      # severity, text | id, chunk_seq
#: {msgid: (crc_extra, min_len, max_len)} for FrameParser(extra_messages=...)
EXTRA_MESSAGES = {MSG_ID_COMMAND_LONG: (152, 1, _CL.size), MSG_ID_COMMAND_ACK: (143, 1, _ACK.size),
                  MSG_ID_STATUSTEXT: (83, 1, _TXT.size)}
TEXT_MAX = 50


class CommandLong(NamedTuple):
    command: int
    params: tuple
    target_system: int
    target_component: int
    confirmation: int


class CommandAck(NamedTuple):
    command: int
    result: int
    result_param2: int          # the plant echoes the request's confirmation byte here (a request number)
    target_system: int
    target_component: int


def _full(payload: bytes, size: int) -> bytes:
    """MAVLink 2 zero-extension of a truncated payload (longer ones are cut: the parser bounds them)."""
    return payload[:size] if len(payload) >= size else payload + bytes(size - len(payload))


def pack_command_long(command: int, params, target_system: int, target_component: int,
                      confirmation: int = 0) -> bytes:
    p = tuple(float(x) for x in params) + (0.0,) * (7 - len(params))
    return _CL.pack(*p[:7], command, target_system, target_component, confirmation)


def unpack_command_long(payload: bytes) -> CommandLong:
    v = _CL.unpack(_full(payload, _CL.size))
    return CommandLong(v[7], v[:7], v[8], v[9], v[10])


def pack_command_ack(command: int, result: int, target_system: int, target_component: int,
                     result_param2: int = 0) -> bytes:
    return _ACK.pack(command, result, 0, result_param2, target_system, target_component)


def unpack_command_ack(payload: bytes) -> CommandAck:
    command, result, _progress, p2, ts, tc = _ACK.unpack(_full(payload, _ACK.size))
    return CommandAck(command, result, p2, ts, tc)


def pack_statustext(severity: int, text: str, text_id: int = 1) -> list[bytes]:
    """STATUSTEXT payloads of one text: one, or MAVLink 2 chunks of 50 bytes (id, chunk_seq 0, 1, ...;
    the last one shorter, with its NUL) when it is longer. The text is cut at 20 chunks."""
    data = text.encode("utf-8", errors="replace")[:20 * TEXT_MAX - 1]
    if len(data) <= TEXT_MAX:
        return [_TXT.pack(severity, data, 0, 0)]
    chunks = [data[i:i + TEXT_MAX] for i in range(0, len(data), TEXT_MAX)]
    if len(chunks[-1]) == TEXT_MAX:
        chunks.append(b"")
    return [_TXT.pack(severity, c, text_id & 0xFFFF, i) for i, c in enumerate(chunks)]


def unpack_statustext(payload: bytes) -> tuple[int, str]:
    severity, text, _id, _chunk = _TXT.unpack(_full(payload, _TXT.size))
    return severity, text.split(b"\0", 1)[0].decode("utf-8", errors="replace")
