"""The plant's side of the HIL link (PX4 simulator protocol), sans I/O: bytes in, bytes out.

One ``HilLink`` serves one Plant. Per physics step k the runner calls

    data = link.sample()            # ONE datagram: the sensors and the truth at t_k
    ... send it ...
    link.prepare()                  # faults only: the terms of step k, while the autopilot computes
    ... wait ...
    link.feed(datagram, source, awaiting_us=t_k)   # True: it held the actuator reply to sample k
    link.advance()                  # release rule, then Plant.step(command) over [t_k, t_k+1]

Outgoing (sysid = the vehicle's, compid 200 as Gazebo's mavlink interface; MAVLink 2, one
datagram per step, frames concatenated in this order):

  HIL_SENSOR (107)   every step. time_usec = simulated time since start [µs] (k·dt, strictly
                     increasing from 0). fields_updated = ACCEL|GYRO (0x3F) on every sample,
                     | MAG (0x1C0) when the magnetometer sampled (default 100 Hz),
                     | BARO (0x1A00 = abs_pressure|pressure_alt|temperature) when the barometer
                     sampled (default 50 Hz); values are held in between. id 0. See sensors.py.
  ODOMETRY (331)     every step, the truth (mocap grade). frame_id MAV_FRAME_LOCAL_NED (1);
                     x, y, z [m] NED; q (w, x, y, z) body→NED; rollspeed/pitchspeed/yawspeed
                     [rad/s] body FRD. Velocity: per common.xml the twist is expressed in
                     child_frame_id, so by default (sensors ``odometry.velocity_frame =
                     "local_ned"``) child_frame_id = MAV_FRAME_LOCAL_NED (1) and vx, vy, vz are
                     NED [m/s] (PX4 reads child LOCAL_NED as a NED velocity); "body_frd" sends
                     child_frame_id MAV_FRAME_BODY_FRD (12) with R^T v. Covariances NaN-first
                     (unknown), reset_counter 0, estimator_type MAV_ESTIMATOR_TYPE_MOCAP (6),
                     quality 100.
  HIL_GPS (113)      default 10 Hz: time_usec = simulated time [µs], fix, lat/lon [degE7],
                     alt [mm AMSL], eph/epv, vel/vn/ve/vd [cm/s], cog [cdeg] (65535 at rest),
                     satellites; id 0, yaw 0 (none).
  HIL_STATE_QUATERNION (115)  default 200 Hz, the ground truth as PX4 takes it: attitude
                     quaternion, body rates, lat/lon [degE7], alt [mm AMSL], vx/vy/vz [cm/s] NED,
                     ind/true airspeed = |v| [cm/s] (no wind), x/y/zacc [mG] = the ideal
                     accelerometer (body specific force, (0, 0, -1000) at rest).
  BATTERY_STATUS (147)  the pack (battery.py), at the vehicle file's battery.report_hz (10 Hz),
                     appended last: id 0, function ALL, type LIPO, temperature unknown (INT16_MAX),
                     voltages = each cell [mV] (failed ones 0, unused 65535), current [cA] of the load,
                     consumed [mAh] and energy [hJ] drawn, battery_remaining [%] as the pack's monitor
                     reads it, charge_state 0 (the autopilot judges the levels), fault_bitmask
                     CELL_FAIL / DEEP_DISCHARGE. The pack drains over the time since the last report at
                     the rotors' shaft power of the step it is sent on (with battery.limits_speed, the
                     rotors' top speed follows its voltage from then on).

Incoming (frames whose sysid is not the autopilot's are dropped). Pairing: the first valid
autopilot message (HEARTBEAT, HIL_ACTUATOR_CONTROLS or a COMMAND_LONG to this plant) pairs the link
with its source address (UDP; None on TCP and Zenoh, which have none) and its compid, unless
``peer`` was given up front (``quav-plant --autopilot-port``). From then on a datagram from any other
address is dropped unparsed (``foreign_source``) and a frame with another compid is dropped
(``foreign_compid``): no later frame moves the sensor stream or reaches an actuator path, lockstep
or not (flags = 0 included).

  HIL_ACTUATOR_CONTROLS (93)  controls[0..3] = motors 1..4, normalised u in [0, 1] →
                     w = u · omega_max (rotors.omega_from_command). A message with a NaN/inf or
                     out-of-range control among the four is counted (``bad_controls``) and the
                     previous command is kept (its mode is ignored too), but it still answers the
                     sample. mode bit 128 SAFETY_ARMED: disarmed ⇒ rotors commanded to 0 (as
                     Gazebo's plugin does); bit 4 AUTO_ENABLED. flags bit 0 LOCKSTEP.
  HEARTBEAT (0)      the autopilot's kick: the first one's source address becomes the peer.
  COMMAND_LONG (76)  to this plant (target sysid, compid 200 or 0): MAV_CMD_INJECT_FAILURE, forwarded by
                     the autopilot from a ground station; scheduled as live faults at once
                     (faults/mavlink_commands.py; the fault model is attached on the first one) and
                     answered by a COMMAND_ACK (result_param2 = the command's confirmation byte), after
                     a STATUSTEXT with the reason when refused, both appended to the next sample.

Lockstep matching (``awaiting_us`` = time_usec of the sample sent last): a message with the
LOCKSTEP flag answers that sample when its time_usec equals it (PX4 stamps the sensor time it
computed from); an earlier time_usec is a late duplicate (e.g. a second answer to the re-sent
sample 0) and is dropped as ``stale_reply``; a later one is accepted but counted
(``time_ahead``). Without the flag, the first actuator message after the sample is its answer.
``awaiting_us=None`` (free-running): every valid message is applied at once.

Release rule: a held plant (the paper's start) is released by ``advance()`` when the latest
accepted actuator message has both SAFETY_ARMED and AUTO_ENABLED (the autopilot armed and started
the mission); the scenario's wrench counts from there (wrench.py).

Nothing here raises on input: garbage, bad CRC, wrong sysid, unknown messages are counted by
reason (``counts()``).
"""
from __future__ import annotations

