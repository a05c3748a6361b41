"""Mission items as neutral data, plus their MAVLink wire conversions.

Pure Python (no pymavlink import): messages are read by attribute and built through any
object with pymavlink's ``*_encode`` methods, so the GCS tools can share this module.
Constants are defined here because pymavlink 2.4.50's bundled common.xml is incomplete.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

# MAV_MISSION_RESULT
MAV_MISSION_ACCEPTED = 0
MAV_MISSION_ERROR = 1
MAV_MISSION_UNSUPPORTED_FRAME = 2
MAV_MISSION_UNSUPPORTED = 3
MAV_MISSION_NO_SPACE = 4
MAV_MISSION_INVALID = 5
MAV_MISSION_INVALID_PARAM1 = 6
MAV_MISSION_INVALID_PARAM2 = 7
MAV_MISSION_INVALID_PARAM3 = 8
MAV_MISSION_INVALID_PARAM4 = 9
MAV_MISSION_INVALID_PARAM5_X = 10
MAV_MISSION_INVALID_PARAM6_Y = 11
MAV_MISSION_INVALID_PARAM7 = 12
MAV_MISSION_INVALID_SEQUENCE = 13
MAV_MISSION_DENIED = 14
MAV_MISSION_OPERATION_CANCELLED = 15

# MAV_MISSION_TYPE
MAV_MISSION_TYPE_MISSION = 0
MAV_MISSION_TYPE_FENCE = 1
MAV_MISSION_TYPE_RALLY = 2
MAV_MISSION_TYPE_ALL = 255
PLAN_TYPES = (MAV_MISSION_TYPE_MISSION, MAV_MISSION_TYPE_FENCE, MAV_MISSION_TYPE_RALLY)

# MAV_FRAME
MAV_FRAME_GLOBAL = 0
MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_MISSION = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_FRAME_LOCAL_ENU = 4
MAV_FRAME_GLOBAL_INT = 5
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 6
MAV_FRAME_LOCAL_OFFSET_NED = 7
MAV_FRAME_BODY_NED = 8
MAV_FRAME_BODY_OFFSET_NED = 9
MAV_FRAME_GLOBAL_TERRAIN_ALT = 10
MAV_FRAME_GLOBAL_TERRAIN_ALT_INT = 11
MAV_FRAME_BODY_FRD = 12
MAV_FRAME_LOCAL_FRD = 20
MAV_FRAME_LOCAL_FLU = 21

GLOBAL_FRAMES = frozenset({0, 3, 5, 6, 10, 11})
LOCAL_FRAMES = frozenset({1, 4, 7, 8, 9, 12, 20, 21})

# MAV_CMD (the few the default validator knows)
MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_LOITER_UNLIM = 17
MAV_CMD_NAV_LOITER_TURNS = 18
MAV_CMD_NAV_LOITER_TIME = 19
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_CONDITION_DELAY = 112
MAV_CMD_DO_JUMP = 177
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_CMD_NAV_FENCE_RETURN_POINT = 5000
MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION = 5001
MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION = 5002
MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION = 5003
MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION = 5004
MAV_CMD_NAV_RALLY_POINT = 5100
MAV_CMD_WAYPOINT_USER_1 = 31000  # ..._5 = 31004
MAV_CMD_SPATIAL_USER_1 = 31005   # ..._5 = 31009
MAV_CMD_USER_1 = 31010           # ..._5 = 31014

INT32_MIN, INT32_MAX = -(2**31), 2**31 - 1


def position_scale(frame: int) -> float:
    """Factor between SI/degree x, y and the int32 x, y of MISSION_ITEM_INT for `frame`.

    Global frames: degE7 (also the non-INT ones, as flight stacks do); local: metres x 1e4;
    anything else (e.g. MAV_FRAME_MISSION): raw integers.
    """
    if frame in GLOBAL_FRAMES:
        return 1e7
    if frame in LOCAL_FRAMES:
        return 1e4
    return 1.0


class MissionItemError(ValueError):
    """An item that cannot be represented; `result` is the MAV_MISSION_RESULT to report."""

    def __init__(self, result: int, text: str) -> None:
        super().__init__(text)
        self.result = result


def _float_to_int32(frame: int, value: float, result: int) -> int:
    if not math.isfinite(value):
        raise MissionItemError(result, f"non-finite coordinate {value!r}")
    scaled = round(value * position_scale(frame))
    if not INT32_MIN <= scaled <= INT32_MAX:
        raise MissionItemError(result, f"coordinate {value!r} out of int32 range")
    return scaled


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One stored plan item, in MISSION_ITEM_INT form (x, y int32 scaled per `position_scale`)."""

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    mission_type: int = MAV_MISSION_TYPE_MISSION

    @property
    def params(self) -> tuple[float, float, float, float]:
        return (self.param1, self.param2, self.param3, self.param4)

    def position(self) -> tuple[float, float, float]:
        """(x, y, z) unscaled: degrees for global frames, metres for local frames."""
        s = position_scale(self.frame)
        return (self.x / s, self.y / s, self.z)

    def renumbered(self, seq: int, mission_type: int | None = None) -> MissionItem:
        mt = self.mission_type if mission_type is None else mission_type
        return replace(self, seq=seq, mission_type=mt)

    @classmethod
    def from_float(cls, seq: int, frame: int, command: int, x: float = 0.0, y: float = 0.0,
                   z: float = 0.0, **kw) -> MissionItem:
        """Build from unscaled x, y (degrees or metres), like a legacy MISSION_ITEM."""
        return cls(seq, frame, command, x=_float_to_int32(frame, x, MAV_MISSION_INVALID_PARAM5_X),
                   y=_float_to_int32(frame, y, MAV_MISSION_INVALID_PARAM6_Y), z=z, **kw)

    @classmethod
    def from_message(cls, msg) -> MissionItem:
        """From a decoded MISSION_ITEM_INT or legacy (float x/y) MISSION_ITEM.

        Raises MissionItemError when legacy x/y are non-finite or overflow int32.
        """
        legacy = msg.get_type() == "MISSION_ITEM"
        x, y = msg.x, msg.y
        if legacy:
            x = _float_to_int32(msg.frame, x, MAV_MISSION_INVALID_PARAM5_X)
            y = _float_to_int32(msg.frame, y, MAV_MISSION_INVALID_PARAM6_Y)
        return cls(seq=msg.seq, frame=msg.frame, command=msg.command, current=msg.current,
                   autocontinue=msg.autocontinue, param1=msg.param1, param2=msg.param2,
                   param3=msg.param3, param4=msg.param4, x=int(x), y=int(y), z=msg.z,
                   mission_type=getattr(msg, "mission_type", 0))

    def to_message(self, mav, target_system: int, target_component: int, *,
                   current: int | None = None):
        """MISSION_ITEM_INT addressed to the given ids, via `mav.mission_item_int_encode`."""
        return mav.mission_item_int_encode(
            target_system, target_component, self.seq, self.frame, self.command,
            self.current if current is None else current, self.autocontinue,
            self.param1, self.param2, self.param3, self.param4, self.x, self.y, self.z,
            self.mission_type)


def default_encoder():
    """A pymavlink MAVLink 2 object used only as a message factory (imported lazily)."""
    from pymavlink.dialects.v20 import common

    return common.MAVLink(None)
