"""The autopilot's side of the GCS boundary: the records it publishes and the orders it executes.

`Vehicle` holds the latest immutable record of each topic (state, control outputs, IMU sample, IMU
offsets, home, battery), published by the autopilot at the rate each changes, and answers the GCS side's
`snapshot()` with one `link.snapshot.Snapshot` of them and the supervisor's status. It implements
`link.snapshot.Orders` over the Supervisor (and the calibration and failure-injection services, when
there are). Supervisor
events are taken from the supervisor once and queued for each reader: the GCS side (`take_events`) and
the log (`take_log_events`), so no list grows for the whole run.
"""
from __future__ import annotations

from collections import deque

from .guidance.geofence import Geofence
from .link.fence_encoding import fence_from_items
from .link.mavlink_ids import MAV_RESULT_DENIED, MAV_RESULT_UNSUPPORTED, MAV_SEVERITY_WARNING
from .link.snapshot import (DEFAULT_HOME_LLA, BatteryReading, ControlOutputs, Home, ImuOffsets, Snapshot)
from .runtime.supervisor import Event, Result, Supervisor

#: Events kept for a GCS side that does not take them (none attached): the oldest go first.
GCS_EVENT_BACKLOG = 10_000


class Vehicle:
    """Topics + orders over `supervisor`. calibration: a runtime.calibration.CalibrationService or None
    (PREFLIGHT_CALIBRATION is then UNSUPPORTED); log_events: keep events for `take_log_events`."""

    def __init__(self, supervisor: Supervisor, *, home_lla=DEFAULT_HOME_LLA, calibration=None,
                 log_events: bool = False, failure=None) -> None:
        self.sup = supervisor
        self.calibration = calibration
        self.failure = failure      # runtime.failure_injection.FailureInjection (None: INJECT_FAILURE unsupported)
        self.state = None
        self.control = ControlOutputs()
        self.imu = None
        self.imu_offsets = ImuOffsets()
        self.battery: BatteryReading | None = None
        self.home_lla = tuple(home_lla)
        self._home = Home(self.home_lla, supervisor.cfg.home)
        self._gcs_events: deque[Event] = deque(maxlen=GCS_EVENT_BACKLOG)
        self._log_events: list[Event] | None = [] if log_events else None
        self.failsafe = None            # runtime.failsafe.Failsafes: told of GCS heartbeats and mode changes
        self._state_fresh = None

    # ------------------------------------------------------------------ publishing (the autopilot)

    def publish_state(self, state) -> None:
        self.state = state

    def publish_control(self, control: ControlOutputs) -> None:
        self.control = control

    def publish_imu(self, sample) -> None:
        """The latest raw HIL_SENSOR record (HIGHRES_IMU applies the offsets when it is built)."""
        self.imu = sample

    def publish_imu_offsets(self, offsets: ImuOffsets) -> None:
        self.imu_offsets = offsets

    def publish_battery(self, reading: BatteryReading) -> None:
        self.battery = reading

    def publish_home(self, lla) -> None:
        self.home_lla = tuple(lla)

    def attach_failsafe(self, failsafe, state_fresh) -> None:
        """Tell `failsafe` (runtime.failsafe.Failsafes) of GCS heartbeats and let it judge GCS mode
        changes; state_fresh(now) says whether the state estimate is current."""
        self.failsafe, self._state_fresh = failsafe, state_fresh

    def _takeover(self, now: float) -> str | None:
        """A GCS asks for a mode: why not (a failsafe refuses it), or None (it ends the failsafe)."""
        fs = self.failsafe
        return None if fs is None else fs.takeover(now, self._state_fresh(now))

    def attach_calibration(self, service) -> None:
        """Serve PREFLIGHT_CALIBRATION with `service` (runtime.calibration.CalibrationService)."""
        self.calibration = service

    # ------------------------------------------------------------------ reading (the GCS side)

    def snapshot(self) -> Snapshot:
        sup = self.sup
        cal = self.calibration
        home = self._home
        if home.lla is not self.home_lla or home.ned is not sup.cfg.home:
            home = self._home = Home(self.home_lla, sup.cfg.home)
        return Snapshot(self.state, self.control, sup.status(), self.imu, self.imu_offsets, home, self.battery,
                        cal is not None and cal.run is not None)

    def _pull_events(self) -> None:
        new = self.sup.take_events()
        if new:
            self._gcs_events.extend(new)
            if self._log_events is not None:
                self._log_events.extend(new)

    def take_events(self) -> list[Event]:
        """Supervisor events since the GCS side's last call."""
        self._pull_events()
        out = list(self._gcs_events)
        self._gcs_events.clear()
        return out

    def take_log_events(self) -> list[Event]:
        """Supervisor events since the log's last call (none unless built with log_events)."""
        self._pull_events()
        if not self._log_events:
            return []
        out, self._log_events = self._log_events, []
        return out

    # ------------------------------------------------------------------ orders (link.snapshot.Orders)

    def arm(self, now: float, force: bool) -> tuple[int, str]:
        b = self.battery
        if not force and not self.sup.armed and b is not None and b.charge_state >= 3:
            # PX4's pre-arm check: no take-off on a pack at the battery failsafe's CRITICAL level or below
            return Result.DENIED, f"pre-arm: battery {'critical' if b.charge_state == 3 else 'emergency'} ({100 * b.remaining:.0f} %)"
        return self.sup.arm(now, self.state, force=force)

    def disarm(self, now: float, force: bool) -> tuple[int, str]:
        return self.sup.disarm(now, force=force)

    def takeoff(self, now: float, alt: float | None) -> tuple[int, str]:
        why = self._takeover(now)
        return (MAV_RESULT_DENIED, why) if why else self.sup.takeoff(now, self.state, alt)

    def hold(self, now: float) -> tuple[int, str]:
        why = self._takeover(now)
        return (MAV_RESULT_DENIED, why) if why else self.sup.hold(now, self.state)

    def start_mission(self, now: float, first: int | None) -> tuple[int, str]:
        why = self._takeover(now)
        return (MAV_RESULT_DENIED, why) if why else self.sup.start_mission(now, self.state, first)

    def land(self, now: float) -> tuple[int, str]:
        why = self._takeover(now)
        return (MAV_RESULT_DENIED, why) if why else self.sup.land(now, self.state)

    def rtl(self, now: float) -> tuple[int, str]:
        why = self._takeover(now)
        return (MAV_RESULT_DENIED, why) if why else self.sup.rtl(now, self.state)

    def set_current(self, seq: int, now: float | None) -> bool:
        return self.sup.set_current(seq, now, self.state)

    def load_plan(self, items: list) -> None:
        self.sup.set_plan(list(items))

    def load_fence(self, items: list) -> None:
        try:
            self.sup.set_fence(fence_from_items(list(items), self.home_lla[:2]))
        except ValueError as exc:       # checked at upload; a fence we cannot read keeps none
            self.sup.set_fence(Geofence())
            self.sup.text(f"fence not used: {exc}", MAV_SEVERITY_WARNING)

    def gcs_heartbeat(self, now: float) -> None:
        """A ground station (MAV_TYPE_GCS) sent a HEARTBEAT: the link-loss failsafe's clock."""
        if self.failsafe is not None:
            self.failsafe.gcs_heartbeat(now)

    def say(self, text: str, severity: int) -> None:
        self.sup.text(text, severity)

    def calibrate(self, params, now: float) -> tuple[int, str]:
        if self.calibration is None:
            return MAV_RESULT_UNSUPPORTED, ""
        return self.calibration.request(params, now)

    def calibration_progress(self, now: float) -> tuple[int | None, int]:
        return self.calibration.poll(now)

    def inject_failure(self, params, now: float) -> tuple[int, str]:
        if self.failure is None:
            return MAV_RESULT_UNSUPPORTED, ""
        return self.failure.request(params, now)

    def failure_progress(self, now: float) -> tuple[int | None, int]:
        return self.failure.poll(now)
