"""The vehicle's GCS-facing MAVLink endpoint, as a sans-IO object.

`GcsLink.handle(msg, now, sender_sysid, sender_compid)` takes one decoded pymavlink message and
`GcsLink.tick(now)` drives the telemetry streams; both return the pymavlink messages to send (replies are
addressed to their requester, telemetry is broadcast). `now` is the run's simulated time [s]; nothing here
reads a clock or a socket. The app packs what comes out with `encode(msg)` (our sysid/compid and sequence
numbers) and sends it to every GCS endpoint; it feeds `update_state(state)` each step and reports
unparseable datagrams with `count_bad_packet()`.

Identity: sysid (default 1), compid 1 (MAV_COMP_ID_AUTOPILOT1), HEARTBEAT type QUADROTOR and autopilot PX4,
modes in PX4's custom_mode encoding (`modes.py` says why and gives the table).

Incoming (messages whose target_system is neither ours nor 0, or whose target_component is neither ours
nor 0, are dropped and counted as `not_for_us`):

* mission microservice messages -> `MissionServer` (plan replacement feeds `Supervisor.set_plan`,
  MISSION_SET_CURRENT feeds `Supervisor.set_current`);
* COMMAND_LONG / COMMAND_INT -> COMMAND_ACK to the sender. Commands and their parameters:

  ====================================  ==============================================================
  COMPONENT_ARM_DISARM 400              p1 1 arm / 0 disarm; p2 21196 force (also ArduPilot's 2989 arm
                                        force, which MAVProxy ``arm throttle force`` sends)
  NAV_TAKEOFF 22                        COMMAND_LONG p7 = altitude above home [m], NaN or 0 = default;
                                        COMMAND_INT z per frame (GLOBAL/GLOBAL_INT: AMSL, *_RELATIVE_ALT*:
                                        above home, LOCAL_NED: NED z); pitch/yaw/lat/lon are ignored
  MISSION_START 300                     p1 first item (NaN or negative: resume from the current item);
                                        p2 ignored (the plan always runs to its end)
  DO_SET_MODE 176                       p1 base mode with CUSTOM_MODE_ENABLED, p2 PX4 main mode, p3 sub
                                        mode (a p2 >= 65536 is taken as a packed custom_mode)
  NAV_LAND 21, NAV_RETURN_TO_LAUNCH 20  parameters ignored (land where the vehicle is)
  DO_SET_MISSION_CURRENT 224            p1 seq (-1 = keep); takes effect at the next mission start
  REQUEST_MESSAGE 512                   p1 message id: AUTOPILOT_VERSION, HOME_POSITION, GPS_GLOBAL_ORIGIN
                                        and every stream
  SET_MESSAGE_INTERVAL 511              p1 message id, p2 interval [us], -1 disable, 0 default
  GET_MESSAGE_INTERVAL 510              -> MESSAGE_INTERVAL
  REQUEST_AUTOPILOT_CAPABILITIES 520    -> AUTOPILOT_VERSION
  GET_HOME_POSITION 410                 -> HOME_POSITION (MAVProxy asks every 2 s until it has one)
  PREFLIGHT_STORAGE 245                 p1 0 read / 1 write / 2 reset the parameters (the service's
                                        ``storage(op, armed)``; UNSUPPORTED when it has none)
  PREFLIGHT_CALIBRATION 241             p1 1 gyro, p5 4 simple accelerometer, all 0 cancel: a long
                                        command (below; runtime/calibration.py; only once attached)
  ====================================  ==============================================================

  Long-running commands (calibration) answer IN_PROGRESS at once, then again every `progress_period_s`
  with COMMAND_ACK.progress (0..100), and finally their result (ACCEPTED, FAILED, or CANCELLED when
  cancelled) to the sender, as the MAVLink command protocol has it. A retransmission of the running
  command is answered IN_PROGRESS with its progress; once it has finished, with its final result.
  Navigation commands (takeoff, land, RTL, mission start) are ACCEPTED at once, as on PX4: their
  progress is the flight mode, landed state and mission items, and MAVSDK's Action calls (which take the
  first answer as the result) expect it.

  Anything else -> MAV_RESULT_UNSUPPORTED; bad parameters (NaN where a value is needed, out of range, not
  an integer where one is meant) -> MAV_RESULT_DENIED; Supervisor refusals -> its Result, with a
  STATUSTEXT saying why. A COMMAND_LONG retransmission (confirmation > 0, same parameters, within
  `confirm_window_s` of the first) is answered with the first answer and not executed again.
* legacy SET_MODE (QGC's PX4 plugin uses it) -> like DO_SET_MODE; acknowledged as DO_SET_MODE, as PX4 does;
* PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET -> the parameter service (the seam: any object with
  `handle(msg, now, sender)` and `tick(now)`; by default a read-only `ParamTable`);
* REQUEST_DATA_STREAM (the legacy stream request) -> DATA_STREAM with the group's current rate; rates
  are not changed by it, as on PX4 (SET_MESSAGE_INTERVAL sets them; MAVProxy asks for every group at
  4 Hz on connect, which would throttle the 50 Hz state streams);
* PING requests (target 0/0) are answered to their sender, as PX4 does;
* HEARTBEAT (GCS presence, `peers`), TIMESYNC (answered as PX4 does), SYSTEM_TIME, RADIO_STATUS,
  COMMAND_ACK, STATUSTEXT: accepted without reply; anything else is counted by type as unknown.

Outgoing telemetry (default rates, settable per message id by SET_MESSAGE_INTERVAL or `set_interval`):
HEARTBEAT 1 Hz, SYS_STATUS 1 Hz, ATTITUDE 50 Hz, LOCAL_POSITION_NED 50 Hz, GLOBAL_POSITION_INT 10 Hz,
EXTENDED_SYS_STATE 5 Hz, MISSION_CURRENT 1 Hz, HOME_POSITION 0.5 Hz, and (streams.py) VFR_HUD 4 Hz,
GPS_RAW_INT 5 Hz, ATTITUDE_QUATERNION 10 Hz, NAV_CONTROLLER_OUTPUT 2 Hz, SERVO_OUTPUT_RAW 5 Hz,
BATTERY_STATUS 1 Hz, ALTITUDE 5 Hz, SYSTEM_TIME 1 Hz, TIMESYNC 0.2 Hz, DEBUG_VECT 5 Hz (POS_ERR, F_HAT,
TAU_HAT, PROGRESS together), HIGHRES_IMU off (the calibrated IMU, on request). Supervisor events go out as they
happen: texts as STATUSTEXT, reached items as MISSION_ITEM_REACHED, current-item, mission-state and plan
changes as MISSION_CURRENT, mode and arming changes as an extra HEARTBEAT, landed-state changes as an extra
EXTENDED_SYS_STATE. Streams run on fixed grids of integer microseconds (`RateGroup`), so they never drift.
Messages that need the state estimate are skipped while there is none (or it is not finite).

GLOBAL_POSITION_INT and HOME_POSITION map NED about the Supervisor's home point by quav_wire.geodesy (as
missions do), home's geodetic position being `GcsConfig.home_lla` (lat, lon [deg], alt AMSL [m]).
"""
from __future__ import annotations

