"""The wire: a lean MAVLink 2 codec, a frame parser and datagram/stream links.

Shared by the autopilot and the plant (which must not import each other). Nothing here imports
pymavlink on the hot path; `codec.pymavlink_crc_table()` borrows pymavlink's CRC_EXTRA table on
demand so the parser can also validate messages this codec does not decode.

    codec      encode/decode HEARTBEAT, HIL_SENSOR, HIL_GPS, HIL_STATE_QUATERNION,
               HIL_ACTUATOR_CONTROLS, ODOMETRY, BATTERY_STATUS (byte-compatible with pymavlink)
    framing    FrameParser: bytes -> Frame records (MAVLink 2 and 1), never raises
    transport  UdpLink, TcpLink, ZenohLink: send(bytes) / recv(timeout_s) / close()
    lifetime   a started process ends with its starter (QUAV_PARENT_PID, PR_SET_PDEATHSIG)
    geodesy    the one NED <-> lat/lon map (PX4's azimuthal equidistant projection, 6371 km sphere)
    signing    MAVLink 2 signing: sign, verify with the replay rules, count (sans-IO); keyfile reads a key
"""
from __future__ import annotations

from .codec import (
    CRC_EXTRA,
    MSG_ID_BATTERY_STATUS,
    MSG_ID_HEARTBEAT,
    MSG_ID_HIL_ACTUATOR_CONTROLS,
    MSG_ID_HIL_GPS,
    MSG_ID_HIL_SENSOR,
    MSG_ID_HIL_STATE_QUATERNION,
    MSG_ID_ODOMETRY,
    Encoder,
    Heartbeat,
    HilActuatorControls,
    HilGps,
    HilSensor,
    HilStateQuaternion,
    Odometry,
    decode,
)
from .framing import Frame, FrameParser, ParserStats

__all__ = [
    "CRC_EXTRA", "MSG_ID_BATTERY_STATUS", "MSG_ID_HEARTBEAT", "MSG_ID_HIL_ACTUATOR_CONTROLS", "MSG_ID_HIL_GPS",
    "MSG_ID_HIL_SENSOR", "MSG_ID_HIL_STATE_QUATERNION", "MSG_ID_ODOMETRY",
    "Encoder", "Heartbeat", "HilActuatorControls", "HilGps", "HilSensor", "HilStateQuaternion",
    "Odometry", "decode", "Frame", "FrameParser", "ParserStats",
]
