"""MAV_CMD_PREFLIGHT_CALIBRATION as a long-running command: a state machine, no I/O, no clock of its own.

A request picks one calibration from the command's parameters (param1 = 1: gyro; param5 = 4: simple,
still accelerometer; all seven 0: cancel the one running), then IMU samples feed it (`sample`) and the
GCS link polls it (`poll`) for the command's progress and final result. While it runs the vehicle speaks
PX4's calibration STATUSTEXT protocol as well ("[cal] calibration started: 2 gyro", "[cal] progress <N>",
"[cal] calibration done: gyro" / "failed: ..." / "cancelled"): QGroundControl and MAVSDK follow a PX4
calibration by those lines, other tools by the COMMAND_ACKs (IN_PROGRESS with progress, then the result).
The measured offsets become the CAL_GYRO0_* / CAL_ACC0_* parameters (set on board, broadcast).

Calibrations that need the vehicle turned by hand (6-sided accelerometer, magnetometer), or sensors the
autopilot does not use (barometer, RC, ESC, airspeed), are refused with a reason.
"""
from __future__ import annotations

import math
from typing import Callable, Mapping

from ..estimation.calibration import ImuCalibration

from ..link.mavlink_ids import (MAV_RESULT_ACCEPTED, MAV_RESULT_CANCELLED, MAV_RESULT_DENIED, MAV_RESULT_FAILED,
                               MAV_RESULT_IN_PROGRESS, MAV_RESULT_TEMPORARILY_REJECTED)
from ..link.mavlink_ids import MAV_SEVERITY_INFO as SEV_INFO, MAV_SEVERITY_WARNING as SEV_WARNING

PARAMS = {"gyro": ("CAL_GYRO0_XOFF", "CAL_GYRO0_YOFF", "CAL_GYRO0_ZOFF"),
          "accel": ("CAL_ACC0_XOFF", "CAL_ACC0_YOFF", "CAL_ACC0_ZOFF")}
_OUTCOMES = {MAV_RESULT_ACCEPTED: "done", MAV_RESULT_FAILED: "failed", MAV_RESULT_CANCELLED: "cancelled"}

# what each parameter slot of MAV_CMD_PREFLIGHT_CALIBRATION asks for, when it is not supported here
_REFUSED = {
    (0, 3.0): "gyro temperature calibration is not supported",
    (1, 1.0): "magnetometer calibration is not supported (no magnetometer in use)",
    (2, 1.0): "barometer calibration is not supported (no barometer in use)",
    (4, 1.0): "6-side accelerometer calibration needs the vehicle turned by hand: use simple (param5=4)",
    (4, 2.0): "level-horizon calibration is not supported",
    (4, 3.0): "accelerometer temperature calibration is not supported",
}


def kind_of(params) -> tuple[str | None, str]:
    """(calibration kind or "cancel" or None, reason when None) for the seven command parameters."""
    p = [0.0 if math.isnan(v) else float(v) for v in params]
    if all(v == 0.0 for v in p):
        return "cancel", ""
    asked = [(i, v) for i, v in enumerate(p) if v != 0.0]
    if len(asked) > 1:
        return None, "calibration: one sensor at a time"
    slot = asked[0]
    if slot == (0, 1.0):
        return "gyro", ""
    if slot == (4, 4.0):
        return "accel", ""
    return None, "calibration: " + _REFUSED.get(slot, f"param{slot[0] + 1}={slot[1]:g} is not supported")