import math
import struct

from quav_wire.codec import (COVARIANCE_UNKNOWN, HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP, MAV_MODE_FLAG_AUTO_ENABLED,
                             MAV_MODE_FLAG_SAFETY_ARMED, MSG_ID_HEARTBEAT, MSG_ID_HIL_ACTUATOR_CONTROLS, Encoder)
from quav_wire.framing import FrameParser
from quav_wire.hil_commands import (CRC_EXTRA as _CMD_CRC, EXTRA_MESSAGES as _CMD_MESSAGES, MSG_ID_COMMAND_ACK,
                                    MSG_ID_COMMAND_LONG, MSG_ID_STATUSTEXT, pack_command_ack, pack_statustext,
                                    unpack_command_long)

from .battery import Pack
from .dynamics import Plant
from .rotation import to_body
from .sensors import SensorSuite, _clamp_int as _clamp, specific_force_body

__all__ = ["HilLink", "HilCounters", "PLANT_COMPID", "MAV_MODE_FLAG_SAFETY_ARMED",
           "MAV_MODE_FLAG_AUTO_ENABLED", "HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP",
           "MAV_FRAME_LOCAL_NED", "MAV_FRAME_BODY_FRD", "MAV_ESTIMATOR_TYPE_MOCAP"]

PLANT_COMPID = 200
MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_BODY_FRD = 12
MAV_ESTIMATOR_TYPE_MOCAP = 6
_ONE_G = 9.80665
_ZERO4 = (0.0, 0.0, 0.0, 0.0)
_NAN3 = (float("nan"),) * 3
_F32_MAX = 3.4e38
_INT16_MAX = 32767
_MAV_BATTERY_FAULT_DEEP_DISCHARGE = 1
_MAV_BATTERY_FAULT_CELL_FAIL = 4


class HilCounters:
    """What the link received and why it dropped things (plain ints)."""

    __slots__ = ("datagrams", "actuator", "heartbeat", "replies", "applied", "wrong_sysid",
                 "ignored_msgid", "bad_controls", "stale_reply", "time_ahead", "empty_datagram",
                 "samples", "encode_fallback", "commands", "foreign_source", "foreign_compid")

    def __init__(self) -> None:
        for name in self.__slots__:
            setattr(self, name, 0)

    def as_dict(self) -> dict[str, int]:
        return {name: getattr(self, name) for name in self.__slots__}


