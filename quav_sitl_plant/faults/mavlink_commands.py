"""MAV_CMD_INJECT_FAILURE from the autopilot, over the HIL link, as live faults of the plant.

The autopilot forwards a ground station's INJECT_FAILURE as a COMMAND_LONG in the datagram of an
actuator reply (quav_wire/hil_commands.py). `FaultCommands.handle` checks it, maps it with
`mavlink_map.translate` (PX4's FAILURE_UNIT x FAILURE_TYPE, fixed magnitudes) and schedules the faults
live at the plant time it arrived: they act from the step that begins then, as a Zenoh request does
(service.py). A command on a unit first clears what earlier commands on that unit injected (ids
``mavlink.<unit>.<instance>``), so a new type replaces the old one and FAILURE_TYPE_OK clears it.

The answer is a MAV_RESULT and a reason: ACCEPTED; UNSUPPORTED for a unit or type this plant does not
simulate (or any other command); DENIED for an unknown unit or type, a motor or sensor instance the
vehicle does not have, or too many faults. A refused command changes nothing.
"""
from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

from .catalogue import FaultError
from .mavlink_map import TYPE_NAMES, UNIT_NAMES, Unsupported, translate
from .schedule import MAX_FAULTS, FaultSchedule

MAV_CMD_INJECT_FAILURE = mavlink.MAV_CMD_INJECT_FAILURE
ACCEPTED, DENIED, UNSUPPORTED = mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_DENIED, mavlink.MAV_RESULT_UNSUPPORTED
RESULT_NAMES = {ACCEPTED: "ACCEPTED", DENIED: "DENIED", UNSUPPORTED: "UNSUPPORTED"}


class FaultCommands:
    """Counts what it was asked (`accepted`, `refused`) and keeps each answer's record for the log."""

    def __init__(self) -> None:
        self.accepted = 0
        self.refused = 0

    def handle(self, command: int, params, schedule: FaultSchedule, t_now: float) -> tuple[int, str, dict]:
        """(MAV_RESULT, reason, record) for one COMMAND_LONG arrived at plant time t_now."""
        record = {"origin": "mavlink", "command": int(command)}
        result, reason, done = self._handle(command, params, schedule, t_now, record)
        record.update(result=RESULT_NAMES.get(result, str(result)), **({"reason": reason} if reason else {}), **done)
        if result == ACCEPTED:
            self.accepted += 1
        else:
            self.refused += 1
        return result, reason, record

    def _handle(self, command: int, params, schedule: FaultSchedule, t_now: float, record: dict):
        if command != MAV_CMD_INJECT_FAILURE:
            return UNSUPPORTED, f"the plant takes INJECT_FAILURE (420) only, not command {command}", {}
        unit, type_, instance = params[0], params[1], params[2]
        record.update(unit=UNIT_NAMES.get(unit, _finite(unit)), type=TYPE_NAMES.get(type_, _finite(type_)),
                      instance=_finite(instance))
        try:
            faults, clear = translate(unit, type_, instance)
        except Unsupported as exc:
            return UNSUPPORTED, f"{exc.field}: {exc.problem}", {}
        except FaultError as exc:
            return DENIED, f"{exc.field}: {exc.problem}", {}
        present = {f.id for f, _ in schedule.pending} | set(schedule.active)
        cleared = [i for i in clear if i in present]
        if len(present) - len(cleared) + len(faults) > MAX_FAULTS:
            return DENIED, f"too many faults (at most {MAX_FAULTS} pending or active)", {}
        for fid in cleared:
            schedule.clear(fid, t_now)
        injected = [schedule.inject(f, t_now).id for f in faults]
        return ACCEPTED, "", {"injected": injected, "cleared": cleared}


def _finite(x: float) -> float | None:
    return x if x == x and abs(x) != float("inf") else None
