"""Failsafes for a lost state estimate, a lost ground station and a lost GPS: when each trips, what the
vehicle does, and what it tells (a sans-IO state machine beside the Supervisor; no clock of its own).

State estimate (FS_STATE_TO, FS_STATE_ACT). While the state source (`hil.state_source`) is silent for
longer than FS_STATE_TO in flight:
  0 descend (default): a level descent at SUP_DESC_SPD on what is left: attitude from the IMU
    (estimation/imu_only.py AttitudeFilter), down speed from the barometer blended with the
    accelerometer (BaroVertical), thrust from the wrench estimator's last mass estimate
    (control/level_descent.py). The mode is LAND (AUTO.LAND: PX4 reports its Descend this way), the
    landed state LANDING; touchdown (the filtered down speed under `land_speed_max` for `land_detect_s`,
    after the descent was seen) disarms. PX4's analogue: the Descend failsafe (no position estimate).
  1 terminate: motors off (PX4's flight termination).
  Where nothing is left (no IMU sample either for FS_STATE_TO) the answer is termination whatever
  FS_STATE_ACT says; an IMU lost during the descent terminates it too. Tracking starts at the first
  control period without a new state (from the last good state), so the descent begins from an attitude
  already propagated over the timeout. As on PX4, the action goes on when the state comes back (said in
  a STATUSTEXT) until a ground station changes the mode, which is refused while the state is still gone.
  On the ground (armed, idle) a lost state disarms. FS_STATE_ACT is ours: PX4 has no one parameter for
  this (without a position it descends, without an attitude it terminates; so do we with FS_STATE_ACT 0).

Frozen odometry position (FS_ODOM_STALE_T, ours; 0 off). A state source that still sends but whose
position no longer moves while its velocity does (estimation/position_watch.py) is a lost source: its
samples are refused (counted, `source_stats.frozen`) from the moment it is judged frozen, said as a
CRITICAL STATUSTEXT, and the state-loss failsafe above follows FS_STATE_TO later. PX4's EKF2 has no such
timeout: it gates each external-vision position by its innovation (EKF2_EVP_GATE) and stops fusing it.

Odometry position jump (FS_ODOM_GATE, ours; 0 off). A sample whose position lies farther from where the
last accepted one predicts than the vehicle can have moved (estimation/position_gate.py) is refused
(counted, `source_stats.jumped`); the first refusal of a run is a CRITICAL STATUSTEXT, the first sample
taken again an INFO one; refusals that last end in the state-loss failsafe after FS_STATE_TO.

Ground station link (COM_DL_LOSS_T, NAV_DLL_ACT, PX4's names, values and default: 0 disabled, 1 hold,
2 RTL, 3 land, 5 terminate; COM_DL_LOSS_T from 0.1 s here, from 5 s on PX4). Armed only after a HEARTBEAT from a GCS (MAV_TYPE_GCS) was heard; lost when
none came for more than COM_DL_LOSS_T of vehicle time; acted on in flight only, once per loss (disarmed, a
loss is logged but not said). When the link returns the action goes on until a GCS changes the mode (PX4's
behaviour).

GPS. No state source uses HIL_GPS (odometry is ODOMETRY, ground truth HIL_STATE_QUATERNION, the
IMU-aided one HIL_STATE_QUATERNION + HIL_SENSOR: its state counts as fresh only as long as its last
ground-truth fix), so a GPS loss changes nothing in flight: it is detected
(no HIL_GPS with a 3D fix for `gps_timeout_s`, after one was seen), announced and shown as the SYS_STATUS
GPS bit.

Every entry and exit is a STATUSTEXT (CRITICAL for an action, WARNING for an announcement, INFO for a
recovery), a "failsafe" supervisor event (logged in /autopilot/events with the times it was judged on),
and shows in the mode, the landed state and SYS_STATUS health (`Supervisor.sensors`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..control.level_descent import LevelDescent
from ..estimation.imu_only import AttitudeFilter, BaroVertical
from ..estimation.position_gate import PositionGate
from ..estimation.position_watch import MOVED_M, FrozenPosition
from ..estimation.sources import IMU_MAX_ACCEL, IMU_MAX_GYRO
from ..link.mavlink_ids import (ESTIMATE_BITS, MAV_SEVERITY_CRITICAL as CRITICAL, MAV_SEVERITY_INFO as INFO,
                                MAV_SEVERITY_WARNING as WARNING, SENSOR_3D_ACCEL, SENSOR_3D_GYRO, SENSOR_3D_MAG,
                                SENSOR_ABSOLUTE_PRESSURE, SENSOR_AHRS, SENSOR_GPS, SENSOR_PREARM_CHECK)
from .supervisor import Event, Landed, Mode, Supervisor

STATE_ACTIONS = {0: "descend", 1: "terminate"}      # FS_STATE_ACT
DLL_ACTIONS = {0: None, 1: "hold", 2: "rtl", 3: "land", 5: "terminate"}   # NAV_DLL_ACT (PX4's values)
ACCEL_BITS, GYRO_BITS, PRESSURE_ALT_BIT = 0x007, 0x038, 0x800    # HIL_SENSOR.fields_updated
IMU_ALIVE = SENSOR_3D_GYRO | SENSOR_3D_ACCEL | SENSOR_3D_MAG | SENSOR_AHRS
#: descent seen once the down speed reached this fraction of the rate (touchdown detection from then on)
DESCENT_SEEN = 0.5
DESCENT_SEEN_S = 3.0     # ... or after this long in the descent, whatever the speed


@dataclass
class FailsafeConfig:
    state_action: int = 0       # FS_STATE_ACT: 0 descend, 1 terminate
    dl_loss_t: float = 10.0     # COM_DL_LOSS_T [s]
    dll_action: int = 0         # NAV_DLL_ACT: 0 off, 1 hold, 2 RTL, 3 land, 5 terminate
    gps_timeout_s: float = 1.0  # s without a 3D fix before the GPS counts as lost
    odom_stale_t: float = 0.1   # FS_ODOM_STALE_T [s]: ODOMETRY position frozen this long while moving (0 off)
    odom_gate_m: float = 1.0    # FS_ODOM_GATE [m]: ODOMETRY position jump beyond the prediction refused (0 off)


class Presence:
    """Something heard from time to time: lost when silent for more than `timeout` after it was heard."""

    __slots__ = ("timeout", "last", "lost")

    def __init__(self, timeout: float):
        self.timeout, self.last, self.lost = timeout, None, False

    @property
    def due(self) -> float:
        """When it will count as lost if nothing more is heard (inf: not armed yet, or lost already)."""
        return math.inf if self.last is None or self.lost else self.last + self.timeout

    def heard(self, t: float) -> bool:
        """Heard at t; True when this ends a loss."""
        self.last = t
        was, self.lost = self.lost, False
        return was

    def check(self, t: float) -> bool:
        """True once, when it becomes lost at t."""
        if self.lost or self.last is None or t - self.last <= self.timeout:
            return False
        self.lost = True
        return True


def imu_sample(hs, offsets):
    """(specific force | None, body rates | None, pressure altitude | None) of a HIL_SENSOR record, the
    calibration offsets applied; None for each group the sample does not carry as new, or carries broken
    (not finite, or beyond any real IMU's range: estimation/sources.py IMU_MAX_ACCEL, IMU_MAX_GYRO)."""
    if hs is None:
        return None, None, None
    fu = hs.fields_updated
    (ax, ay, az), (gx, gy, gz) = offsets.accel, offsets.gyro
    f = (hs.xacc - ax, hs.yacc - ay, hs.zacc - az) if fu & ACCEL_BITS == ACCEL_BITS else None
    w = (hs.xgyro - gx, hs.ygyro - gy, hs.zgyro - gz) if fu & GYRO_BITS == GYRO_BITS else None
    b = hs.pressure_alt if fu & PRESSURE_ALT_BIT else None
    # NaN fails every comparison, so the bounds refuse it with +-inf
    if f is not None and not (abs(f[0]) <= IMU_MAX_ACCEL and abs(f[1]) <= IMU_MAX_ACCEL and abs(f[2]) <= IMU_MAX_ACCEL):
        f = None
    if w is not None and not (abs(w[0]) <= IMU_MAX_GYRO and abs(w[1]) <= IMU_MAX_GYRO and abs(w[2]) <= IMU_MAX_GYRO):
        w = None
    return f, w, b


class BlindFlight:
    """IMU and barometer tracking from the last good state `s`, and the level descent on them."""

    def __init__(self, s, t: float, g: float, since: float | None = None):
        self.att = AttitudeFilter(s.q, s.t, g=g)
        self.vert = BaroVertical(s.p[2], s.v[2], None, s.t, g=g)
        self.since = s.t if since is None else since     # the last good state (or fix)
        self.imu_t = self.baro_t = -math.inf
        self.gyro = s.omega
        self.descent: LevelDescent | None = None
        self.descent_t0 = t
        self.seen = False
        self.rest_since: float | None = None
        self.state_back = False

    def track(self, t: float, f, w, baro) -> None:
        if f is not None and w is not None:
            self.imu_t = t
        if w is not None:
            self.gyro = w
        if baro is not None:
            self.baro_t = t
        q = self.att.update(t, self.gyro, f)
        self.vert.update(t, q, f, baro)

    def imu_lost(self, t: float, timeout: float) -> bool:
        return t - self.imu_t > timeout

    def touched_down(self, t: float, rate: float, speed_max: float, rest_s: float) -> bool:
        vz = self.vert.vz
        if not self.seen:
            self.seen = vz >= DESCENT_SEEN * rate or t - self.descent_t0 >= DESCENT_SEEN_S
            return False
        if abs(vz) < speed_max:
            if self.rest_since is None:
                self.rest_since = t
            return t - self.rest_since >= rest_s
        self.rest_since = None
        return False


class OdometryCheck:
    """One check of the ODOMETRY samples as `Failsafes.odometry_usable` runs it. `check` judges each sample
    (`update(t, p, v) -> bool`, `refusing`: the last one was refused; estimation/position_gate.py,
    estimation/position_watch.py); a refused sample is counted in the source stats' field `count`, the
    first refusal of a run is told by `entry(t, check)`, the first sample taken again by `exit(t)`."""

    __slots__ = ("check", "count", "entry", "exit")

    def __init__(self, check, count: str, entry, exit_):
        self.check, self.count, self.entry, self.exit = check, count, entry, exit_


def _kept(current: OdometryCheck | None, limit: float, attr: str, make) -> OdometryCheck | None:
    """An ODOMETRY check for limit (<= 0: off): the current one with its limit (its `attr`) set, so it keeps
    its state, or a new one, make(limit)."""
    if limit <= 0:
        return None
    if current is None:
        return make(limit)
    setattr(current.check, attr, limit)
    return current


class Failsafes:
    """See the module doc. sup: the Supervisor acted through; g [m/s^2]."""

    def __init__(self, cfg: FailsafeConfig, sup: Supervisor, g: float = 9.81):
        self.cfg, self.sup, self.g = cfg, sup, g
        self.gcs = Presence(cfg.dl_loss_t)
        self.gps = Presence(cfg.gps_timeout_s)
        self.blind: BlindFlight | None = None     # tracking since the state stopped (None: it is fresh)
        self.descending = False                   # the state-loss descent flies the vehicle
        self._active: str | None = None           # the failsafe whose action is in force (`active`)
        self.due = math.inf                       # tick() is owed from this time on
        self.on_takeover = None                   # called when a GCS takes the vehicle back from the descent
        # the ODOMETRY checks (None: off): the position gate (FS_ODOM_GATE), the frozen-position watch
        # (FS_ODOM_STALE_T); the owner runs those enabled on each sample (`odometry_usable`)
        self.gate: OdometryCheck | None = None
        self.odom: OdometryCheck | None = None
        self.odometry_checks: tuple[OdometryCheck, ...] = ()
        self._odometry(cfg)

    @property
    def active(self) -> str | None:
        """The failsafe whose action is in force ("state_loss", "gcs_link_loss") or None; the supervisor's
        status carries it (HEARTBEAT's system_status is CRITICAL meanwhile, as on PX4)."""
        return self._active

    @active.setter
    def active(self, name: str | None) -> None:
        self._active = self.sup.failsafe = name

    # ------------------------------------------------------------------ configuration

    def configure(self, cfg: FailsafeConfig) -> None:
        self.cfg = cfg
        self.gcs.timeout, self.gps.timeout = cfg.dl_loss_t, cfg.gps_timeout_s
        self._odometry(cfg)
        self._due()

    def _odometry(self, cfg: FailsafeConfig) -> None:
        """The ODOMETRY checks cfg enables; one kept across a change of its limit keeps its state."""
        self.gate = _kept(self.gate, cfg.odom_gate_m, "gate", lambda limit: OdometryCheck(
            PositionGate(limit), "jumped", self._odometry_jumped, self._odometry_consistent))
        self.odom = _kept(self.odom, cfg.odom_stale_t, "timeout", lambda limit: OdometryCheck(
            FrozenPosition(limit), "frozen", self._odometry_frozen, self._odometry_moving))
        self.odometry_checks = tuple(c for c in (self.gate, self.odom) if c is not None)

    def _due(self) -> None:
        self.due = min(self.gcs.due, self.gps.due)

    # ------------------------------------------------------------------ what is heard

    def gcs_heartbeat(self, t: float) -> None:
        if self.gcs.heard(t):
            self._say("gcs_link_loss", "exit", t, "GCS link regained"
                      + (": the failsafe goes on until a GCS changes the mode" if self.active == "gcs_link_loss"
                         else ""), INFO if self.sup.armed else None)
        self._due()

    def gps_fix(self, t: float, ok: bool) -> None:
        if ok:
            if self.gps.heard(t):
                self._say("gps_loss", "exit", t, "GPS regained", INFO)
                self._health()
            self._due()

    def tick(self, t: float, s) -> None:
        """Judge the link and GPS deadlines (the owner calls it once t >= due); s: the state, if fresh."""
        if self.gcs.check(t):
            self._link_lost(t, s)
        if self.gps.check(t):
            self._say("gps_loss", "entry", t, f"GPS lost (no 3D fix for {self.cfg.gps_timeout_s:g} s): "
                      "not used by the state source, flight goes on", WARNING, since=self.gps.last)
            self._health()
        self._due()

    def _link_lost(self, t: float, s) -> None:
        action = DLL_ACTIONS.get(self.cfg.dll_action)
        sup = self.sup
        flying = sup.armed and sup.landed not in (Landed.ON_GROUND, Landed.UNDEFINED)
        if action is None or not flying or self.descending or s is None:
            # disarmed: logged, not said (nothing is at stake, and the GCS it would tell is gone)
            self._say("gcs_link_loss", "entry", t, "GCS link lost" + ("" if action is None else
                      f" (no action {'on the ground' if not flying else 'now'})"),
                      WARNING if sup.armed else None, since=self.gcs.last, action=None)
            return
        self.active = "gcs_link_loss"
        self._say("gcs_link_loss", "entry", t, f"GCS link lost: failsafe {action.upper()}", CRITICAL,
                  since=self.gcs.last, action=action)
        if action == "terminate":
            self._terminate(t, "GCS link lost")
        elif action == "hold" and sup.mode != Mode.HOLD:
            sup.hold(t, s)
        elif action == "rtl" and sup.mode != Mode.RTL:
            sup.rtl(t, s)
        elif action == "land" and sup.mode != Mode.LAND:
            sup.land(t, s)

    # ------------------------------------------------------------------ the state estimate

    def odometry_usable(self, s, stats) -> bool:
        """The ODOMETRY checks enabled (`odometry_checks`, in order) on a state sample s (checked, newer
        than the last one taken): True when it may be used. A refused sample is counted in stats (a
        SourceStats); the first refusal of a run and the first sample taken again after it are told."""
        t = s.t
        for c in self.odometry_checks:
            check = c.check
            was = check.refusing
            if check.update(t, s.p, s.v):
                if was:
                    c.exit(t)
                continue
            setattr(stats, c.count, getattr(stats, c.count) + 1)
            if not was:
                c.entry(t, check)
            return False
        return True

    def _odometry_frozen(self, t: float, w: FrozenPosition) -> None:
        """The ODOMETRY position was just judged frozen (self.odom): its samples are refused from now on."""
        self._say("odometry_frozen", "entry", t, f"odometry position frozen for {t - w.since:.3f} s while its "
                  f"velocity moved {w.moved:.3f} m: state source refused", CRITICAL if self.sup.armed else WARNING,
                  since=w.since, moved_m=w.moved, min_moved_m=MOVED_M)

    def _odometry_moving(self, t: float) -> None:
        """The frozen ODOMETRY position changed again: its samples are used again."""
        self._say("odometry_frozen", "exit", t, "odometry position moving again: state source used", INFO)

    def _odometry_jumped(self, t: float, g: PositionGate) -> None:
        """The first ODOMETRY sample of a run of refusals by the position gate (self.gate)."""
        self._say("odometry_jump", "entry", t, f"odometry position jumped beyond {g.gate:.2f} m of its "
                  "prediction: samples refused", CRITICAL if self.sup.armed else WARNING, gate_m=g.gate)

    def _odometry_consistent(self, t: float) -> None:
        """A sample taken again after the gate's refusals."""
        self._say("odometry_jump", "exit", t, "odometry position consistent again: state source used", INFO)

    def state_missing(self, t: float, s, sample) -> None:
        """A control period without a new state (s: the last good one): track the IMU from it."""
        if self.blind is None:
            self.blind = BlindFlight(s, t, self.g)
        self.blind.track(t, *sample)

    def state_fresh(self, t: float) -> None:
        """A new state arrived: tracking ends, unless the descent flies (it goes on: said once)."""
        b = self.blind
        if b is None:
            return
        if not self.descending:
            self.blind = None
        elif not b.state_back:
            b.state_back = True
            self._say("state_loss", "state_back", t, "state estimate back: the descent goes on until a GCS "
                      "changes the mode", INFO)

    def state_lost(self, t: float, s, sample, timeout: float, controller, since: float | None = None
                   ) -> tuple | None:
        """Armed and the state older than FS_STATE_TO (s: the last good one, or None; since: the time
        of its source's last sample when that is not s.t, as for the IMU-aided source): the rotor
        commands of this period, or None (disarmed: the owner commands zero)."""
        if not self.sup.armed:                  # disarmed by a GCS (or anything) meanwhile: nothing to fly
            if self.descending:
                self._end_descent()
            self.blind = None
            return None
        if self.blind is None:
            if s is None:
                self._terminate(t, "no state estimate")
                return None
            self.blind = BlindFlight(s, t, self.g, since)
        b = self.blind
        b.track(t, *sample)
        if not self.descending:
            return self._enter_state_loss(t, b, timeout, controller)
        return self._descend(t, b, timeout, controller)

    def _enter_state_loss(self, t: float, b: BlindFlight, timeout: float, controller):
        sup = self.sup
        if sup.landed in (Landed.ON_GROUND, Landed.UNDEFINED):
            self._say("state_loss", "entry", t, "state estimate lost on the ground: disarming", CRITICAL,
                      since=b.since, action="disarm")
            self.blind = None
            sup.disarm(t, force=True)
            return None
        self.active = "state_loss"
        imu = not b.imu_lost(t, timeout)
        action = STATE_ACTIONS.get(self.cfg.state_action, "descend") if imu else "terminate"
        why = f"state estimate lost for {t - b.since:.3f} s" + ("" if imu else ", no IMU either")
        self._say("state_loss", "entry", t, f"{why}: failsafe {action.upper()}", CRITICAL, since=b.since,
                  action=action)
        if action == "terminate":
            self._terminate(t, "state estimate lost")
            return None
        cfg = controller.cfg
        w, x, y, z = b.att.q
        yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        b.descent = LevelDescent(cfg.inertia, controller.estimator.mass_hat, self.g, yaw, sup.cfg.descent_speed)
        b.descent_t0 = t
        self.descending = True
        sup.failsafe_descent(t)
        self._health()
        return self._descend(t, b, timeout, controller)

    def _descend(self, t: float, b: BlindFlight, timeout: float, controller):
        sup = self.sup
        if b.imu_lost(t, timeout):
            self._say("state_loss", "imu_lost", t, "IMU lost in the descent: failsafe TERMINATE", CRITICAL,
                      since=b.imu_t, action="terminate")
            self._terminate(t, "IMU lost")
            return None
        c = sup.cfg
        if b.touched_down(t, b.descent.rate, c.land_speed_max, c.land_detect_s):
            self._say("state_loss", "touchdown", t, "failsafe descent: touchdown, disarming", INFO, since=b.since)
            self._end_descent()
            sup.set_landed(Landed.ON_GROUND)
            sup.disarm(t, force=True)
            return None
        thrust, tau = b.descent.step(b.att.q, b.gyro, b.vert.vz)
        mixer = controller.mixer
        w2 = mixer.squared_speeds(thrust, tau)
        inv = 1.0 / mixer.w_max
        return (math.sqrt(w2[0]) * inv, math.sqrt(w2[1]) * inv, math.sqrt(w2[2]) * inv, math.sqrt(w2[3]) * inv)

    def _end_descent(self) -> None:
        self.descending = False
        self.blind = None
        self.active = None
        self._health()

    def _terminate(self, t: float, why: str) -> None:
        self.descending = False
        self.blind = None
        self.active = None                  # disarmed: nothing is in force any more
        self.sup.terminate(t, f"failsafe: {why}")
        self._health()

    # ------------------------------------------------------------------ a GCS takes over

    def takeover(self, t: float, state_fresh: bool) -> str | None:
        """A GCS asks for a mode: None to let it (it ends the failsafe in force), or why not."""
        if not self.sup.armed:
            return None
        if self.descending or (self.blind is not None and not state_fresh):
            if not state_fresh:
                return "failsafe: no state estimate, mode change refused"
            self._say("state_loss", "exit", t, "failsafe descent ended: GCS took over", INFO)
            self._end_descent()
            if self.on_takeover is not None:
                self.on_takeover()
        elif self.active is not None:
            self._say(self.active, "exit", t, "failsafe ended: GCS changed the mode", INFO)
            self.active = None
        return None

    # ------------------------------------------------------------------ what it tells

    def _health(self) -> None:
        """SYS_STATUS health the failsafes know better than the estimate's freshness."""
        alive = lost = 0
        b = self.blind
        if self.descending and b is not None:
            alive = IMU_ALIVE | (SENSOR_ABSOLUTE_PRESSURE if b.baro_t > -math.inf else 0)
            lost = SENSOR_GPS | SENSOR_PREARM_CHECK
        if self.gps.lost:
            lost |= SENSOR_GPS
        self.sup.sensors = (alive & ESTIMATE_BITS, lost & ESTIMATE_BITS)

    def _say(self, name: str, phase: str, t: float, text: str, severity: int | None, **extra) -> None:
        """A STATUSTEXT (unless severity is None) and the "failsafe" event the log keeps."""
        if severity is not None:
            self.sup.text(text, severity)
        if phase in ("entry", "imu_lost") and extra.get("action"):
            self.sup.failsafe_taken(t, name, extra["action"])
        self.sup.events.append(Event("failsafe", {"name": name, "phase": phase, "t": t, "text": text,
                                                  **extra}))