class HilLink:
    """See the module doc. plant: the Plant (its t0 must be 0); sensors: a SensorSuite;
    sysid: the vehicle's system id (instance + 1), used for sending and expected from the
    autopilot unless ``autopilot_sysid`` says otherwise; stream: parse a byte stream (TCP);
    peer: the autopilot's source address, paired from the start (None: the first valid one)."""

    def __init__(self, plant: Plant, sensors: SensorSuite | None = None, *, sysid: int = 1,
                 compid: int = PLANT_COMPID, autopilot_sysid: int | None = None,
                 stream: bool = False, peer: tuple | None = None) -> None:
        dt_us = plant.dt * 1e6
        if abs(dt_us - round(dt_us)) > 1e-6 or round(dt_us) < 1:
            raise ValueError(f"the physics step must be a whole number of microseconds, got {plant.dt!r} s")
        if abs(plant.t - plant.step_count * plant.dt) > 1e-9:
            raise ValueError("the plant's time must start at 0 (t0 = 0): time_usec is k * dt")
        self.plant = plant
        self.sensors = sensors if sensors is not None else SensorSuite()
        self.dt_us = int(round(dt_us))
        self.sysid = int(sysid)
        self.autopilot_sysid = self.sysid if autopilot_sysid is None else int(autopilot_sysid)
        self.compid = int(compid)
        self.encoder = Encoder(self.sysid, compid)
        self.parser = FrameParser(stream=stream, extra_messages=_CMD_MESSAGES)
        self.counters = self._counts = HilCounters()
        v = plant.vehicle
        self._ct, self._m, self._g = v.c_t, v.mass, v.g
        self._omega_max = plant.rotors.omega_max   # w = u * omega_max (rotors.omega_from_command)
        self._body_vel = self.sensors.odometry_velocity_frame == "body_frd"
        self._child = MAV_FRAME_BODY_FRD if self._body_vel else MAV_FRAME_LOCAL_NED
        # state of the incoming side
        self.peer = peer                    # the paired autopilot's source address (UDP), once known
        self.peer_compid: int | None = None  # the paired autopilot's compid, from its first valid frame
        self.valid_messages = 0             # valid HEARTBEAT / HIL_ACTUATOR_CONTROLS so far
        self.omega_wire: tuple = _ZERO4     # rotor speeds [rad/s] of the last valid controls
        self.mode = 0
        self.armed = False
        self.auto_enabled = False
        self.autopilot_lockstep: bool | None = None
        self.last_reply_time_us: int | None = None
        self.last_heartbeat = None
        self.released_at_us: int | None = None
        # faults (attach_faults): None keeps the fault-free path as it was
        self.faults = None                  # quav_sitl_plant.faults.apply.PlantFaults
        self.sensor_link = None             # LinkChannel of the sensor stream, while a link fault acts
        self.actuator_link = None           # LinkChannel of the commands, while a link fault acts
        self.fault_events: list[dict] = []  # transitions not yet logged (the runner drains them)
        self._odo_channel = None            # SensorChannel of "odometry" while a fault acts on it
        self._exact_sf = False              # faults act: the specific force from the plant's faulted terms
        self._applied = _ZERO4              # the command a faulted actuator link last let through
        self._noisy: list = []              # the sensor channels whose noise prepare() draws ahead
        # commands from the autopilot (MAV_CMD_INJECT_FAILURE): answers wait for the next sample
        self.fault_seed = 0                 # seed of a fault model attached by the first command
        self.fault_commands = None          # faults.mavlink_commands.FaultCommands, made on the first command
        self.command_events: list[dict] = []   # what commands did, not yet logged (the runner drains them)
        self._answers: list[tuple[int, bytes]] = []   # (msgid, payload) for the next sample
        # the battery pack (battery.py): drained and reported at its own rate (battery_reported: a
        # report went out in the last sample, for the runner's log)
        self.pack = Pack(v.battery)
        self._bat_period_us = max(1, int(round(1e6 / v.battery.report_hz)))
        self._bat_due_us = 0
        self._bat_t_us = 0
        self.battery_reported = False

    # ------------------------------------------------------------------ outgoing

    @property
    def time_us(self) -> int:
        """time_usec of the sample the plant is at now."""
        return self.plant.step_count * self.dt_us

    def sample(self) -> bytes:
        """The datagram of the current step: HIL_SENSOR + ODOMETRY [+ HIL_GPS] [+ HIL_STATE_QUATERNION]."""
        p = self.plant
        x = p.state
        t_us = p.step_count * self.dt_us
        if self._exact_sf:                  # faults act: the delivered thrust, the mass, the fault forces
            sf = p.sensed_specific_force(self._ct, self._g)
        else:
            sf = specific_force_body(x, p.rotor_speeds, p.held or p.on_ground,
                                     p.external_force_world if p.wrench_active else None,
                                     self._ct, self._m, self._g)
        sensors = self.sensors
        hs = sensors.hil_sensor(t_us, x, sf)
        gps = sensors.gps(t_us, x)
        gt = sensors.ground_truth_due(t_us)
        self._counts.samples += 1
        odo = self._odo_channel
        # odometry faults other than off act on the position it reports (bias, drift, noise, stuck, delay,
        # garbage); the ground truth (HIL_STATE_QUATERNION) is not touched
        odo_p = None
        if odo is not None:
            t = t_us * 1e-6
            true_p = (x[0], x[1], x[2])
            odo_p = odo.apply(t, true_p) if sensors.odometry_on else None
            if sensors.fault_samples is not None:
                sensors.fault_samples.append((t, "odometry", true_p, _NAN3 if odo_p is None else odo_p,
                                              odo_p is not None, -1, -1))
        try:
            out = self._encode(t_us, x, sf, hs, gps, gt, odo_p)
        except (struct.error, OverflowError, ValueError):
            # a float beyond float32 range (a diverged state): clamp everything and send anyway
            self._counts.encode_fallback += 1
            out = self._encode(t_us, _finite(x), _finite(sf), _finite(hs[:-1]) + hs[-1:], gps, gt,
                               None if odo_p is None else _finite(odo_p))
        if self._answers:                   # answers to the autopilot's commands ride with this sample
            out += self._answer_frames()
        if t_us >= self._bat_due_us:
            return out + self._battery(t_us)
        self.battery_reported = False
        return out

    def _answer_frames(self) -> bytes:
        enc = self.encoder
        out = b"".join(enc.frame(mid, payload, _CMD_CRC[mid]) for mid, payload in self._answers)
        self._answers = []
        return out

    def _battery(self, t_us: int) -> bytes:
        """Drain the pack to t_us and pack its BATTERY_STATUS (hil.py's module doc)."""
        pack = self.pack
        shaft = self.plant.shaft_power
        pack.update((t_us - self._bat_t_us) * 1e-6, shaft if math.isfinite(shaft) else 0.0)
        self._bat_t_us = t_us
        if pack.p.limits_speed:
            self.plant.set_speed_limit(self._omega_max * pack.speed_fraction)
        self._bat_due_us += self._bat_period_us
        if self._bat_due_us <= t_us:
            self._bat_due_us = t_us + self._bat_period_us
        self.battery_reported = True
        cells = [_clamp(v * 1000.0, 0, 65534) for v in pack.cell_voltages] + [65535] * (10 - pack.p.cells)
        faults = (_MAV_BATTERY_FAULT_CELL_FAIL if pack.failed_cells else 0) | \
            (_MAV_BATTERY_FAULT_DEEP_DISCHARGE if pack.charge <= 0.0 else 0)
        return self.encoder.battery_status(
            0, 1, 1, _INT16_MAX, cells, _clamp(pack.current_a * 100.0, -1, _INT16_MAX),
            _clamp(pack.used_mah, -1, 2**31 - 1), _clamp(pack.energy_j / 100.0, -1, 2**31 - 1),
            _clamp(pack.remaining * 100.0, 0, 100), 0, 0, (0, 0, 0, 0), 0, faults)

    def _encode(self, t_us: int, x: tuple, sf: tuple, hs: tuple, gps: tuple | None, gt: bool,
                odo_p: tuple | None = None) -> bytes:
        enc = self.encoder
        out = enc.hil_sensor(t_us, *hs, 0)
        if self.sensors.odometry_on:
            if self._body_vel:
                vx, vy, vz = to_body(x[6], x[7], x[8], x[9], x[3], x[4], x[5])
            else:
                vx, vy, vz = x[3], x[4], x[5]
            px, py, pz = (x[0], x[1], x[2]) if odo_p is None else odo_p
            out += enc.odometry(t_us, MAV_FRAME_LOCAL_NED, self._child, px, py, pz, x[6:10],
                                vx, vy, vz, x[10], x[11], x[12], COVARIANCE_UNKNOWN,
                                COVARIANCE_UNKNOWN, 0, MAV_ESTIMATOR_TYPE_MOCAP, 100)
        if gps is not None:
            out += enc.hil_gps(t_us, *gps, 0, 0)
        if gt:
            out += self._ground_truth(t_us, x, sf)
        return out

    def _ground_truth(self, t_us: int, x: tuple, sf: tuple) -> bytes:
        lat, lon, alt = self.sensors.geodetic_e7(x[0], x[1], x[2])
        vx, vy, vz = x[3], x[4], x[5]
        speed = _clamp(math.sqrt(vx * vx + vy * vy + vz * vz) * 100.0, 0, 65535)
        k = 1000.0 / _ONE_G
        return self.encoder.hil_state_quaternion(
            t_us, x[6:10], x[10], x[11], x[12], lat, lon, alt,
            _clamp(vx * 100.0, -32767, 32767), _clamp(vy * 100.0, -32767, 32767),
            _clamp(vz * 100.0, -32767, 32767), speed, speed,
            _clamp(sf[0] * k, -32767, 32767), _clamp(sf[1] * k, -32767, 32767),
            _clamp(sf[2] * k, -32767, 32767))

    # ------------------------------------------------------------------ incoming

    def feed(self, data: bytes, source=None, awaiting_us: int | None = None) -> bool:
        """Take one received datagram (or stream chunk). True if it held an accepted actuator
        message (the reply to the sample of time ``awaiting_us``; any, when None)."""
        c = self._counts
        c.datagrams += 1
        peer = self.peer
        if peer is not None and source is not None and source != peer:
            c.foreign_source += 1           # paired: another process's datagram is never parsed
            return False
        frames = self.parser.feed(data)
        if not frames:
            c.empty_datagram += 1
            return False
        got = False
        valid = False
        ap = self.autopilot_sysid
        pcomp = self.peer_compid
        for f in frames:
            if f.sysid != ap:
                c.wrong_sysid += 1
                continue
            if f.compid != pcomp and pcomp is not None:
                c.foreign_compid += 1
                continue
            mid = f.msgid
            if mid == MSG_ID_HIL_ACTUATOR_CONTROLS:
                valid = True
                c.actuator += 1
                if self._take_actuator(f.msg, awaiting_us):
                    got = True
            elif mid == MSG_ID_HEARTBEAT:
                valid = True
                c.heartbeat += 1
                self.last_heartbeat = f.msg
            elif mid == MSG_ID_COMMAND_LONG and self._command(f):
                valid = True
            else:
                c.ignored_msgid += 1
                continue
            if pcomp is None:               # the first valid frame pairs the compid
                self.peer_compid = pcomp = f.compid
        if valid:
            self.valid_messages += 1
            if peer is None and source is not None:
                self.peer = source          # the first valid datagram pairs the address
        if got:
            c.replies += 1
        return got

    def _take_actuator(self, m, awaiting_us: int | None) -> bool:
        c = self._counts
        lockstep = m.flags & HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP
        if awaiting_us is not None and lockstep:
            t = m.time_usec
            if t < awaiting_us:
                c.stale_reply += 1
                return False
            if t > awaiting_us:
                c.time_ahead += 1
        self.autopilot_lockstep = bool(lockstep)
        self.last_reply_time_us = m.time_usec
        u = m.controls
        u0, u1, u2, u3 = u[0], u[1], u[2], u[3]
        if not (0.0 <= u0 <= 1.0 and 0.0 <= u1 <= 1.0 and 0.0 <= u2 <= 1.0 and 0.0 <= u3 <= 1.0):
            c.bad_controls += 1            # NaN, inf or out of range: keep the previous command
            return True
        # rotors.omega_from_command(u) = u * omega_max for u in [0, 1] (checked above), inlined
        w = self._omega_max
        self.omega_wire = (u0 * w, u1 * w, u2 * w, u3 * w)
        mode = m.mode
        self.mode = mode
        self.armed = bool(mode & MAV_MODE_FLAG_SAFETY_ARMED)
        self.auto_enabled = bool(mode & MAV_MODE_FLAG_AUTO_ENABLED)
        c.applied += 1
        return True

    def _command(self, f) -> bool:
        """A COMMAND_LONG from the autopilot: scheduled at the plant's time now (it acts from the step
        that begins now), answered in the next sample; False (ignored) when not addressed to this plant.
        Off the per-step path: only a msgid test."""
        c = self._counts
        cmd = unpack_command_long(f.payload)
        if cmd.target_system != self.sysid or cmd.target_component not in (0, self.compid):
            return False
        c.commands += 1
        if self.fault_commands is None:
            from .faults.mavlink_commands import FaultCommands
            self.fault_commands = FaultCommands()
        if self.faults is None:             # the fault-free step until now: attach the model
            from .faults import FaultSchedule
            from .faults.apply import PlantFaults
            self.attach_faults(PlantFaults(FaultSchedule(seed=self.fault_seed, dt=self.plant.dt), self.plant.vehicle))
        t = self.plant.t
        result, reason, record = self.fault_commands.handle(cmd.command, cmd.params, self.faults.schedule, t)
        self.command_events.append({"t": t, **record})
        if reason and result != 0:
            self._answers += [(MSG_ID_STATUSTEXT, p) for p in pack_statustext(4, reason)]   # MAV_SEVERITY_WARNING
        self._answers.append((MSG_ID_COMMAND_ACK, pack_command_ack(cmd.command, result, f.sysid, f.compid,
                                                                   cmd.confirmation)))
        return True

    # ------------------------------------------------------------------ stepping

    @property
    def omega_cmd(self) -> tuple:
        """The rotor command [rad/s] the next step applies (zero while disarmed)."""
        return self.omega_wire if self.armed else _ZERO4

    def advance(self) -> bool:
        """Release rule, then one plant step under the held command. True if it released."""
        p = self.plant
        released = False
        if p.held and self.armed and self.auto_enabled:
            p.release()
            self.released_at_us = p.step_count * self.dt_us
            released = True
        if self.faults is not None:
            self._set_fault_terms()
        cmd = self.omega_wire if self.armed else _ZERO4
        ch = self.actuator_link
        if ch is not None:                  # commands delayed, dropped, duplicated or reordered
            if self._applied is None:       # the link fault's first step: what it holds until one gets by
                self._applied = cmd
            out = ch.push(cmd)
            if out:
                self._applied = out[-1]
            cmd = self._applied             # nothing through this step: the last command it let by
        p.step(cmd)
        return released

    def prepare(self) -> None:
        """Set the fault terms of the step the next reply starts now, after the sample went out and while
        the autopilot computes, instead of after the reply came: they depend on the time, the state and
        the schedule only (faults/apply.py). advance() sets them again if the reply changed what they
        depend on (a release, a fault command); without faults this does nothing. The sensor faults'
        noise for the next sample is drawn here too (faults/channels.py: prefetch)."""
        if self.faults is None:
            return
        self._set_fault_terms()
        for ch in self._noisy:              # the next sample's sensor noise, drawn now
            ch.prefetch()

    def _set_fault_terms(self) -> None:
        """The fault terms of the step that begins now, unless already set and still valid."""
        pf, p = self.faults, self.plant
        if not pf.ready_for(p) and pf.before_step(p):
            self._faults_changed()

    def attach_faults(self, faults) -> None:
        """Drive the plant, the sensors and this link from a PlantFaults (quav_sitl_plant.faults)."""
        self.faults = faults

    def _faults_changed(self) -> None:
        sch = self.faults.schedule
        self.fault_events.extend(sch.drain_events())
        self.sensors.channels = sch.sensors
        self._noisy = [ch for ch in sch.sensors.values() if ch.noise_ahead]
        odo = sch.sensors.get("odometry")
        self.sensors.set_odometry_off(odo is not None and odo.off)
        self._odo_channel = odo if odo is not None and odo.active else None
        self.sensor_link = sch.links.get("sensor")
        actuator = sch.links.get("actuator")
        if actuator is not None and self.actuator_link is None:
            self._applied = None            # advance(): the step's command, until one gets through
        self.actuator_link = actuator
        sch.released_frames.clear()         # what a cleared delay still held is dropped: it is stale
        sch.battery.apply(self.pack)
        self._exact_sf = bool(sch.active)

    # ------------------------------------------------------------------ stats

    def counts(self) -> dict:
        """{"received": {...}, "dropped": {...}} for logs and the STATS line."""
        c = self._counts
        ps = self.parser.stats
        received = {"datagrams": c.datagrams, "frames": ps.frames, "actuator": c.actuator,
                    "heartbeat": c.heartbeat, "replies": c.replies, "applied": c.applied, "commands": c.commands}
        dropped = {"bad_crc": ps.bad_crc, "bad_length": ps.bad_length, "bad_layout": ps.bad_layout,
                   "truncated": ps.truncated, "garbage_bytes": ps.garbage_bytes,
                   "empty_datagram": c.empty_datagram, "wrong_sysid": c.wrong_sysid,
                   "ignored_msgid": c.ignored_msgid, "bad_controls": c.bad_controls,
                   "stale_reply": c.stale_reply, "foreign_source": c.foreign_source,
                   "foreign_compid": c.foreign_compid}
        return {"received": received, "dropped": dropped,
                "notes": {"time_ahead": c.time_ahead, "seq_lost": ps.seq_lost,
                          "encode_fallback": c.encode_fallback}}


def _finite(values: tuple) -> tuple:
    """Floats limited to ±float32 max (NaN kept: it packs)."""
    return tuple(v if v != v else max(-_F32_MAX, min(_F32_MAX, v)) for v in values)