import math
import struct
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Callable

from pymavlink.dialects.v20 import common as mavlink
from quav_wire.ints import INT32, boot_ms, clamp_int, time_ns, time_us
from quav_wire.geodesy import alt_amsl, down_from_amsl, global_from_ned, ned_from_global

from ..control.euler_model import euler_from_quaternion
from ..estimation.state import VehicleState
from ..guidance.geofence import Geofence
from ..runtime.rate_group import RateGroup
from ..runtime.supervisor import Event, Mode, Result, Supervisor
from . import mission_items as mi
from . import modes
from .fence_encoding import check_fence, fence_from_items
from .mission_protocol import MissionServer
from . import streams

Peer = tuple[int, int]

# --- MAVLink constants (own copies: pymavlink 2.4.50's common.xml lacks some) ----------------------------
MAV_TYPE_QUADROTOR = 2
MAV_TYPE_GCS = 6
MAV_AUTOPILOT_PX4 = 12
MAV_COMP_ID_AUTOPILOT1 = 1

MAV_STATE_UNINIT = 0
MAV_STATE_BOOT = 1
MAV_STATE_CALIBRATING = 2
MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4
MAV_STATE_CRITICAL = 5

MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4
MAV_RESULT_IN_PROGRESS = 5
MAV_RESULT_CANCELLED = 6
MAV_RESULT_COMMAND_LONG_ONLY = 7
MAV_RESULT_COMMAND_INT_ONLY = 8
MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME = 9
MAV_RESULT_NOT_IN_CONTROL = 10
RESULT_NAMES = {0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED", 4: "FAILED",
                5: "IN_PROGRESS", 6: "CANCELLED", 7: "COMMAND_LONG_ONLY", 8: "COMMAND_INT_ONLY",
                9: "COMMAND_UNSUPPORTED_MAV_FRAME", 10: "NOT_IN_CONTROL"}

MAV_SEVERITY_CRITICAL = 2
MAV_SEVERITY_WARNING = 4
MAV_SEVERITY_INFO = 6

MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_DO_SET_MISSION_CURRENT = 224
MAV_CMD_PREFLIGHT_CALIBRATION = 241
MAV_CMD_PREFLIGHT_STORAGE = 245
MAV_CMD_MISSION_START = 300
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_GET_HOME_POSITION = 410
MAV_CMD_GET_MESSAGE_INTERVAL = 510
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES = 520
FORCE_MAGIC = 21196        # COMPONENT_ARM_DISARM p2: force (arm without checks / disarm in flight)
ARDUPILOT_ARM_FORCE = 2989  # ArduPilot's arm-force magic; MAVProxy ``arm throttle force`` sends it

# message ids
MSG_HEARTBEAT = 0
MSG_SYS_STATUS = 1
MSG_ATTITUDE = 30
MSG_LOCAL_POSITION_NED = 32
MSG_GLOBAL_POSITION_INT = 33
MSG_MISSION_CURRENT = 42
MSG_GPS_GLOBAL_ORIGIN = 49
MSG_AUTOPILOT_VERSION = 148
MSG_HOME_POSITION = 242
MSG_EXTENDED_SYS_STATE = 245

# MISSION_STATE (MISSION_CURRENT.mission_state) and MISSION_CURRENT.mission_mode
MISSION_STATE_UNKNOWN = 0
MISSION_STATE_NO_MISSION = 1
MISSION_STATE_NOT_STARTED = 2
MISSION_STATE_ACTIVE = 3
MISSION_STATE_PAUSED = 4
MISSION_STATE_COMPLETE = 5
MISSION_MODE_IN_MISSION = 1
MISSION_MODE_SUSPENDED = 2

# MAV_SYS_STATUS_SENSOR bits
SENSOR_3D_GYRO = 0x01
SENSOR_3D_ACCEL = 0x02
SENSOR_3D_MAG = 0x04
SENSOR_ABSOLUTE_PRESSURE = 0x08
SENSOR_GPS = 0x20
SENSOR_ANGULAR_RATE_CONTROL = 0x400
SENSOR_ATTITUDE_STABILIZATION = 0x800
SENSOR_YAW_POSITION = 0x1000
SENSOR_Z_ALTITUDE_CONTROL = 0x2000
SENSOR_XY_POSITION_CONTROL = 0x4000
SENSOR_MOTOR_OUTPUTS = 0x8000
SENSOR_GEOFENCE = 0x100000
SENSOR_AHRS = 0x200000
SENSOR_PREARM_CHECK = 0x10000000
#: Bits that are healthy only while a fresh, finite state estimate is in (the rest: always healthy).
ESTIMATE_BITS = (SENSOR_3D_GYRO | SENSOR_3D_ACCEL | SENSOR_3D_MAG | SENSOR_ABSOLUTE_PRESSURE | SENSOR_GPS
                 | SENSOR_AHRS | SENSOR_PREARM_CHECK)
#: What HIL_SENSOR + HIL_GPS carry (gyro, accel, mag, baro, GPS), our controllers, the estimate (AHRS) and
#: the pre-arm check. MAVSDK derives its health flags from these bits: gyro/accel/mag calibration from the
#: sensor bits, local *and* global position from the GPS bit, `is_armable` from PREARM_CHECK health; the
#: PX4 test suite waits for all of them. With mocap-only state, GPS stands for "position available".
DEFAULT_SENSORS = (ESTIMATE_BITS | SENSOR_ANGULAR_RATE_CONTROL | SENSOR_ATTITUDE_STABILIZATION
                   | SENSOR_YAW_POSITION | SENSOR_Z_ALTITUDE_CONTROL | SENSOR_XY_POSITION_CONTROL
                   | SENSOR_MOTOR_OUTPUTS)

# MAV_PROTOCOL_CAPABILITY bits
CAP_MISSION_FLOAT = 1
CAP_PARAM_FLOAT = 2
CAP_MISSION_INT = 4
CAP_COMMAND_INT = 8
CAP_PARAM_ENCODE_BYTEWISE = 16
CAP_MAVLINK2 = 8192
CAP_MISSION_FENCE = 16384
CAP_MISSION_RALLY = 32768
#: No FTP bit: QGC/MAVSDK/MAVProxy then use the plain parameter and mission protocols.
DEFAULT_CAPABILITIES = (CAP_MISSION_FLOAT | CAP_PARAM_FLOAT | CAP_MISSION_INT | CAP_COMMAND_INT
                        | CAP_PARAM_ENCODE_BYTEWISE | CAP_MAVLINK2 | CAP_MISSION_FENCE | CAP_MISSION_RALLY)

MAV_PARAM_TYPE_REAL32 = 9
UINT16_MAX = 0xFFFF

#: Default telemetry rates [Hz] by message id.
DEFAULT_RATES_HZ: dict[int, float] = {
    MSG_HEARTBEAT: 1.0,
    MSG_SYS_STATUS: 1.0,
    MSG_ATTITUDE: 50.0,
    MSG_LOCAL_POSITION_NED: 50.0,
    MSG_GLOBAL_POSITION_INT: 10.0,
    MSG_EXTENDED_SYS_STATE: 5.0,
    MSG_MISSION_CURRENT: 1.0,
    MSG_HOME_POSITION: 0.5,
    **streams.DEFAULT_RATES_HZ,
}