class CalibrationService:
    """One calibration at a time (see the module doc).

    set_params({name: value}, now) -> None or why refused: sets parameters on board, all or none
    (ParamService.set_local).
    say(text, severity): STATUSTEXT. armed(): the vehicle's armed state. attitude(): the current attitude
    quaternion (w, x, y, z), or None without a state estimate. config: the autopilot's [imu] section.
    sample_timeout_s: a run with no new sample for this long (vehicle time) fails.
    """

    def __init__(self, *, set_params: Callable[[dict[str, float], float], str | None],
                 say: Callable[[str, int], None], armed: Callable[[], bool],
                 attitude: Callable[[], tuple | None], config: Mapping[str, float], g: float = 9.81,
                 sample_timeout_s: float = 1.0) -> None:
        self.set_params, self.say, self.armed, self.attitude = set_params, say, armed, attitude
        self.config, self.g, self.sample_timeout_s = config, g, sample_timeout_s
        self.run: ImuCalibration | None = None
        self.active = False             # IMU samples are wanted (a plain attribute: read per HIL_SENSOR)
        self._cancelled = False
        self._last_n = 0
        self._last_change = 0.0
        self._said_pct = 0
        self.results: dict[str, int] = {}          # final outcomes by name, for the log
        self.last_offsets: dict[str, tuple] = {}

    @property
    def running(self) -> str | None:
        return self.run.kind if self.run is not None else None

    def request(self, params, now: float) -> tuple[int, str]:
        """A MAV_CMD_PREFLIGHT_CALIBRATION: (MAV_RESULT, reason). IN_PROGRESS means a run started."""
        kind, why = kind_of(params)
        if kind == "cancel":
            if self.run is None:
                self.say("calibration: none running", SEV_INFO)
                return MAV_RESULT_ACCEPTED, "calibration: none running"
            self._cancelled = True
            self.active = False
            return MAV_RESULT_ACCEPTED, "calibration: cancelling"
        if kind is None:
            return MAV_RESULT_DENIED, why
        if self.run is not None:
            return MAV_RESULT_TEMPORARILY_REJECTED, f"calibration: {self.run.kind} calibration in progress"
        if self.armed():
            return MAV_RESULT_DENIED, "calibration: disarm first"
        q = self.attitude()
        if kind == "accel" and q is None:
            return MAV_RESULT_DENIED, "calibration: no attitude estimate (the accelerometer needs one)"
        duration = self.config["gyro_cal_s" if kind == "gyro" else "accel_cal_s"]
        self.run = ImuCalibration(kind, duration, g=self.g, attitude=q or (1.0, 0.0, 0.0, 0.0))
        self._cancelled = False
        self.active = True
        self._last_n, self._last_change, self._said_pct = 0, now, 0
        self.say(f"[cal] calibration started: 2 {kind}", SEV_INFO)
        return MAV_RESULT_IN_PROGRESS, ""

    def sample(self, t: float, accel, gyro) -> None:
        """One raw HIL_SENSOR sample (sample time t [s]); call only while `active`."""
        self.run.add(t, accel, gyro)

    def poll(self, now: float) -> tuple[int | None, int]:
        """(final MAV_RESULT or None while running, progress 0..100) of the run; (None, 0) without one."""
        run = self.run
        if run is None:
            return None, 0
        pct = int(run.progress * 100.0)
        if self._cancelled:
            return self._finish(MAV_RESULT_CANCELLED, "[cal] calibration cancelled", pct)
        if run.failure is not None:
            return self._finish(MAV_RESULT_FAILED, f"[cal] calibration failed: {run.failure}", pct)
        if run.n != self._last_n:
            self._last_n, self._last_change = run.n, now
        elif now - self._last_change > self.sample_timeout_s:
            return self._finish(MAV_RESULT_FAILED, "[cal] calibration failed: no IMU samples", pct)
        if not run.done:
            if pct >= self._said_pct + 10:
                self._said_pct = pct - pct % 10
                self.say(f"[cal] progress <{self._said_pct}>", SEV_INFO)
            return None, pct
        try:
            offsets = run.offsets()
        except ValueError as exc:
            return self._finish(MAV_RESULT_FAILED, f"[cal] calibration failed: {exc}", pct)
        why = self.set_params(dict(zip(PARAMS[run.kind], offsets)), now)
        if why is not None:
            return self._finish(MAV_RESULT_FAILED, f"[cal] calibration failed: {why}", pct)
        self.last_offsets[run.kind] = offsets
        unit = "rad/s" if run.kind == "gyro" else "m/s^2"
        self.say(f"{run.kind} offsets " + " ".join(f"{v:+.4f}" for v in offsets) + f" {unit}", SEV_INFO)
        return self._finish(MAV_RESULT_ACCEPTED, f"[cal] calibration done: {run.kind}", 100)

    def _finish(self, result: int, text: str, pct: int) -> tuple[int, int]:
        kind = self.run.kind
        self.run = None
        self._cancelled = False
        self.active = False
        self.say(text, SEV_INFO if result == MAV_RESULT_ACCEPTED else SEV_WARNING)
        key = f"{kind}:{_OUTCOMES[result]}"
        self.results[key] = self.results.get(key, 0) + 1
        return result, pct
