"""The commands that act on the vehicle, as handlers for `CommandServer`: each checks its parameters
against the snapshot and passes one order on (link/snapshot.py `Orders`).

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
  PREFLIGHT_STORAGE 245                 p1 0 read / 1 write / 2 reset the parameters (the parameter
                                        service's ``storage(op, now)``; only when it has one)
  PREFLIGHT_CALIBRATION 241             p1 1 gyro, p5 4 simple accelerometer, all 0 cancel: a long
                                        command (runtime/calibration.py; UNSUPPORTED without one)
  INJECT_FAILURE 420                    p1 FAILURE_UNIT, p2 FAILURE_TYPE, p3 instance: forwarded to the
                                        plant, a long command answered with the plant's verdict
                                        (runtime/failure_injection.py; DENIED while SYS_FAILURE_EN = 0)
  ====================================  ==============================================================

Navigation commands (takeoff, land, RTL, mission start) are ACCEPTED at once, as on PX4: their progress
is the flight mode, landed state and mission items, and MAVSDK's Action calls (which take the first
answer as the result) expect it. Bad parameters (NaN where a value is needed, out of range, not an
integer where one is meant) -> DENIED; supervisor refusals -> its Result, with a STATUSTEXT saying why.
"""
from __future__ import annotations

import math

from ..runtime.supervisor import Mode
from . import mission_items as mi
from . import modes
from .commands import Command, Outcome, Peer
from .mavlink_ids import (ARDUPILOT_ARM_FORCE, FORCE_MAGIC, MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_DO_SET_MISSION_CURRENT,
                          MAV_CMD_DO_SET_MODE, MAV_CMD_INJECT_FAILURE, MAV_CMD_MISSION_START, MAV_CMD_NAV_LAND,
                          MAV_CMD_NAV_RETURN_TO_LAUNCH, MAV_CMD_NAV_TAKEOFF, MAV_CMD_PREFLIGHT_CALIBRATION,
                          MAV_CMD_PREFLIGHT_STORAGE, MAV_RESULT_ACCEPTED, MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME,
                          MAV_RESULT_DENIED, MAV_RESULT_IN_PROGRESS, MAV_RESULT_TEMPORARILY_REJECTED,
                          MAV_SEVERITY_INFO)


def as_int(value: float) -> int | None:
    """`value` as an int if it is a finite whole number, else None."""
    if not math.isfinite(value) or value != math.floor(value):
        return None
    return int(value)