#: REQUEST_DATA_STREAM groups (MAV_DATA_STREAM) -> the messages they stand for here (ArduPilot's grouping)
DATA_STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    1: (streams.MSG_GPS_RAW_INT,),
    2: (MSG_SYS_STATUS, MSG_MISSION_CURRENT, streams.MSG_NAV_CONTROLLER_OUTPUT),
    3: (streams.MSG_SERVO_OUTPUT_RAW,),
    6: (MSG_LOCAL_POSITION_NED, MSG_GLOBAL_POSITION_INT),
    10: (MSG_ATTITUDE,),
    11: (streams.MSG_VFR_HUD,),
    12: (streams.MSG_BATTERY_STATUS, streams.MSG_ALTITUDE),
}

_MISSION_TYPES = MissionServer.MESSAGE_TYPES
_PARAM_TYPES = frozenset({"PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"})
_SILENT_TYPES = frozenset({"SYSTEM_TIME", "RADIO_STATUS", "COMMAND_ACK",
                           "STATUSTEXT", "HEARTBEAT", "TIMESYNC"})
#: Commands that only read: always answered afresh (never from the retransmission cache), no STATUSTEXT.
_QUERY_COMMANDS = frozenset({MAV_CMD_REQUEST_MESSAGE, MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
                             MAV_CMD_GET_HOME_POSITION, MAV_CMD_GET_MESSAGE_INTERVAL})


def message_id(key: int | str) -> int:
    """A message id from an id or a pymavlink message name ("ATTITUDE")."""
    if isinstance(key, str):
        msgid = getattr(mavlink, "MAVLINK_MSG_ID_" + key.strip().upper(), None)
        if msgid is None:
            raise ValueError(f"unknown MAVLink message {key!r}")
        return msgid
    return int(key)


def ned_to_lla(home_lla: tuple[float, float, float], home_ned, p) -> tuple[float, float, float]:
    """Geodetic position (lat, lon [deg], alt AMSL [m]) of NED point `p`, home (at `home_lla`) at
    `home_ned`: quav_wire.geodesy's map about home, the one missions and the plant's GPS use."""
    lat, lon = global_from_ned(p[0] - home_ned[0], p[1] - home_ned[1], home_lla)
    return lat, lon, alt_amsl(home_lla[2], p[2] - home_ned[2])


def lla_to_ned(home_lla: tuple[float, float, float], home_ned, lat: float, lon: float,
               alt: float) -> tuple[float, float, float]:
    """Inverse of `ned_to_lla`."""
    n, e = ned_from_global(lat, lon, home_lla)
    return home_ned[0] + n, home_ned[1] + e, home_ned[2] + down_from_amsl(home_lla[2], alt)


_clamp_int = clamp_int     # quav_wire.ints: NaN/inf/out-of-range safe


def _as_int(value: float) -> int | None:
    """`value` as an int if it is a finite whole number, else None."""
    if not math.isfinite(value) or value != math.floor(value):
        return None
    return int(value)


@dataclass
class GcsConfig:
    """home_lla: geodetic position of the Supervisor's home point (default: PX4 SITL's Zurich home).
    rates_hz: message id or name -> Hz (0 = off), merged over DEFAULT_RATES_HZ.
    sensors: SYS_STATUS present/enabled bits. capabilities: AUTOPILOT_VERSION bits.
    sw_version: (major, minor, patch) in AUTOPILOT_VERSION (PX4's packing, release type).
    max_takeoff_alt: NAV_TAKEOFF above this [m above home] is DENIED.
    confirm_window_s: how long a COMMAND_LONG retransmission is answered from the first answer.
    progress_period_s: how often a long-running command repeats IN_PROGRESS [s]."""

    home_lla: tuple[float, float, float] = (47.397742, 8.545594, 488.0)
    rates_hz: Mapping[int | str, float] = field(default_factory=dict)
    sensors: int = DEFAULT_SENSORS
    capabilities: int = DEFAULT_CAPABILITIES
    sw_version: tuple[int, int, int] = (0, 1, 0)
    max_takeoff_alt: float = 100.0
    confirm_window_s: float = 5.0
    progress_period_s: float = 0.5


# --- parameters: the seam ---------------------------------------------------------------------------------
class ParamTable:
    """Read-only PARAM_* responder over a name -> value table (REAL32 values, index = table order).

    The seam for the parameter service: GcsLink only calls `handle(msg, now, sender)` and `tick(now)`, so
    the full protocol (PARAM_SET, typed values, paced streaming, _HASH_CHECK) replaces this class without
    touching the link. `source` is a Mapping, or any object whose `values()` returns one (read on every
    request, so values may change; the set of names must not once a GCS has synchronised). An empty table
    answers nothing (a PARAM_VALUE cannot say "0 parameters" without a fake one). PARAM_SET is refused by
    re-sending the current value (the protocol's answer to a failed set); unknown names get no answer.
    """

    MESSAGE_TYPES = _PARAM_TYPES

    def __init__(self, source: Any = None, mav=None) -> None:
        self._source = {} if source is None else source
        self._mav = mav if mav is not None else mi.default_encoder()

    def table(self) -> Mapping[str, float]:
        src = self._source
        return src if isinstance(src, Mapping) else src.values()

    def handle(self, msg, now: float, sender: Peer | None = None) -> list:
        name = msg.get_type()
        table = self.table()
        names = list(table)
        if name == "PARAM_REQUEST_LIST":
            return [self._value(n, table[n], i, len(names)) for i, n in enumerate(names)]
        if name == "PARAM_REQUEST_READ":
            if msg.param_index >= 0:
                i = msg.param_index
                if i >= len(names):
                    return []
            else:
                pid = msg.param_id
                if pid not in table:
                    return []
                i = names.index(pid)
            return [self._value(names[i], table[names[i]], i, len(names))]
        if name == "PARAM_SET":
            if msg.param_id not in table:
                return []
            i = names.index(msg.param_id)
            return [self._value(names[i], table[names[i]], i, len(names))]
        return []

    def tick(self, now: float) -> list:
        return []

    def _value(self, name: str, value: float, index: int, count: int):
        return self._mav.param_value_encode(name.encode()[:16], float(value), MAV_PARAM_TYPE_REAL32,
                                            count, index)


