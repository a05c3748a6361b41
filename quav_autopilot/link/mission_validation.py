"""Default per-item validator for the mission server (replaceable by the autopilot's own)."""
from __future__ import annotations

import math
from collections.abc import Collection, Mapping

from . import mission_items as mi

DEFAULT_COMMANDS: Mapping[int, frozenset[int]] = {
    mi.MAV_MISSION_TYPE_MISSION: frozenset({
        mi.MAV_CMD_NAV_WAYPOINT, mi.MAV_CMD_NAV_LOITER_UNLIM, mi.MAV_CMD_NAV_LOITER_TIME,
        mi.MAV_CMD_NAV_RETURN_TO_LAUNCH, mi.MAV_CMD_NAV_LAND, mi.MAV_CMD_NAV_TAKEOFF,
        mi.MAV_CMD_CONDITION_DELAY, mi.MAV_CMD_DO_JUMP, mi.MAV_CMD_DO_CHANGE_SPEED,
        *range(mi.MAV_CMD_WAYPOINT_USER_1, mi.MAV_CMD_USER_1 + 5),  # 31000..31014
    }),
    mi.MAV_MISSION_TYPE_FENCE: frozenset(range(mi.MAV_CMD_NAV_FENCE_RETURN_POINT,
                                               mi.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION + 1)),
    mi.MAV_MISSION_TYPE_RALLY: frozenset({mi.MAV_CMD_NAV_RALLY_POINT}),
}

DEFAULT_FRAMES = frozenset({
    mi.MAV_FRAME_GLOBAL, mi.MAV_FRAME_LOCAL_NED, mi.MAV_FRAME_MISSION,
    mi.MAV_FRAME_GLOBAL_RELATIVE_ALT, mi.MAV_FRAME_GLOBAL_INT, mi.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
})

# NaN is the spec's "use default" for yaw (param4) of these commands; QGC sends it.
DEFAULT_NAN_OK: Mapping[int, frozenset[int]] = {
    cmd: frozenset({4}) for cmd in (
        mi.MAV_CMD_NAV_WAYPOINT, mi.MAV_CMD_NAV_LOITER_UNLIM, mi.MAV_CMD_NAV_LOITER_TURNS,
        mi.MAV_CMD_NAV_LOITER_TIME, mi.MAV_CMD_NAV_LAND, mi.MAV_CMD_NAV_TAKEOFF)
}


class ItemValidator:
    """Callable `validate(item) -> MAV_MISSION_RESULT` over configurable commands and frames.

    commands: mission_type -> accepted command ids; frames: accepted MAV_FRAMEs;
    nan_ok: command -> param indices (1..4) where NaN is allowed. Infinity is never allowed.
    """

    def __init__(self, commands: Mapping[int, Collection[int]] | None = None,
                 frames: Collection[int] | None = None,
                 nan_ok: Mapping[int, Collection[int]] | None = None) -> None:
        self.commands = {k: frozenset(v) for k, v in (commands or DEFAULT_COMMANDS).items()}
        self.frames = frozenset(DEFAULT_FRAMES if frames is None else frames)
        self.nan_ok = {k: frozenset(v) for k, v in (DEFAULT_NAN_OK if nan_ok is None
                                                     else nan_ok).items()}

    def __call__(self, item: mi.MissionItem) -> int:
        if item.frame not in self.frames:
            return mi.MAV_MISSION_UNSUPPORTED_FRAME
        if item.command not in self.commands.get(item.mission_type, ()):
            return mi.MAV_MISSION_UNSUPPORTED
        nan_ok = self.nan_ok.get(item.command, ())
        for i, p in enumerate(item.params, start=1):
            if not math.isfinite(p) and not (math.isnan(p) and i in nan_ok):
                return mi.MAV_MISSION_INVALID_PARAM1 + i - 1
        if not math.isfinite(item.z):
            return mi.MAV_MISSION_INVALID_PARAM7
        if item.current not in (0, 1) or item.autocontinue not in (0, 1):
            return mi.MAV_MISSION_INVALID
        return mi.MAV_MISSION_ACCEPTED