class VehicleCommands:
    """Handlers over `link` (the GcsLink: its snapshot `snap`, `orders`, `cfg`, `mission`, `say` and
    `current_changed()`); `storage(op, now)` the parameter service's, or None."""

    def __init__(self, link, storage=None) -> None:
        self.link = link
        self.storage = storage

    def handlers(self) -> dict:
        table = {
            MAV_CMD_COMPONENT_ARM_DISARM: self.arm_disarm,
            MAV_CMD_NAV_TAKEOFF: self.takeoff,
            MAV_CMD_MISSION_START: self.mission_start,
            MAV_CMD_DO_SET_MODE: self.set_mode,
            MAV_CMD_NAV_LAND: self.land,
            MAV_CMD_NAV_RETURN_TO_LAUNCH: self.rtl,
            MAV_CMD_DO_SET_MISSION_CURRENT: self.set_mission_current,
            MAV_CMD_PREFLIGHT_CALIBRATION: self.calibration,
            MAV_CMD_INJECT_FAILURE: self.inject_failure,
        }
        if self.storage is not None:
            table[MAV_CMD_PREFLIGHT_STORAGE] = self.preflight_storage
        return table

    @property
    def _state(self):
        return self.link.snap.state

    def preflight_storage(self, cmd: Command, now: float, src: Peer) -> Outcome:
        op = cmd.params[0]
        if op not in (0.0, 1.0, 2.0):
            return MAV_RESULT_DENIED, f"preflight storage: param1 must be 0, 1 or 2, got {op}", []
        result, text = self.storage(int(op), now)
        out = self.link.say(text, MAV_SEVERITY_INFO) if result == MAV_RESULT_ACCEPTED and text else []
        return result, text, out

    def arm_disarm(self, cmd: Command, now: float, src: Peer) -> Outcome:
        p1, p2 = cmd.params[0], cmd.params[1]
        if p1 not in (0.0, 1.0):       # NaN fails this too
            return MAV_RESULT_DENIED, f"arm/disarm: param1 must be 1 or 0, got {p1}", []
        if p1 == 1.0 and self.link.snap.calibrating:
            return MAV_RESULT_TEMPORARILY_REJECTED, "arm: calibration in progress", []
        if p1 == 1.0:
            result, text = self.link.orders.arm(now, p2 in (FORCE_MAGIC, ARDUPILOT_ARM_FORCE))
        else:
            result, text = self.link.orders.disarm(now, p2 == FORCE_MAGIC)
        return result, text, []

    def calibration(self, cmd: Command, now: float, src: Peer) -> Outcome:
        orders = self.link.orders
        result, text = orders.calibrate(cmd.params, now)
        if result == MAV_RESULT_IN_PROGRESS:
            self.link.commands.start_job(cmd, src, orders.calibration_progress, now)
        return result, text, []

    def inject_failure(self, cmd: Command, now: float, src: Peer) -> Outcome:
        orders = self.link.orders
        result, text = orders.inject_failure(cmd.params, now)
        if result == MAV_RESULT_IN_PROGRESS:
            self.link.commands.start_job(cmd, src, orders.failure_progress, now)
        return result, text, []

    def _takeoff_alt(self, cmd: Command) -> tuple[float | None, int, str]:
        """(altitude above home or None for the default, MAV_RESULT, reason)."""
        z = cmd.params[6]
        if math.isnan(z):
            return None, MAV_RESULT_ACCEPTED, ""
        frame = cmd.frame
        home = self.link.snap.home
        if frame is None or frame in (mi.MAV_FRAME_GLOBAL_RELATIVE_ALT, mi.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            alt = z
        elif frame in (mi.MAV_FRAME_GLOBAL, mi.MAV_FRAME_GLOBAL_INT):
            alt = z - home.lla[2]
        elif frame == mi.MAV_FRAME_LOCAL_NED:
            alt = home.ned[2] - z
        else:
            return None, MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME, f"takeoff: frame {frame} not supported"
        if not math.isfinite(alt) or alt < 0 or alt > self.link.cfg.max_takeoff_alt:
            return None, MAV_RESULT_DENIED, f"takeoff: altitude {alt:.1f} m out of range"
        return (alt if alt > 0 else None), MAV_RESULT_ACCEPTED, ""

    def takeoff(self, cmd: Command, now: float, src: Peer) -> Outcome:
        alt, result, reason = self._takeoff_alt(cmd)
        if result != MAV_RESULT_ACCEPTED:
            return result, reason, []
        if self._state is None:
            return MAV_RESULT_DENIED, "takeoff: no state estimate", []
        result, text = self.link.orders.takeoff(now, alt)
        return result, text, []

    def mission_start(self, cmd: Command, now: float, src: Peer) -> Outcome:
        p1 = cmd.params[0]
        if math.isnan(p1) or p1 < 0:
            first = None
        else:
            first = as_int(p1)
            if first is None:
                return MAV_RESULT_DENIED, f"mission start: bad first item {p1}", []
        if self._state is None:
            return MAV_RESULT_DENIED, "mission: no state estimate", []
        result, text = self.link.orders.start_mission(now, first)
        return result, text, []

    def set_mode(self, cmd: Command, now: float, src: Peer) -> Outcome:
        p1, p2, p3 = cmd.params[0], cmd.params[1], cmd.params[2]
        base, main = as_int(p1), as_int(p2)
        sub = 0 if math.isnan(p3) else as_int(p3)
        if base is None or main is None or sub is None or base < 0 or main < 0 or sub < 0:
            return MAV_RESULT_DENIED, f"set mode: bad parameters {p1}, {p2}, {p3}", []
        if main >= 1 << 16:            # a packed custom_mode in param2
            main, sub = modes.unpack(main)
        return self.mode_request(base, main, sub, now)

    def mode_request(self, base: int, main: int, sub: int, now: float) -> Outcome:
        """DO_SET_MODE or the legacy SET_MODE: (MAV_RESULT, reason, [])."""
        if not base & modes.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return MAV_RESULT_DENIED, "set mode: only custom (PX4) modes are supported", []
        mode = modes.from_main_sub(main, sub)
        if mode is None:
            return MAV_RESULT_DENIED, f"set mode: mode {main}/{sub} not available", []
        result, text = self.enter_mode(mode, now)
        return result, text, []

    def enter_mode(self, mode: Mode, now: float) -> tuple[int, str]:
        """Switch the vehicle to `mode` (no-op if it is in it already): (MAV_RESULT, reason)."""
        status = self.link.snap.status
        if mode == status.mode:
            return MAV_RESULT_ACCEPTED, f"already in {modes.name(mode)}"
        if self._state is None and (status.armed or mode != Mode.HOLD):
            return MAV_RESULT_DENIED, f"{modes.name(mode)}: no state estimate"
        orders = self.link.orders
        if mode == Mode.HOLD:
            result, text = orders.hold(now)
        elif mode == Mode.TAKEOFF:
            result, text = orders.takeoff(now, None)
        elif mode == Mode.MISSION:
            result, text = orders.start_mission(now, None)
        elif mode == Mode.LAND:
            result, text = orders.land(now)
        else:
            result, text = orders.rtl(now)
        return int(result), text

    def land(self, cmd: Command, now: float, src: Peer) -> Outcome:
        if self._state is None:
            return MAV_RESULT_DENIED, "land: no state estimate", []
        result, text = self.link.orders.land(now)
        return result, text, []

    def rtl(self, cmd: Command, now: float, src: Peer) -> Outcome:
        if self._state is None:
            return MAV_RESULT_DENIED, "RTL: no state estimate", []
        result, text = self.link.orders.rtl(now)
        return result, text, []

    def set_mission_current(self, cmd: Command, now: float, src: Peer) -> Outcome:
        p1 = cmd.params[0]
        seq = as_int(p1)
        if seq is None or seq < -1:
            return MAV_RESULT_DENIED, f"set current: bad item {p1}", []
        if seq >= 0:
            if not self.link.mission.valid_current(seq) or not self.link.orders.set_current(seq, now):
                return MAV_RESULT_DENIED, f"Mission: no item {seq} to set current", []
        self.link.current_changed()         # success is announced by MISSION_CURRENT (once)
        return MAV_RESULT_ACCEPTED, "", []