@dataclass(frozen=True, slots=True)
class Command:
    """A COMMAND_LONG or COMMAND_INT, normalised: params p1..p7 (COMMAND_INT: p5 = x, p6 = y raw int32,
    p7 = z), frame None for COMMAND_LONG."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    frame: int | None = None
    confirmation: int = 0

    @classmethod
    def from_message(cls, msg) -> Command:
        if msg.get_type() == "COMMAND_INT":
            return cls(msg.command, (msg.param1, msg.param2, msg.param3, msg.param4,
                                     float(msg.x), float(msg.y), msg.z), msg.frame, 0)
        return cls(msg.command, (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5,
                                 msg.param6, msg.param7), None, msg.confirmation)

    def key(self) -> bytes:
        """Identity of the parameters (NaN-safe) for retransmission detection."""
        return struct.pack("<i7d", -1 if self.frame is None else self.frame, *self.params)


_Outcome = tuple[int, str, list]      # (MAV_RESULT, reason, messages that follow the ACK)


@dataclass(slots=True)
class _Job:
    """A long-running command: `poll(now)` -> (final MAV_RESULT or None, progress 0..100)."""

    command: int
    dst: Peer
    key: bytes
    poll: Callable[[float], tuple[int | None, int]]
    next_report: float
    progress: int = 0


class GcsLink:
    """Vehicle side of the GCS link. See the module docstring for the protocol.

    supervisor: the vehicle's Supervisor (commands go to it, its events and state come out).
    params: the parameter service (object with handle/tick), or a table for `ParamTable` (Mapping, or
    object with `values()`), or None (empty table).
    mission: a MissionServer to use (default: one built here, wired to the supervisor).
    """

    def __init__(self, supervisor: Supervisor, *, sysid: int = 1, compid: int = MAV_COMP_ID_AUTOPILOT1,
                 config: GcsConfig | None = None, params: Any = None,
                 mission: MissionServer | None = None) -> None:
        self.sup = supervisor
        self.sysid, self.compid = sysid, compid
        self.cfg = config or GcsConfig()
        self._mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.state: VehicleState | None = None
        if mission is None:
            # the vehicle's own mission encoding decides what it accepts (helix, line, waypoint, ...)
            from .mission_encoding import MAX_MISSION_ITEMS, server_validate_plan, validate_item

            def validate_plan(mission_type: int, items) -> int:
                if mission_type == mi.MAV_MISSION_TYPE_FENCE:
                    problem = check_fence(items, self.cfg.home_lla[:2])
                    if problem is not None:
                        self.sup.text(f"fence refused: {problem[1]}", MAV_SEVERITY_WARNING)
                        return problem[0]
                    return mi.MAV_MISSION_ACCEPTED
                return server_validate_plan(mission_type, items)
            mission = MissionServer(sysid, compid, mav=self._mav, validate=validate_item,
                                    validate_plan=validate_plan, capacity=MAX_MISSION_ITEMS)
        mission.on_plan_replaced = self._on_plan_replaced
        mission.on_set_current = self._on_mission_set_current
        mission.current_seq = lambda: self.sup.current_seq
        self.mission = mission
        if params is not None and hasattr(params, "handle") and hasattr(params, "tick"):
            self.params = params
        else:
            self.params = ParamTable(params, mav=self._mav)
        # telemetry streams: message id -> RateGroup (None = disabled)
        self._default_hz = dict(DEFAULT_RATES_HZ)
        for key, hz in self.cfg.rates_hz.items():
            self._default_hz[message_id(key)] = float(hz)
        self._builders: dict[int, Callable[[float], Any]] = {
            MSG_HEARTBEAT: self._heartbeat,
            MSG_SYS_STATUS: self._sys_status,
            MSG_ATTITUDE: self._attitude,
            MSG_LOCAL_POSITION_NED: self._local_position,
            MSG_GLOBAL_POSITION_INT: self._global_position,
            MSG_EXTENDED_SYS_STATE: self._extended_sys_state,
            MSG_MISSION_CURRENT: self._mission_current,
            MSG_HOME_POSITION: self._home_position,
        }
        self.outputs = streams.Outputs()
        for msgid, build in streams.BUILDERS.items():
            self._builders[msgid] = (lambda now, b=build: b(self._mav, now, self._usable_state(), self.outputs,
                                                            self.cfg.home_lla, self.sup.cfg.home))
        for msgid in self._default_hz:
            if msgid not in self._builders:
                raise ValueError(f"no telemetry stream for message id {msgid}")
        self._streams: dict[int, RateGroup | None] = {}
        for msgid in self._builders:
            self.set_interval(msgid, 0)
        self._one_shot: dict[int, Callable[[float], Any]] = {**self._builders,
                                                              MSG_AUTOPILOT_VERSION: self._autopilot_version,
                                                              MSG_GPS_GLOBAL_ORIGIN: self._gps_global_origin}
        self._commands: dict[int, Callable[[Command, float, Peer], _Outcome]] = {
            MAV_CMD_COMPONENT_ARM_DISARM: self._cmd_arm_disarm,
            MAV_CMD_NAV_TAKEOFF: self._cmd_takeoff,
            MAV_CMD_MISSION_START: self._cmd_mission_start,
            MAV_CMD_DO_SET_MODE: self._cmd_set_mode,
            MAV_CMD_NAV_LAND: self._cmd_land,
            MAV_CMD_NAV_RETURN_TO_LAUNCH: self._cmd_rtl,
            MAV_CMD_DO_SET_MISSION_CURRENT: self._cmd_set_mission_current,
            MAV_CMD_REQUEST_MESSAGE: self._cmd_request_message,
            MAV_CMD_SET_MESSAGE_INTERVAL: self._cmd_set_message_interval,
            MAV_CMD_GET_MESSAGE_INTERVAL: self._cmd_get_message_interval,
            MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self._cmd_capabilities,
            MAV_CMD_GET_HOME_POSITION: self._cmd_get_home,
        }
        if hasattr(self.params, "storage"):
            self._commands[MAV_CMD_PREFLIGHT_STORAGE] = self._cmd_preflight_storage
        # COMMAND_LONG answers, for retransmissions: (sender, command) -> (key, result, time)
        self._answered: dict[tuple[Peer, int], tuple[bytes, int, float]] = {}
        self._jobs: dict[int, _Job] = {}   # long-running commands by command id
        self.calibration = None            # a CalibrationService, once attached
        self._event_cursor = 0
        self._now: float | None = None     # time of the message being handled (for callbacks)
        self._mission_phase = MISSION_STATE_NOT_STARTED
        self._current_dirty = False        # a MISSION_CURRENT is owed (plan or current item changed)
        self._statustext_id = 0
        self.peers: dict[Peer, tuple[float, int]] = {}   # HEARTBEAT senders -> (last time, MAV_TYPE)
        self._last_seq: dict[Peer, int] = {}
        # counters
        self.received = 0
        self.not_for_us = 0
        self.own_echo = 0
        self.unknown = 0
        self.unknown_types: dict[str, int] = {}
        self.silent = 0
        self.bad_packets = 0
        self.lost = 0
        self.handler_errors = 0
        self.last_error: str | None = None
        self.commands_by_result: dict[str, int] = {}
        self.commands_repeated = 0
        self.sent = 0
        self.sent_types: dict[str, int] = {}

    # ------------------------------------------------------------------ app-facing API

    def attach_calibration(self, service) -> None:
        """Serve MAV_CMD_PREFLIGHT_CALIBRATION with `service` (runtime.calibration.CalibrationService)."""
        self.calibration = service
        self._commands[MAV_CMD_PREFLIGHT_CALIBRATION] = self._cmd_calibration

    def update_state(self, state: VehicleState | None) -> None:
        """The latest state estimate (the app sets it every step; commands and telemetry read it)."""
        self.state = state

    def encode(self, msg) -> bytes:
        """One outgoing message as MAVLink 2 bytes, from our sysid/compid, with our sequence number."""
        buf = msg.pack(self._mav)
        self._mav.seq = (self._mav.seq + 1) % 256
        return buf

    def count_bad_packet(self, n: int = 1) -> None:
        """Report datagrams or frames the app could not parse (SYS_STATUS.errors_comm)."""
        self.bad_packets += n

    def interval_us(self, msgid: int | str) -> int | None:
        """Current interval of a stream [us]; None when disabled; KeyError when not a stream."""
        group = self._streams[message_id(msgid)]
        return None if group is None else group.period_us

    def set_interval(self, msgid: int | str, interval_us: float) -> bool:
        """Set a stream's interval: > 0 us, -1 disable, 0 back to the default. False if not a stream."""
        msgid = message_id(msgid)
        if msgid not in self._builders:
            return False
        if interval_us == 0:
            hz = self._default_hz.get(msgid, 0.0)
            self._streams[msgid] = RateGroup(f"msg{msgid}", hz) if hz > 0 else None
        elif interval_us < 0:
            self._streams[msgid] = None
        else:
            self._streams[msgid] = RateGroup(f"msg{msgid}", 1e6 / interval_us)
        return True

    @property
    def link_stats(self) -> dict:
        """Counters for logging (plain JSON-able values)."""
        return {
            "received": self.received,
            "not_for_us": self.not_for_us,
            "own_echo": self.own_echo,
            "unknown": self.unknown,
            "unknown_types": dict(self.unknown_types),
            "silent": self.silent,
            "bad_packets": self.bad_packets,
            "lost": self.lost,
            "drop_rate_comm": self._drop_rate(),
            "handler_errors": self.handler_errors,
            "last_error": self.last_error,
            "commands": dict(self.commands_by_result),
            "commands_repeated": self.commands_repeated,
            "sent": self.sent,
            "sent_types": dict(self.sent_types),
            "peers": {f"{s}/{c}": t for (s, c), (t, _) in self.peers.items()},
        }

    # ------------------------------------------------------------------ input

    def handle(self, msg, now: float, sender_sysid: int | None = None,
               sender_compid: int | None = None) -> list:
        """Process one decoded message; the sender defaults to the message header's ids."""
        self.received += 1
        self._now = now
        name = msg.get_type()
        if name == "BAD_DATA":
            self.bad_packets += 1
            return []
        hdr = (msg.get_srcSystem(), msg.get_srcComponent())
        src = (hdr[0] if sender_sysid is None else sender_sysid,
               hdr[1] if sender_compid is None else sender_compid)
        self._track_loss(hdr, msg)
        if src == (self.sysid, self.compid):
            self.own_echo += 1
            return []
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        if ts not in (0, self.sysid) or tc not in (0, self.compid):
            self.not_for_us += 1
            return []
        try:
            out = self._dispatch(name, msg, now, src)
        except Exception as exc:   # untrusted input must never take the vehicle down
            self.handler_errors += 1
            self.last_error = f"{name}: {exc!r}"
            out = []
            if name in ("COMMAND_LONG", "COMMAND_INT"):
                out = [self._ack(msg.command, MAV_RESULT_FAILED, src)]
                self._count_result(MAV_RESULT_FAILED)
        out.extend(self._drain_events(now))
        return self._sending(out)

    def _dispatch(self, name: str, msg, now: float, src: Peer) -> list:
        if name in ("COMMAND_LONG", "COMMAND_INT"):
            return self._on_command(Command.from_message(msg), now, src)
        if name in _MISSION_TYPES:
            return self.mission.handle(msg, now, src)
        if name in _PARAM_TYPES:
            return self.params.handle(msg, now, src)
        if name == "SET_MODE":
            return self._on_set_mode(msg, now, src)
        if name == "REQUEST_DATA_STREAM":
            return self._data_streams(msg)
        if name == "PING":
            self.silent += 1
            if msg.target_system == 0 and msg.target_component == 0:    # a request: answer the sender
                return [self._mav.ping_encode(msg.time_usec, msg.seq, src[0], src[1])]
            return []
        if name in _SILENT_TYPES:
            self.silent += 1
            if name == "HEARTBEAT":
                self.peers[src] = (now, msg.type)
            elif name == "TIMESYNC" and msg.tc1 == 0:   # a request: answer with our time [ns]
                return [self._mav.timesync_encode(time_ns(now), msg.ts1)]
            return []
        self.unknown += 1
        self.unknown_types[name] = self.unknown_types.get(name, 0) + 1
        return []

    def _data_streams(self, msg) -> list:
        """DATA_STREAM for the requested group (every group for MAV_DATA_STREAM_ALL): its fastest rate."""
        ids = sorted(DATA_STREAM_GROUPS) if msg.req_stream_id == 0 else [msg.req_stream_id]
        out = []
        for sid in ids:
            msgids = DATA_STREAM_GROUPS.get(sid)
            if msgids is None:
                continue
            periods = [self._streams[m].period_us for m in msgids if self._streams.get(m) is not None]
            hz = int(round(1e6 / min(periods))) if periods else 0
            out.append(self._mav.data_stream_encode(sid, min(hz, UINT16_MAX), 1 if periods else 0))
        return out

    def update_outputs(self, u, thrust_n: float, thrust_max_n: float, eta_d, ref_p, pos_err=None, f_hat=None,
                       tau_hat=None, progress=None) -> None:
        """The controller's last outputs (the app sets them at 250 Hz): SERVO_OUTPUT_RAW, VFR_HUD's
        throttle, NAV_CONTROLLER_OUTPUT and the DEBUG_VECTs read them."""
        o = self.outputs
        o.u, o.thrust_n, o.thrust_max_n, o.eta_d, o.ref_p, o.valid = u, thrust_n, thrust_max_n, eta_d, ref_p, True
        if pos_err is not None:
            o.pos_err, o.f_hat, o.tau_hat = pos_err, f_hat, tau_hat
        if progress is not None:
            o.progress = progress

    def _track_loss(self, hdr: Peer, msg) -> None:
        if hdr[0] == 0:            # never packed (built in-process): no sequence number
            return
        seq = msg.get_seq()
        last = self._last_seq.get(hdr)
        self._last_seq[hdr] = seq
        if last is not None:
            gap = (seq - last - 1) % 256
            if gap < 128:          # larger gaps are duplicates or reordering, not loss
                self.lost += gap

    def _drop_rate(self) -> int:
        total = self.received + self.lost
        return int(round(10000 * self.lost / total)) if total else 0

    # ------------------------------------------------------------------ commands

    def _on_command(self, cmd: Command, now: float, src: Peer) -> list:
        handler = self._commands.get(cmd.command)
        if handler is None:
            self._count_result(MAV_RESULT_UNSUPPORTED)
            return [self._ack(cmd.command, MAV_RESULT_UNSUPPORTED, src)]
        query = cmd.command in _QUERY_COMMANDS
        slot = (src, cmd.command)
        if not query and cmd.frame is None and cmd.confirmation > 0:
            prev = self._answered.get(slot)
            if prev is not None and prev[0] == cmd.key() and now - prev[2] <= self.cfg.confirm_window_s:
                self.commands_repeated += 1
                self._count_result(prev[1])
                job = self._jobs.get(cmd.command)
                progress = job.progress if prev[1] == MAV_RESULT_IN_PROGRESS and job is not None else 0
                return [self._ack(cmd.command, prev[1], src, progress)]
        result, reason, extra = handler(cmd, now, src)
        result = int(result)
        self._count_result(result)
        if not query:
            self._answered[slot] = (cmd.key(), result, now)
        out = [self._ack(cmd.command, result, src)]
        if result not in (MAV_RESULT_ACCEPTED, MAV_RESULT_UNSUPPORTED, MAV_RESULT_IN_PROGRESS) and reason \
                and not query:
            out.extend(self._statustext(reason, MAV_SEVERITY_WARNING))
        out.extend(extra)
        return out

    def _cmd_preflight_storage(self, cmd: Command, now: float, src: Peer) -> _Outcome:
        op = cmd.params[0]
        if op not in (0.0, 1.0, 2.0):
            return MAV_RESULT_DENIED, f"preflight storage: param1 must be 0, 1 or 2, got {op}", []
        result, text = self.params.storage(int(op), now)
        out = self._statustext(text, MAV_SEVERITY_INFO) if result == MAV_RESULT_ACCEPTED and text else []
        return result, text, out

    def _cmd_arm_disarm(self, cmd: Command, now: float, src: Peer) -> _Outcome:
        p1, p2 = cmd.params[0], cmd.params[1]
        if p1 not in (0.0, 1.0):       # NaN fails this too
            return MAV_RESULT_DENIED, f"arm/disarm: param1 must be 1 or 0, got {p1}", []
        if p1 == 1.0 and self.calibration is not None and self.calibration.running:
            return MAV_RESULT_TEMPORARILY_REJECTED, "arm: calibration in progress", []
        if p1 == 1.0:
            force = p2 in (FORCE_MAGIC, ARDUPILOT_ARM_FORCE)
            result, text = self.sup.arm(now, self.state, force=force)
        else:
            result, text = self.sup.disarm(now, force=p2 == FORCE_MAGIC)
        return result, text, []

    def _cmd_calibration(self, cmd: Command, now: float, src: Peer) -> _Outcome:
        result, text = self.calibration.request(cmd.params, now)
        if result == MAV_RESULT_IN_PROGRESS:
            self._jobs[cmd.command] = _Job(cmd.command, src, cmd.key(), self.calibration.poll,
                                           now + self.cfg.progress_period_s)
        return result, text, []

    def _poll_jobs(self, now: float) -> list:
        """Progress and final answers of the long-running commands (see the module doc)."""
        out = []
        for cid, job in list(self._jobs.items()):
            final, job.progress = job.poll(now)
            if final is not None:
                del self._jobs[cid]
                self._count_result(final)
                slot = (job.dst, cid)
                prev = self._answered.get(slot)
                if prev is not None and prev[0] == job.key:     # a late retransmission gets the result
                    self._answered[slot] = (job.key, final, now)
                out.append(self._ack(cid, final, job.dst, 100 if final == MAV_RESULT_ACCEPTED else job.progress))
            elif now >= job.next_report:
                job.next_report = now + self.cfg.progress_period_s
                out.append(self._ack(cid, MAV_RESULT_IN_PROGRESS, job.dst, job.progress))
        return out

    def _takeoff_alt(self, cmd: Command) -> tuple[float | None, int, str]:
        """(altitude above home or None for the default, MAV_RESULT, reason)."""
        z = cmd.params[6]
        if math.isnan(z):
            return None, MAV_RESULT_ACCEPTED, ""
        frame = cmd.frame
        home = self.sup.cfg.home
        if frame is None or frame in (mi.MAV_FRAME_GLOBAL_RELATIVE_ALT, mi.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            alt = z
        elif frame in (mi.MAV_FRAME_GLOBAL, mi.MAV_FRAME_GLOBAL_INT):
            alt = z - self.cfg.home_lla[2]
        elif frame == mi.MAV_FRAME_LOCAL_NED:
            alt = home[2] - z
        else:
            return None, MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME, f"takeoff: frame {frame} not supported"
        if not math.isfinite(alt) or alt < 0 or alt > self.cfg.max_takeoff_alt:
            return None, MAV_RESULT_DENIED, f"takeoff: altitude {alt:.1f} m out of range"
        return (alt if alt > 0 else None), MAV_RESULT_ACCEPTED, ""

    def _cmd_takeoff(self, cmd: Command, now: float, src: Peer) -> _Outcome:
        alt, result, reason = self._takeoff_alt(cmd)
        if result != MAV_RESULT_ACCEPTED:
            return result, reason, []
        if self.state is None:
            return MAV_RESULT_DENIED, "takeoff: no state estimate", []
        result, text = self.sup.takeoff(now, self.state, alt)
        return result, text, []

    def _cmd_mission_start(self, cmd: Command, now: float, src: Peer) -> _Outcome:
        p1 = cmd.params[0]
        if math.isnan(p1) or p1 < 0:
            first = None
        else:
            first = _as_int(p1)
            if first is None:
                return MAV_RESULT_DENIED, f"mission start: bad first item {p1}", []
        if self.state is None:
            return MAV_RESULT_DENIED, "mission: no state estimate", []
        result, text = self.sup.start_mission(now, self.state, first)
        if result == Result.ACCEPTED:
            self._mission_phase = MISSION_STATE_ACTIVE
        return result, text, []

    def _cmd_set_mode(self, cmd: Command, now: float, src: Peer) -> _Outcome:
        p1, p2, p3 = cmd.params[0], cmd.params[1], cmd.params[2]
        base, main = _as_int(p1), _as_int(p2)
        sub = 0 if math.isnan(p3) else _as_int(p3)
        if base is None or main is None or sub is None or base < 0 or main < 0 or sub < 0:
            return MAV_RESULT_DENIED, f"set mode: bad parameters {p1}, {p2}, {p3}", []
        if main >= 1 << 16:            # a packed custom_mode in param2
            main, sub = modes.unpack(main)
        return self._set_mode(base, main, sub, now)

    def _on_set_mode(self, msg, now: float, src: Peer) -> list:
        main, sub = modes.unpack(msg.custom_mode)
        result, reason, _ = self._set_mode(msg.base_mode, main, sub, now)
        self._count_result(result)
        out = [self._ack(MAV_CMD_DO_SET_MODE, result, src)]
        if result != MAV_RESULT_ACCEPTED and reason:
            out.extend(self._statustext(reason, MAV_SEVERITY_WARNING))
        return out

    def _set_mode(self, base: int, main: int, sub: int, now: float) -> _Outcome:
        if not base & modes.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return MAV_RESULT_DENIED, "set mode: only custom (PX4) modes are supported", []
        mode = modes.from_main_sub(main, sub)
        if mode is None:
            return MAV_RESULT_DENIED, f"set mode: mode {main}/{sub} not available", []
        result, text = self.enter_mode(mode, now)
        return result, text, []

    def enter_mode(self, mode: Mode, now: float) -> tuple[int, str]:
        """Switch the Supervisor to `mode` (no-op if it is in it already): (MAV_RESULT, reason)."""
        sup = self.sup
        if mode == sup.mode:
            return MAV_RESULT_ACCEPTED, f"already in {modes.name(mode)}"
        s = self.state
        if s is None and (sup.armed or mode != Mode.HOLD):
            return MAV_RESULT_DENIED, f"{modes.name(mode)}: no state estimate"
        if mode == Mode.HOLD:
            result, text = sup.hold(now, s)
        elif mode == Mode.TAKEOFF:
            result, text = sup.takeoff(now, s, None)
        elif mode == Mode.MISSION:
            result, text = sup.start_mission(now, s, None)
            if result == Result.ACCEPTED:
                self._mission_phase = MISSION_STATE_ACTIVE
        elif mode == Mode.LAND:
            result, text = sup.land(now, s)
        else:
            result, text = sup.rtl(now, s)
        return int(result), text

    def _cmd_land(self, cmd: Command, now: float, src: Peer) -> _Outcome:
        if self.state is None:
            return MAV_RESULT_DENIED, "land: no state estimate", []
        result, text = self.sup.land(now, self.state)
        return result, text, []

    def _cmd_rtl(self, cmd: Command, now: float, src: Peer) -> _Outcome:
        if self.state is None:
            return MAV_RESULT_DENIED, "RTL: no state estimate", []
        result, text = self.sup.rtl(now, self.state)
        return result, text, []

    def _cmd_set_mission_current(self, cmd: Command, now: float, src: Peer) -> _Outcome:
        p1 = cmd.params[0]
        seq = _as_int(p1)
        if seq is None or seq < -1:
            return MAV_RESULT_DENIED, f"set current: bad item {p1}", []
        if seq >= 0:
            if not self.mission.valid_current(seq) or not self.sup.set_current(seq, now, self.state):
                return MAV_RESULT_DENIED, f"Mission: no item {seq} to set current", []
        self._current_dirty = True         # success is announced by MISSION_CURRENT (once)
        return MAV_RESULT_ACCEPTED, "", []

    def _cmd_request_message(self, cmd: Command, now: float, src: Peer) -> _Outcome:
        msgid = _as_int(cmd.params[0])
        if msgid is None or msgid < 0:
            return MAV_RESULT_DENIED, "", []
        build = self._one_shot.get(msgid)
        if build is None:
            return MAV_RESULT_UNSUPPORTED, "", []
        msg = build(now)
        if msg is None:                # e.g. attitude before the first state estimate
            return MAV_RESULT_TEMPORARILY_REJECTED, "", []
        return MAV_RESULT_ACCEPTED, "", msg if isinstance(msg, list) else [msg]

    def _cmd_capabilities(self, cmd: Command, now: float, src: Peer) -> _Outcome:
        return MAV_RESULT_ACCEPTED, "", [self._autopilot_version(now)]

    def _cmd_get_home(self, cmd: Command, now: float, src: Peer) -> _Outcome:
        return MAV_RESULT_ACCEPTED, "", [self._home_position(now)]

    def _cmd_set_message_interval(self, cmd: Command, now: float, src: Peer) -> _Outcome:
        msgid, interval = _as_int(cmd.params[0]), cmd.params[1]
        if msgid is None or not math.isfinite(interval) or (interval < 0 and interval != -1):
            return MAV_RESULT_DENIED, f"message interval: bad parameters {cmd.params[0]}, {interval}", []
        if not self.set_interval(msgid, interval):
            return MAV_RESULT_UNSUPPORTED, "", []
        return MAV_RESULT_ACCEPTED, "", []

    def _cmd_get_message_interval(self, cmd: Command, now: float, src: Peer) -> _Outcome:
        msgid = _as_int(cmd.params[0])
        if msgid is None or not 0 <= msgid <= 0xFFFF:
            return MAV_RESULT_DENIED, "", []
        if msgid in self._streams:
            interval = self.interval_us(msgid)
            interval = -1 if interval is None else interval
        else:
            interval = 0               # not available
        return MAV_RESULT_ACCEPTED, "", [self._mav.message_interval_encode(msgid, clamp_int(interval, *INT32))]

    def _ack(self, command: int, result: int, dst: Peer, progress: int = 0):
        return self._mav.command_ack_encode(command, int(result), progress, 0, dst[0], dst[1])

    def _count_result(self, result: int) -> None:
        key = RESULT_NAMES.get(int(result), str(int(result)))
        self.commands_by_result[key] = self.commands_by_result.get(key, 0) + 1

    # ------------------------------------------------------------------ mission server hooks

    def _on_plan_replaced(self, mission_type: int, items) -> None:
        if mission_type == mi.MAV_MISSION_TYPE_FENCE:
            try:
                self.sup.set_fence(fence_from_items(list(items), self.cfg.home_lla[:2]))
            except ValueError as exc:       # checked at upload; a fence we cannot read keeps none
                self.sup.set_fence(Geofence())
                self.sup.text(f"fence not used: {exc}", MAV_SEVERITY_WARNING)
            return
        if mission_type != mi.MAV_MISSION_TYPE_MISSION:
            return
        self.sup.set_plan(list(items))
        if self.sup.flying_replaced_plan is None:     # a mission in flight keeps its phase (ACTIVE)
            self._mission_phase = MISSION_STATE_NOT_STARTED
        self._current_dirty = True

    def _on_mission_set_current(self, seq: int) -> bool:
        ok = self.sup.set_current(seq, self._now, self.state)
        if ok:
            self._current_dirty = True     # MISSION_CURRENT goes out even if seq was current already
        return ok

    # ------------------------------------------------------------------ output

    def tick(self, now: float) -> list:
        """Messages due at `now`: protocol retries, supervisor events, then the streams that are due."""
        out = self.mission.tick(now)
        answers = self._poll_jobs(now) if self._jobs else []
        out.extend(self.params.tick(now))
        # what a job said while finishing (its result text) goes out before the job's final ACK
        out.extend(self._drain_events(now))
        out.extend(answers)
        sent_now = {m.get_msgId() for m in out}
        now_us = int(round(now * 1e6))
        for msgid, group in self._streams.items():
            if group is None or not group.due(now_us) or msgid in sent_now:
                continue
            msg = self._builders[msgid](now)
            if isinstance(msg, list):          # a group sent together (the DEBUG_VECTs)
                out.extend(msg)
            elif msg is not None:
                out.append(msg)
        return self._sending(out)

    def _sending(self, out: list) -> list:
        for m in out:
            name = m.get_type()
            self.sent_types[name] = self.sent_types.get(name, 0) + 1
        self.sent += len(out)
        return out

    def _drain_events(self, now: float) -> list:
        """Supervisor events since the last call, as messages (the link reads `events` with a cursor; if
        the owner truncates the list, it must do so right after `tick`)."""
        events: list[Event] = self.sup.events
        if len(events) < self._event_cursor:
            self._event_cursor = 0
        new = events[self._event_cursor:]
        self._event_cursor = len(events)
        out: list = []
        heartbeat = ext_state = False
        current, self._current_dirty = self._current_dirty, False
        for ev in new:
            kind = ev.kind
            if kind == "text":
                out.extend(self._statustext(str(ev.value), ev.severity))
            elif kind == "reached":
                out.append(self._mav.mission_item_reached_encode(int(ev.value)))
            elif kind in ("current", "mission_done"):
                if kind == "mission_done":
                    self._mission_phase = MISSION_STATE_COMPLETE
                current = True
            elif kind == "mode":
                if ev.value == Mode.MISSION:
                    self._mission_phase = MISSION_STATE_ACTIVE
                elif self._mission_phase == MISSION_STATE_ACTIVE:
                    self._mission_phase = MISSION_STATE_PAUSED
                heartbeat = current = True
            elif kind == "armed":
                heartbeat = True
            elif kind == "landed":
                ext_state = True
        if heartbeat:
            out.append(self._heartbeat(now))
        if ext_state:
            out.append(self._extended_sys_state(now))
        if current:
            out.append(self._mission_current(now))
        return out

    def _statustext(self, text: str, severity: int) -> list:
        """STATUSTEXT, chunked (MAVLink 2 id/chunk_seq) when longer than 50 bytes."""
        data = text.encode("utf-8", errors="replace")
        if len(data) <= 50:
            return [self._mav.statustext_encode(severity, data)]
        self._statustext_id = self._statustext_id % UINT16_MAX + 1
        chunks = [data[i:i + 50] for i in range(0, len(data), 50)]
        if len(chunks[-1]) == 50:
            chunks.append(b"")         # the last chunk must carry the terminating NUL
        return [self._mav.statustext_encode(severity, c, self._statustext_id, i)
                for i, c in enumerate(chunks)]

    # ------------------------------------------------------------------ message builders

    def _fresh(self, now: float) -> bool:
        s = self.state
        return s is not None and s.is_finite() and now - s.t <= self.sup.cfg.state_timeout_s

    def _usable_state(self) -> VehicleState | None:
        s = self.state
        return s if s is not None and s.is_finite() else None

    @staticmethod
    def _boot_ms(now: float) -> int:
        return boot_ms(now)

    def _heartbeat(self, now: float):
        base, custom = modes.encode(self.sup.mode, self.sup.armed)
        if self.state is None:
            status = MAV_STATE_BOOT
        elif self.calibration is not None and self.calibration.running:
            status = MAV_STATE_CALIBRATING
        elif self.sup.armed:
            status = MAV_STATE_ACTIVE if self._fresh(now) else MAV_STATE_CRITICAL
        else:
            status = MAV_STATE_STANDBY
        return self._mav.heartbeat_encode(MAV_TYPE_QUADROTOR, MAV_AUTOPILOT_PX4, base, custom, status, 3)

    def _sys_status(self, now: float):
        present = enabled = self.cfg.sensors
        health = present & ~ESTIMATE_BITS
        if self._fresh(now):
            health |= present & ESTIMATE_BITS
        # the geofence: present with one to keep to, enabled when a breach does something, healthy unless
        # breached (healthy too when absent: MAVProxy reports any unhealthy bit as "fence breach")
        sup = self.sup
        if sup.fence_active:
            present |= SENSOR_GEOFENCE
            if sup.cfg.fence_action != 0:
                enabled |= SENSOR_GEOFENCE
        if sup.fence_breach is None:
            health |= SENSOR_GEOFENCE
        b = self.outputs.battery
        volt, amps, left = (UINT16_MAX, -1, -1) if b is None else (
            clamp_int(b.voltage_v * 1000.0, 0, UINT16_MAX - 1), clamp_int(b.current_a * 100.0, -1, 32767),
            clamp_int(100.0 * b.remaining, 0, 100))
        return self._mav.sys_status_encode(
            present, enabled, health, 0,
            volt, amps, left,
            min(self._drop_rate(), 10000), min(self.bad_packets, UINT16_MAX), 0, 0, 0, 0)

    def _attitude(self, now: float):
        s = self._usable_state()
        if s is None:
            return None
        w, x, y, z = s.q
        roll, pitch, yaw = euler_from_quaternion(w, x, y, z)
        return self._mav.attitude_encode(self._boot_ms(now), roll, pitch, yaw, *s.omega)

    def _local_position(self, now: float):
        s = self._usable_state()
        if s is None:
            return None
        return self._mav.local_position_ned_encode(self._boot_ms(now), *s.p, *s.v)

    def _global_position(self, now: float):
        s = self._usable_state()
        if s is None:
            return None
        home = self.sup.cfg.home
        lat, lon, alt = ned_to_lla(self.cfg.home_lla, home, s.p)
        w, x, y, z = s.q
        yaw = math.degrees(euler_from_quaternion(w, x, y, z)[2]) % 360.0
        hdg = clamp_int(yaw * 100.0, 0, 36000) % 36000
        i32, i16 = (-(2 ** 31), 2 ** 31 - 1), (-(2 ** 15), 2 ** 15 - 1)
        return self._mav.global_position_int_encode(
            self._boot_ms(now), _clamp_int(lat * 1e7, *i32), _clamp_int(lon * 1e7, *i32),
            _clamp_int(alt * 1000.0, *i32), _clamp_int((home[2] - s.p[2]) * 1000.0, *i32),
            _clamp_int(s.v[0] * 100.0, *i16), _clamp_int(s.v[1] * 100.0, *i16),
            _clamp_int(s.v[2] * 100.0, *i16), hdg)

    def _extended_sys_state(self, now: float):
        return self._mav.extended_sys_state_encode(0, int(self.sup.landed))   # vtol_state UNDEFINED

    def _home_position(self, now: float):
        home = self.sup.cfg.home
        lat, lon, alt = self.cfg.home_lla
        i32 = (-(2 ** 31), 2 ** 31 - 1)
        return self._mav.home_position_encode(
            _clamp_int(lat * 1e7, *i32), _clamp_int(lon * 1e7, *i32), _clamp_int(alt * 1000.0, *i32),
            float(home[0]), float(home[1]), float(home[2]), [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
            time_us(now))

    def _mission_current(self, now: float):
        flown = self.sup.flying_replaced_plan
        n = len(self.mission.plan()) if flown is None else flown
        state = self._mission_phase if n else MISSION_STATE_NO_MISSION
        mode = MISSION_MODE_IN_MISSION if self.sup.mode == Mode.MISSION else MISSION_MODE_SUSPENDED
        return self._mav.mission_current_encode(self.sup.current_seq & 0xFFFF, n if n else UINT16_MAX,
                                                state, mode)

    def _gps_global_origin(self, now: float):
        """The geodetic position of the local NED origin (MAVSDK's get_gps_global_origin)."""
        lat, lon, alt = ned_to_lla(self.cfg.home_lla, self.sup.cfg.home, (0.0, 0.0, 0.0))
        i32 = (-(2 ** 31), 2 ** 31 - 1)
        return self._mav.gps_global_origin_encode(_clamp_int(lat * 1e7, *i32), _clamp_int(lon * 1e7, *i32),
                                                  _clamp_int(alt * 1000.0, *i32), time_us(now))

    def _autopilot_version(self, now: float):
        major, minor, patch = self.cfg.sw_version
        version = (major & 0xFF) << 24 | (minor & 0xFF) << 16 | (patch & 0xFF) << 8 | 0xFF  # release
        return self._mav.autopilot_version_encode(
            self.cfg.capabilities, version, version, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0,
            0x5155_4156_0000_0000 | self.sysid)   # uid: "QUAV" + sysid

