"""The autopilot: state source -> supervisor (modes, mission) -> flight controller -> actuator message.

`Autopilot` owns no socket and reads no clock: the runner hands it HIL datagrams (`on_hil`) and sends
what comes back; it serves the GCS side (`gcs`, a link.gcs.GcsLink over `vehicle`) between steps. In
lockstep the run's clock is HIL_SENSOR.time_usec; in real time the runner passes its monotonic time to
`control_tick`. Work is split so that the actuator reply goes out first (`on_hil` returns it) and the
bookkeeping (`after_step`: logging, the records published for the GCS side) runs while the plant
integrates its step.
"""
from __future__ import annotations

import dataclasses
import os
from enum import Enum

from quav_wire import (MSG_ID_BATTERY_STATUS, MSG_ID_HEARTBEAT, MSG_ID_HIL_GPS, MSG_ID_HIL_SENSOR,
                       MSG_ID_HIL_STATE_QUATERNION, MSG_ID_ODOMETRY)
from quav_wire import Encoder, FrameParser, decode
from quav_wire.codec import HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP
from quav_wire.hil_commands import CRC_EXTRA as _CMD_CRC, EXTRA_MESSAGES as _CMD_MESSAGES
from quav_wire.hil_commands import MSG_ID_COMMAND_ACK, MSG_ID_COMMAND_LONG, MSG_ID_STATUSTEXT

from .config import AutopilotConfig, autopilot_config
from .control.cascade import FlightController, NonFiniteInput
from .control.config import ControllerConfig, controller_config
from .estimation.sources import PositionSmoother, SourceStats, from_ground_truth, from_odometry, imu_usable
from .estimation.inertial import InertialAided
from .estimation.state import VehicleState
from .link.mavlink_ids import MAV_AUTOPILOT_PX4, MAV_TYPE_QUADROTOR
from .link.mission_encoding import mission_from_items
from .link.modes import MAV_MODE_FLAG_AUTO_ENABLED, MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MAV_MODE_FLAG_SAFETY_ARMED
from .link.snapshot import BatteryReading, ControlOutputs, ImuOffsets
from .params import ParamDef, ParamService, ParamStore
from .runtime.battery_failsafe import BatteryFailsafe, BatteryFailsafeConfig
from .runtime.calibration import CalibrationService
from .runtime.clock import MonotonicClock, SampleClockSync, SimClock
from .runtime.failsafe import FailsafeConfig, Failsafes, imu_sample
from .runtime.failure_injection import FailureInjection
from .runtime.jitter import Backlog, HoldStretches, Jitter
from .runtime.rate_group import RateGroup
from .runtime.rotor_fdi import ACTIONS as FDI_ACTIONS, FdiConfig, RotorFdi
from .runtime.supervisor import Landed, Mode, Supervisor, SupervisorConfig
from .telemetry.tracking_stats import TrackingStats
from .vehicle import Vehicle

os.environ.setdefault("MAVLINK20", "1")

_PLAN_MODES = (Mode.MISSION, Mode.TAKEOFF, Mode.LAND, Mode.RTL)
#: The GCS side runs at 250 Hz: the runner serves it on this grid, the telemetry records are published on it.
GCS_PERIOD_US = 4000


class Autopilot:
    def __init__(self, cfg: AutopilotConfig, ctrl_cfg: ControllerConfig, log=None):
        self.cfg = cfg
        self.ctrl_cfg = ctrl_cfg
        self.controller = FlightController(ctrl_cfg)
        sup = self._take_supervisor_section(cfg)
        self.supervisor = Supervisor(SupervisorConfig(**sup), self._build_mission)
        # lost state, GCS link and GPS (runtime/failsafe.py): checked when due, flown while the state is gone
        self.failsafe = Failsafes(FailsafeConfig(**(cfg.failsafe or {})), self.supervisor, ctrl_cfg.g)
        self.failsafe.on_takeover = self._failsafe_takeover
        self.params = ParamStore({"controller": ctrl_cfg.raw, "autopilot": cfg.raw},
                                 {"controller": self._controller_config, "autopilot": self._autopilot_config})
        self.param_service = ParamService(self.params, armed=self._armed, on_change=self._param_changed,
                                          say=self.supervisor.text)
        self.clock = SimClock()
        self.clock_rt = MonotonicClock() if not cfg.lockstep else None
        self.new_state = False
        self.sync = SampleClockSync()
        self.jitter = Jitter()
        self.backlog = Backlog()           # real time: states passed over for a newer one (runner.py)
        # TCP is a byte stream; frames are decoded here, only those the step uses (once each); the
        # plant's answers to forwarded commands (COMMAND_ACK, STATUSTEXT) are CRC-checked as well
        self.parser = FrameParser(stream=cfg.transport == "tcp", decode=False, extra_messages=_CMD_MESSAGES)
        self.encoder = Encoder(cfg.sysid, cfg.compid)
        self.source_stats = SourceStats()
        self.smoother = PositionSmoother(cfg.position_smoothing) if cfg.position_smoothing < 1.0 else None
        # "ground_truth_imu": HIL_SENSOR propagates, HIL_STATE_QUATERNION corrects (estimation/inertial.py)
        self.inertial = InertialAided(g=ctrl_cfg.g) if cfg.state_source == "ground_truth_imu" else None
        self.control_group = RateGroup("control", ctrl_cfg.control_hz)
        self.state: VehicleState | None = None
        self.ref = None
        self.commands = (0.0, 0.0, 0.0, 0.0)
        self.running_control = False
        self.sensor_samples = 0
        self.stale_samples = 0          # control periods without a fresh state estimate
        self.held_commands = 0          # control periods without a new state: last command kept
        self.holds = HoldStretches()    # how long each run of held periods lasted
        self._ctrl_state_t: float | None = None   # time of the state the cascade last ran on
        self.backwards_samples = 0      # HIL samples whose time went backwards (refused)
        self.time_jumps = 0             # lockstep HIL samples too far ahead in time (dropped; runtime/clock.py)
        self.wrong_sysid = 0            # HIL frames from another system (dropped)
        self.control_errors = 0
        self.loop_errors: dict[str, int] = {}     # exceptions the run loops caught, by where (runner.py)
        self.last_loop_error: str | None = None
        self.plant_heartbeats = 0
        self.stats: TrackingStats | None = None
        self._mission_t0: float | None = None
        self._last_mission_summary: dict | None = None
        self._new_sample = False
        self.gcs = None           # the GCS side the runner serves (attach_gcs)
        self.recorder = None
        self.log = log
        self.log_group = RateGroup("log", cfg.log_rate_hz) if log is not None and cfg.log_rate_hz > 0 else None
        if log is not None:
            from .telemetry.recorder import ControlRecorder
            self.recorder = ControlRecorder(log)
        self._logged_plan = None        # the manoeuvre whose path is in the log
        self._ref_t = None              # time of the reference the last control step computed
        self._ref_logged_t = None       # ... and of the last one in /autopilot/reference_position
        self._ref_add = None if self.recorder is None else self.recorder.reference.add
        # the plant's pack, as its BATTERY_STATUS reports it (payload kept on the hot path, read after it)
        self._battery_payload: bytes | None = None
        self.battery_failsafe = BatteryFailsafe(BatteryFailsafeConfig.of(cfg.battery))
        self.fdi: RotorFdi | None = None    # rotor failure detection (runtime/rotor_fdi.py), when enabled
        self._fdi_config(ctrl_cfg)
        self.calibration = CalibrationService(set_params=self._set_params_persisted, say=self.supervisor.text,
                                              armed=self._armed, attitude=self._attitude, config=cfg.imu,
                                              g=ctrl_cfg.g)
        self._last_imu = None           # the latest HIL_SENSOR (HIGHRES_IMU reports it, calibrated)
        self._gps_payload = None        # the latest HIL_GPS payload not yet judged (failsafe.gps_fix)
        self.imu_offsets = ImuOffsets.from_config(cfg.imu)
        # what the GCS side reads: records published here (link/snapshot.py), orders executed at once
        # MAV_CMD_INJECT_FAILURE goes to the plant (runtime/failure_injection.py): its COMMAND_LONG rides
        # in the datagram of the next actuator reply, the plant's answer in that of a later sample
        self.failure = FailureInjection(lambda: bool(self.cfg.failure_injection["enabled"]), self.supervisor.text,
                                        timeout_s=cfg.failure_injection["answer_timeout_s"], plant=(cfg.sysid, 200))
        self._hil_out = self.failure.outbox
        self.vehicle = Vehicle(self.supervisor, home_lla=cfg.home_lla, calibration=self.calibration,
                               log_events=log is not None, failure=self.failure)
        self.vehicle.publish_imu_offsets(self.imu_offsets)
        self.vehicle.attach_failsafe(self.failsafe, self._state_fresh)
        self._aux_due = 0.0
        self._tick_t = 0.0              # real time: the time of the last control period (control_tick)

    # ------------------------------------------------------------------ what the services are given

    def _take_supervisor_section(self, cfg: AutopilotConfig) -> dict:
        """The [supervisor] section minus what the autopilot keeps itself (idle command, plan speeds)."""
        sup = dict(cfg.supervisor)
        self.idle = sup.pop("idle_command")
        self._speeds = {k: sup[k] for k in ("cruise_speed", "climb_speed", "descent_speed")}
        return sup

    def _build_mission(self, items, start, yaw):
        """The supervisor's mission builder: wire items -> a guidance plan, about home, at our speeds."""
        return mission_from_items(items, start, yaw, self.cfg.home_lla[:2], **self._speeds)

    @staticmethod
    def _controller_config(raw) -> ControllerConfig:
        return controller_config(raw, "parameters")

    def _autopilot_config(self, raw) -> AutopilotConfig:
        return autopilot_config(raw, "parameters", instance=self.cfg.instance)

    def _armed(self) -> bool:
        return self.supervisor.armed

    def _attitude(self):
        return self.state.q if self.state is not None else None

    def _failsafe_takeover(self) -> None:
        """A GCS took the vehicle back from the state-loss descent: the cascade starts afresh."""
        self.running_control = False

    def _state_fresh(self, now: float) -> bool:
        """The state estimate is current (FS_STATE_TO; the IMU-aided one: its last fix), as _control judges."""
        s, timeout = self.state, self.supervisor.cfg.state_timeout_s
        if s is None or now - s.t > timeout:
            return False
        return self.inertial is None or now - self.inertial.fix_t <= timeout

    def _set_params_persisted(self, values: dict, now: float) -> str | None:
        return self.param_service.set_local(values, now, persist=True)

    # ------------------------------------------------------------------ HIL side (hot path)

    def kick(self) -> bytes:
        """The HEARTBEAT that tells the plant where we are (PX4 sends one to start the simulator)."""
        return self.encoder.heartbeat(MAV_TYPE_QUADROTOR, MAV_AUTOPILOT_PX4, self._base_mode(), 0, 3)

    def on_hil(self, data: bytes, now_us: int | None = None) -> bytes | None:
        """Take one HIL datagram. Lockstep (now_us None): HIL_SENSOR.time_usec is the clock, the control
        step runs and the actuator reply is returned. Real time: the state is stamped with the runner's
        now_us and nothing else happens (control runs on the runner's clock via control_tick).

        The state comes from the state record (ground truth or odometry) at the sample's time, or, for
        "ground_truth_imu", from the IMU sample propagated and the ground truth correcting it
        (`_inertial_step`); everything else is the same for every source."""
        sample_us = None
        state_rec = None
        sysid = self.cfg.sysid
        gt_source = self.cfg.state_source != "odometry"
        for frame in self.parser.feed(data):
            if frame.sysid != sysid:
                self.wrong_sysid += 1          # the plant speaks with our sysid; anything else is dropped
                continue
            mid = frame.msgid
            if mid == MSG_ID_HIL_SENSOR:
                hs = decode(mid, frame.payload)
                sample_us = hs.time_usec
                self._last_imu = hs
                if self.calibration.active:
                    self._calibration_sample(hs)
            elif mid == MSG_ID_ODOMETRY and self.cfg.state_source == "odometry":
                state_rec = decode(mid, frame.payload)
            elif mid == MSG_ID_HIL_STATE_QUATERNION and gt_source:
                state_rec = decode(mid, frame.payload)
            elif mid == MSG_ID_HIL_GPS:
                self._gps_payload = frame.payload     # judged off the hot path (after_step)
            elif mid == MSG_ID_HEARTBEAT:
                self.plant_heartbeats += 1
            elif mid == MSG_ID_COMMAND_ACK or mid == MSG_ID_STATUSTEXT:
                self.failure.from_plant(mid, frame.payload, self._answer_time(sample_us, now_us))
            elif mid == MSG_ID_BATTERY_STATUS:
                self._battery_payload = frame.payload
        inertial = self.inertial is not None
        if now_us is not None:
            if inertial:                      # the IMU sample makes the state: nothing without one
                if sample_us is None:         # (new_state is left as it was, as it always has been)
                    return None
                local = self.sync.local_us(sample_us, now_us)
                if local is None:             # a forward jump: dropped (counted by the sync)
                    self.new_state = False
                else:
                    self.sensor_samples += 1
                    self._inertial_step(local * 1e-6, state_rec)
                return None
            self.new_state = False
            if state_rec is not None:
                local = self.sync.local_us(state_rec.time_usec, now_us)     # None: a forward jump, dropped
                self.new_state = local is not None and self._take_state(state_rec, local * 1e-6)
            if sample_us is not None:
                self.sensor_samples += 1
            return None
        if sample_us is None:
            if state_rec is not None and not inertial:   # a state without a sample: checked and counted,
                self._take_state(state_rec, self.clock.now)   # kept as latest
            return None
        if not self.clock.set(sample_us):
            self._time_refused(sample_us)
            return None
        self.sensor_samples += 1
        t = self.clock.now
        if inertial:
            self._inertial_step(t, state_rec)
        elif state_rec is not None:
            self._take_state(state_rec, t)
        if self.control_group.due(self.clock.now_us):
            self._control(t)
        self._new_sample = True
        return self.actuator_message(sample_us)

    def _time_refused(self, sample_us: int) -> None:
        """Count a lockstep sample the clock refused: back in time, or too far ahead."""
        if sample_us < self.clock.now_us:
            self.backwards_samples += 1
        else:
            self.time_jumps += 1

    def _calibration_sample(self, hs) -> None:
        """A raw HIL_SENSOR sample for the running calibration (groups without new data left out)."""
        fu = hs.fields_updated
        self.calibration.sample(hs.time_usec * 1e-6,
                                (hs.xacc, hs.yacc, hs.zacc) if fu & 0x07 == 0x07 else None,
                                (hs.xgyro, hs.ygyro, hs.zgyro) if fu & 0x38 == 0x38 else None)

    def _inertial_step(self, t: float, gt_rec) -> None:
        """"ground_truth_imu": the latest IMU sample propagates the state to t, a ground-truth sample
        corrects it."""
        if gt_rec is not None:
            m = from_ground_truth(gt_rec, t, self._origin_lla(), self.source_stats)
            if m is not None:
                self.inertial.absolute(m)
        imu = self._last_imu
        (ax, ay, az), (gx, gy, gz) = self.imu_offsets.accel, self.imu_offsets.gyro
        f = (imu.xacc - ax, imu.yacc - ay, imu.zacc - az)
        w = (imu.xgyro - gx, imu.ygyro - gy, imu.zgyro - gz)
        # a broken IMU sample is refused (counted): the estimate keeps its state, the sample its reply
        s = self.inertial.imu(t, f, w) if imu_usable(f, w, self.source_stats) else None
        self.new_state = False
        if s is not None and s.is_finite() and (self.state is None or s.t > self.state.t):
            self.state = s
            self.new_state = True

    def _take_state(self, rec, t: float) -> bool:
        """Validate and keep a state sample; False when it was refused (counted in source_stats)."""
        odometry = self.cfg.state_source == "odometry"
        if odometry:
            s = from_odometry(rec, t, self.source_stats)
        else:
            s = from_ground_truth(rec, t, self._origin_lla(), self.source_stats)
        if s is None:
            return False
        if self.state is not None and s.t <= self.state.t:
            return False                      # a duplicate or reordered sample: nothing new
        if odometry:
            fs = self.failsafe
            if fs.odometry_checks and not fs.odometry_usable(s, self.source_stats):
                return False                  # a position jump (FS_ODOM_GATE), a frozen one (FS_ODOM_STALE_T)
        self.state = self.smoother(s) if self.smoother is not None else s
        return True

    def _origin_lla(self):
        lat, lon, alt = self.cfg.home_lla
        return (lat, lon, alt)

    def control_tick(self, t: float) -> None:
        """Real-time mode: one control period at the runner's clock t [s]."""
        self._control(t)
        self._tick_t = t
        self._new_sample = True

    def _control(self, t: float) -> None:
        s = self.state
        sup = self.supervisor
        fs = self.failsafe
        fresh = s is not None and t - s.t <= sup.cfg.state_timeout_s
        if fresh and self.inertial is not None:     # the IMU-aided state is as fresh as its last fix
            fresh = t - self.inertial.fix_t <= sup.cfg.state_timeout_s
        if t >= fs.due:
            fs.tick(t, s if fresh else None)
        if fs.descending:
            # the state-loss descent flies until touchdown or a GCS mode change, state or no state
            if fresh:
                fs.state_fresh(t)
            else:
                self.stale_samples += 1
            self._failsafe_step(t, s)
            return
        if not fresh:
            # no current estimate for FS_STATE_TO: the state-loss failsafe (descend or terminate)
            self.stale_samples += 1
            if not sup.armed:
                self.commands = (0.0, 0.0, 0.0, 0.0)
            else:
                self._failsafe_step(t, s)
            return
        sup.observe(s)
        ref = sup.reference(t, s)
        if ref is None:
            if self.stats is not None:      # the mission ended in a landing (disarmed): summary now
                self._close_mission(t)
            self.ref = None
            self.running_control = False
            self.commands = (self.idle,) * 4 if sup.armed else (0.0, 0.0, 0.0, 0.0)
            return
        if self.running_control and (s.t == self._ctrl_state_t or (self.cfg.lockstep and s.t != t)):
            # no new state this period (a sample dropped or corrupted in lockstep, the plant late in real
            # time): keep the last command. The cascade must not run twice on one state: its integrals
            # and backward differences advance by a fixed period, so a repeat counts the same error
            # again and turns into a torque spike (a 40 ms plant stall threw the vehicle 0.5 rad)
            self.held_commands += 1
            self.holds.held(t - self._ctrl_state_t)
            fs.state_missing(t, s, imu_sample(self._last_imu, self.imu_offsets))
            return
        if fs.blind is not None:
            fs.state_fresh(t)
        if not self.running_control:
            self.controller.reset()
            self.running_control = True
            if self.fdi is not None:
                self.fdi.restart()
            if not self.cfg.lockstep:
                self.controller.set_span(1)
        elif not self.cfg.lockstep:
            # the periods since the state the cascade last ran on (more than one when the runner passed
            # states over, or after a hold); lockstep steps are one period apart by construction
            self.controller.set_span(round((s.t - self._ctrl_state_t) / self.controller.cfg.dt))
        self._ctrl_state_t = s.t
        self.holds.stepped()
        try:
            self.commands = self.controller.step(s, ref)
        except NonFiniteInput:
            self.control_errors += 1
            return
        self.ref = ref
        self._ref_t = t
        self._track(t, sup)

    def _failsafe_step(self, t: float, s) -> None:
        """One period of the state-loss failsafe: its rotor commands, or zero once it disarmed."""
        since = self.inertial.fix_t if self.inertial is not None else None
        u = self.failsafe.state_lost(t, s, imu_sample(self._last_imu, self.imu_offsets),
                                     self.supervisor.cfg.state_timeout_s, self.controller, since)
        self.commands = u if u is not None and self.supervisor.armed else (0.0, 0.0, 0.0, 0.0)
        self.running_control = False
        self.ref = None

    def _track(self, t: float, sup: Supervisor) -> None:
        """Tracking statistics over each mission flown (the run summary)."""
        if sup.mode == Mode.MISSION and not sup.mission_done:
            if self.stats is None:
                self.stats = TrackingStats()
                self._mission_t0 = t
            c = self.controller
            self.stats.add(t - self._mission_t0, c.outer.error, c.outer.error_rate, c.inner.error, c.thrust,
                           c.omega_cmd)
        elif self.stats is not None:
            self._close_mission(t)

    def _close_mission(self, t: float) -> None:
        est = self.controller.estimator
        self.stats.set_final(est.f_hat, est.tau_hat, est.mass_hat)
        out = self.stats.result()
        out["duration_s"] = t - self._mission_t0
        out["mission_start_s"] = self._mission_t0
        self._last_mission_summary = out
        if self.log is not None:
            self.log.event("/autopilot/events", t, {"kind": "mission_summary", **_jsonable(out)})
        self.stats = None

    def mission_summary(self) -> dict | None:
        """The summary of the last mission flown (or of the one in progress)."""
        if self.stats is not None:
            self._close_mission(self.clock.now if self.cfg.lockstep else self.state.t if self.state else 0.0)
        return self._last_mission_summary

    def _base_mode(self) -> int:
        sup = self.supervisor
        mode = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if sup.armed:
            mode |= MAV_MODE_FLAG_SAFETY_ARMED
            if sup.mode in _PLAN_MODES:
                mode |= MAV_MODE_FLAG_AUTO_ENABLED
        return mode

    def actuator_message(self, time_usec: int) -> bytes:
        """HIL_ACTUATOR_CONTROLS: motors 0..3 as u = omega / omega_max in [0, 1]. `mode` carries
        SAFETY_ARMED when armed and AUTO_ENABLED while a plan is flown (mission, takeoff, land, RTL):
        the plant releases a held vehicle on both (the paper start)."""
        flags = HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP if self.cfg.lockstep else 0
        out = self.encoder.hil_actuator_controls(time_usec, self.commands, self._base_mode(), flags)
        if self._hil_out:                   # a forwarded command rides with this reply (after it: in seq order)
            out += self._forward(time_usec)
        return out

    def _forward(self, time_usec: int) -> bytes:
        frames = b"".join(self.encoder.frame(MSG_ID_COMMAND_LONG, p, _CMD_CRC[MSG_ID_COMMAND_LONG])
                          for p in self._hil_out)
        # stamped on the clock the GCS side runs on (real time: the control step's, not the runner's raw one)
        self.failure.sent(self.clock.now if self.cfg.lockstep else self._tick_t)
        return frames

    def _answer_time(self, sample_us: int | None, now_us: int | None) -> float:
        """Vehicle time of a plant answer being taken: its sample's (lockstep: the sample comes first in
        the datagram), or the GCS side's clock (real time)."""
        if now_us is not None:
            return self._tick_t
        return self.clock.now if sample_us is None else sample_us * 1e-6

    # ------------------------------------------------------------------ bookkeeping (off the hot path)

    def after_step(self, now: float) -> None:
        """Logging of the step just taken; called after the actuator reply went out."""
        if not self._new_sample:
            return
        self._new_sample = False
        s = self.state
        vehicle = self.vehicle
        vehicle.publish_state(s)
        if now >= self._aux_due:           # telemetry-only records, at the GCS side's 250 Hz
            self._aux_due = now + GCS_PERIOD_US / 1e6
            c = self.controller
            vehicle.publish_imu(self._last_imu)
            gps = self._gps_payload
            if gps is not None:           # GPS loss is announced only: no state source uses HIL_GPS
                self._gps_payload = None
                self.failsafe.gps_fix(now, decode(MSG_ID_HIL_GPS, gps).fix_type >= 3)
            if self.ref is not None:
                vehicle.publish_control(ControlOutputs(
                    self.commands, c.thrust, self._thrust_max, c.eta_d, self.ref.p, c.outer.error, c.f_hat,
                    c.tau_hat, self.supervisor.progress(now), True))
        if self._ref_t != self._ref_logged_t and self._ref_add is not None and self.ref is not None:
            self._ref_logged_t = t_ref = self._ref_t
            p = self.ref.p
            self._ref_add(t_ref, p[0], p[1], p[2])
        if self._battery_payload is not None:
            self._battery(now)
        fdi = self.fdi
        if fdi is not None and now >= fdi.due - 1e-9 and self.running_control and self.supervisor.armed:
            d = fdi.step(now, self.controller)
            if d is not None:
                self._rotor_failure(now, d)
        if self.log_group is not None and self.ref is not None and s is not None \
                and self.log_group.due(int(round(now * 1e6))):
            self.recorder.record(now, s, self.ref, self.controller)
        if self.failure.events:
            for rec in self.failure.take_events():
                if self.log is not None:
                    self.log.event("/autopilot/events", rec.pop("t"), rec)
        for ev in vehicle.take_log_events():
            value = ev.value.name if isinstance(ev.value, Enum) else ev.value
            rec = {"kind": ev.kind, "value": value}
            if ev.kind == "text":
                rec["severity"] = ev.severity
            self.log.event("/autopilot/events", now, rec)
        plan = self.supervisor.plan
        if self.recorder is not None and plan is not None and plan is not self._logged_plan:
            self._logged_plan = plan
            self.recorder.record_path(now, plan)

    # ------------------------------------------------------------------ battery and rotor failures

    def _flying(self) -> bool:
        sup = self.supervisor
        return sup.armed and sup.landed not in (Landed.ON_GROUND, Landed.UNDEFINED) and self.state is not None

    def _battery(self, now: float) -> None:
        """The plant's BATTERY_STATUS: published for the GCS side, judged by the battery failsafe."""
        payload, self._battery_payload = self._battery_payload, None
        rec = decode(MSG_ID_BATTERY_STATUS, payload)
        fs = self.battery_failsafe
        d = fs.update(rec.battery_remaining / 100.0) if rec.battery_remaining >= 0 else None
        self.vehicle.publish_battery(BatteryReading.from_status(rec, fs.level.charge_state))
        if d is None:
            return
        sup = self.supervisor
        flying = self._flying()
        sup.text(d.text, d.severity)
        taken = None
        if flying and d.action == "land" and sup.mode != Mode.LAND:
            taken = sup.land(now, self.state)[1]
        elif flying and d.action == "rtl" and sup.mode not in (Mode.RTL, Mode.LAND):
            taken = sup.rtl(now, self.state)[1]
        if taken is not None:
            sup.failsafe_taken(now, "battery", d.action)
        if self.log is not None:
            self.log.event("/autopilot/events", now, {"kind": "battery", "level": d.level.name,
                                                      "remaining": rec.battery_remaining / 100.0,
                                                      "action": d.action, "taken": taken})

    def _rotor_failure(self, now: float, d) -> None:
        """A rotor failure diagnosed: announce it and answer it as FD_ROTOR_ACT says (runtime/rotor_fdi.py)."""
        sup = self.supervisor
        action = FDI_ACTIONS.get(self.fdi.cfg.action)
        flying = self._flying()
        sup.text(RotorFdi.announcement(d), 2)
        taken = None
        if flying and action == "continue":
            taken = "estimator fed back"
            if not self.controller.feedback:
                why = self.param_service.set_local({"EST_FEEDBACK": 1}, now)
                taken = taken if why is None else f"refused: {why}"
            sup.text(f"rotor failure: continuing, {taken}", 4)
        elif flying and action == "land":
            taken = sup.land(now, self.state)[1] if sup.mode != Mode.LAND else "landing"
        elif flying and action == "terminate":
            sup.terminate(now, "rotor failure")   # the one termination path (geofence, failsafes)
            taken = "terminated"
        if action in ("land", "terminate") and taken is not None:
            sup.failsafe_taken(now, "rotor_failure", action)
        if self.log is not None:
            self.log.event("/autopilot/events", now, {"kind": "rotor_failure", "rotor": d.rotor, "loss": d.loss,
                                                      "misfit": d.misfit, "t_detected": d.t, "action": action,
                                                      "taken": taken})

    def _fdi_config(self, ctrl_cfg: ControllerConfig) -> None:
        """FD_ROTOR_EN / FD_ROTOR_ACT from the controller's [fault_detection]; a diagnosis made is kept."""
        fc = FdiConfig.of(ctrl_cfg.raw["fault_detection"])
        if not fc.enabled:
            self.fdi = None
        elif self.fdi is None:
            self.fdi = RotorFdi(fc, ctrl_cfg.c_t, ctrl_cfg.c_q, ctrl_cfg.arm)
        else:
            self.fdi.cfg = fc

    def attach_gcs(self, gcs) -> None:
        """The GCS side the runner serves (a GcsLink over `self.vehicle`)."""
        self.gcs = gcs

    @property
    def _thrust_max(self) -> float:
        cfg = self.ctrl_cfg
        return 4.0 * cfg.c_t * cfg.omega_max ** 2

    # ------------------------------------------------------------------ parameters

    def _param_changed(self, d: ParamDef, old: float, new: float, now: float) -> None:
        """A parameter set was accepted: fly it from the next control step on, and log it."""
        if d.config == "controller":
            cfg = self._controller_config(self.params.raw("controller"))
            if d.live:
                self.controller.retune(cfg)
            else:                                   # disarmed only (the store sees to it)
                self.controller = FlightController(cfg)
                self.running_control = False
                if cfg.control_hz != self.ctrl_cfg.control_hz:
                    self.control_group = RateGroup("control", cfg.control_hz)
            self.ctrl_cfg = cfg
            self._fdi_config(cfg)
        else:
            from dataclasses import fields, replace
            new_cfg = self._autopilot_config(self.params.raw("autopilot"))
            sup = self._take_supervisor_section(new_cfg)
            known = {f.name for f in fields(SupervisorConfig)}
            self.supervisor.cfg = replace(self.supervisor.cfg, **{k: v for k, v in sup.items() if k in known})
            self.cfg = replace(self.cfg, supervisor=new_cfg.supervisor, home_lla=new_cfg.home_lla, imu=new_cfg.imu,
                               failsafe=new_cfg.failsafe, failure_injection=new_cfg.failure_injection,
                               battery=new_cfg.battery)
            self.failsafe.configure(FailsafeConfig(**new_cfg.failsafe))
            self.battery_failsafe.cfg = BatteryFailsafeConfig.of(new_cfg.battery)
            self.calibration.config = new_cfg.imu
            self.imu_offsets = ImuOffsets.from_config(new_cfg.imu)
            self.vehicle.publish_imu_offsets(self.imu_offsets)
            self.vehicle.publish_home(new_cfg.home_lla)
        if self.log is not None:
            self.log.event("/autopilot/events", now, {"kind": "param", "name": d.name, "field": d.field,
                                                      "old": old, "new": new})

    def load_params(self, path: str) -> list[str]:
        """Start from a parameter file (all or nothing; ParamFileError names file and line)."""
        return self.param_service.load_file(path, self.clock.now)

    LOGGED_LOOP_ERRORS = 10         # of each kind: logged as events; the rest only counted

    def loop_error(self, where: str, exc: BaseException, t: float) -> None:
        """The run loop caught `exc` out of `where` (on_hil, gcs_handle, gcs_tick, gcs_encode): count it,
        log the first few of each kind as an /autopilot/events "loop_error" record."""
        n = self.loop_errors.get(where, 0) + 1
        self.loop_errors[where] = n
        self.last_loop_error = f"{where}: {exc!r}"
        if self.log is not None and n <= self.LOGGED_LOOP_ERRORS:
            try:
                self.log.event("/autopilot/events", t, {"kind": "loop_error", "where": where, "error": repr(exc),
                                                        "count": n})
            except Exception:       # the log must not turn one bad message into a dead loop either
                pass

    def stats_dict(self) -> dict:
        return {
            "sensor_samples": self.sensor_samples,
            "stale_samples": self.stale_samples,
            "held_commands": self.held_commands,
            "holds": self.holds.as_dict(),
            "backwards_samples": self.backwards_samples,
            "time_jumps": self.time_jumps,
            "clock_rebases": self.clock.rebases,
            "wrong_sysid": self.wrong_sysid,
            "control_errors": self.control_errors,
            "loop_errors": dict(self.loop_errors),
            "last_loop_error": self.last_loop_error,
            "state_source": self.source_stats.as_dict(),
            "hil_parser": self.parser.stats.as_dict(),
            "control_runs": self.control_group.runs,
            "control_skipped": self.control_group.skipped,
            "jitter": self.jitter.as_dict() if not self.cfg.lockstep else None,
            "backlog": self.backlog.as_dict() if not self.cfg.lockstep else None,
            "params": self.param_service.stats(),
            "calibration": dict(self.calibration.results),
            "failure_injection": dict(self.failure.counts),
            "failsafes_taken": list(self.supervisor.failsafes_taken),
            "battery_level": self.battery_failsafe.level.name,
            "rotor_failure": None if self.fdi is None or self.fdi.diagnosis is None else dataclasses.asdict(self.fdi.diagnosis),
            "fdi_updates": 0 if self.fdi is None else self.fdi.updates,
            "clock_sync": None if self.cfg.lockstep else {
                "resets": self.sync.resets, "jumps": self.sync.jumps, "rebases": self.sync.rebases,
                "plant_lag_s": round(self.sync.lag_us * 1e-6, 6),
                # our time minus the plant's: aligns the logs (the orchestrator's truth check)
                "offset_s": None if self.sync.offset_us is None else round(self.sync.offset_us * 1e-6, 6),
                "plant_lag_max_s": round(self.sync.max_lag_us * 1e-6, 6)},
        }


def _jsonable(d):
    if isinstance(d, dict):
        return {k: _jsonable(v) for k, v in d.items()}
    if isinstance(d, (list, tuple)):
        return [_jsonable(v) for v in d]
    return d
