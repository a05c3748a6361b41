"""State sources: turn what arrives on the HIL link into the VehicleState the controller consumes.

mocap (ODOMETRY: position, attitude, velocity and body rates, as a motion-capture system gives them) and
ground truth (HIL_STATE_QUATERNION) are taken as they are; the IMU-aided source ("ground_truth_imu",
estimation/inertial.py) propagates HIL_SENSOR between ground-truth corrections, with the same output, so
control code never changes. Samples that are not finite, have a
non-unit quaternion or positions beyond any plausible flight are refused and counted, never used; so
are IMU samples (HIL_SENSOR, for the IMU-aided source) that are not finite or beyond any real IMU's
range (`imu_refused`).
"""
from __future__ import annotations

from math import isfinite, sqrt

from quav_wire.geodesy import ned_from_global

from .state import VehicleState

MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_BODY_FRD = 12
MAV_FRAME_LOCAL_FRD = 20
_MAX_ABS = 1e5          # m, m/s, rad/s: anything larger is a broken sample
IMU_MAX_ACCEL = 2000.0  # m/s^2 (~200 g) and
IMU_MAX_GYRO = 200.0    # rad/s (~11500 deg/s): several times any MEMS IMU's range; beyond: a broken sample


class SourceStats:
    __slots__ = ("accepted", "nonfinite", "bad_quaternion", "out_of_range", "bad_frame", "imu_refused", "frozen",
                 "jumped")

    def __init__(self):
        self.accepted = self.nonfinite = self.bad_quaternion = self.out_of_range = self.bad_frame = 0
        self.imu_refused = 0
        self.frozen = 0     # ODOMETRY samples refused as a frozen position (estimation/position_watch.py)
        self.jumped = 0     # ODOMETRY samples refused as a position jump (estimation/position_gate.py)

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__slots__}


def _checked(t, p, v, q, w, stats: SourceStats) -> VehicleState | None:
    total = p[0] + p[1] + p[2] + v[0] + v[1] + v[2] + q[0] + q[1] + q[2] + q[3] + w[0] + w[1] + w[2]
    if not isfinite(total):
        stats.nonfinite += 1
        return None
    n = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if abs(n - 1.0) > 1e-3:
        stats.bad_quaternion += 1
        return None
    if max(abs(p[0]), abs(p[1]), abs(p[2]), abs(v[0]), abs(v[1]), abs(v[2]),
           abs(w[0]), abs(w[1]), abs(w[2])) > _MAX_ABS:
        stats.out_of_range += 1
        return None
    stats.accepted += 1
    inv = 1.0 / n
    return VehicleState(t, p, v, (q[0] * inv, q[1] * inv, q[2] * inv, q[3] * inv), w)


def imu_usable(f, w, stats: SourceStats) -> bool:
    """Whether an IMU sample (specific force f [m/s^2], body rates w [rad/s]) is finite and within
    IMU_MAX_ACCEL / IMU_MAX_GYRO; a refused one is counted (`imu_refused`)."""
    # NaN fails every comparison, so the bounds test refuses it together with +-inf
    if (abs(f[0]) <= IMU_MAX_ACCEL and abs(f[1]) <= IMU_MAX_ACCEL and abs(f[2]) <= IMU_MAX_ACCEL
            and abs(w[0]) <= IMU_MAX_GYRO and abs(w[1]) <= IMU_MAX_GYRO and abs(w[2]) <= IMU_MAX_GYRO):
        return True
    stats.imu_refused += 1
    return False


def from_odometry(rec, t: float, stats: SourceStats) -> VehicleState | None:
    """ODOMETRY (frame LOCAL_NED; twist in LOCAL_NED/LOCAL_FRD or BODY_FRD, rotated to NED) -> state."""
    if rec.frame_id not in (MAV_FRAME_LOCAL_NED, MAV_FRAME_LOCAL_FRD):
        stats.bad_frame += 1
        return None
    q = rec.q
    vx, vy, vz = rec.vx, rec.vy, rec.vz
    if rec.child_frame_id == MAV_FRAME_BODY_FRD:
        w, x, y, z = q
        vx, vy, vz = (
            (1 - 2 * (y * y + z * z)) * vx + 2 * (x * y - w * z) * vy + 2 * (x * z + w * y) * vz,
            2 * (x * y + w * z) * vx + (1 - 2 * (x * x + z * z)) * vy + 2 * (y * z - w * x) * vz,
            2 * (x * z - w * y) * vx + 2 * (y * z + w * x) * vy + (1 - 2 * (x * x + y * y)) * vz,
        )
    elif rec.child_frame_id not in (MAV_FRAME_LOCAL_NED, MAV_FRAME_LOCAL_FRD):
        stats.bad_frame += 1
        return None
    return _checked(t, (rec.x, rec.y, rec.z), (vx, vy, vz), tuple(q),
                    (rec.rollspeed, rec.pitchspeed, rec.yawspeed), stats)


def from_ground_truth(rec, t: float, origin_lla: tuple[float, float, float], stats: SourceStats) -> VehicleState | None:
    """HIL_STATE_QUATERNION (lat/lon degE7, alt mm, cm/s) -> state, positions projected about origin_lla
    with quav_wire.geodesy's map (the one mission waypoints use)."""
    n, e = ned_from_global(rec.lat * 1e-7, rec.lon * 1e-7, origin_lla[:2])
    d = origin_lla[2] - rec.alt * 1e-3
    return _checked(t, (n, e, d), (rec.vx * 0.01, rec.vy * 0.01, rec.vz * 0.01), tuple(rec.attitude_quaternion),
                    (rec.rollspeed, rec.pitchspeed, rec.yawspeed), stats)


class PositionSmoother:
    """Complementary filter for mocap positions that arrive as float32.

    p_hat <- p_hat + dt (v_prev + v) / 2 + gain (p_measured - p_hat - dt (v_prev + v) / 2)

    float32 on the wire holds a position of 2-4 m to 2.4e-7-4.8e-7 m. The paper's outer loop turns a
    step of that size into a 3e-5 rad step of the desired roll or pitch, and the second difference of
    that (for eta_dd_d) into tens of rad/s^2: the cascade shakes itself apart. Velocity is resolved 10x
    finer (and far less amplified), so integrating it and pulling slowly towards the measured position
    (gain per sample; 0.01 at 1 kHz is a 0.1 s time constant) gives a smooth position without bias.
    gain = 1 passes the measurement through.
    """

    __slots__ = ("gain", "_p", "_v", "_t")

    def __init__(self, gain: float):
        if not 0.0 < gain <= 1.0:
            raise ValueError(f"position smoothing gain must be in (0, 1], got {gain!r}")
        self.gain = gain
        self.reset()

    def reset(self) -> None:
        self._p = self._v = self._t = None

    def __call__(self, s: VehicleState) -> VehicleState:
        p, v = s.p, s.v
        if self._p is not None and s.t == self._t:
            # the same instant again (a re-sent or re-stamped sample): no new measurement; taking it
            # as a restart would step the estimate by up to v dt, enough to throw the vehicle off
            return VehicleState(s.t, self._p, v, s.q, s.omega)
        if self._p is None or s.t < self._t or s.t - self._t > 0.05:
            out = p                     # first sample, or after a gap: take the measurement
        else:
            h = 0.5 * (s.t - self._t)
            vp = self._v
            pred = (self._p[0] + h * (vp[0] + v[0]), self._p[1] + h * (vp[1] + v[1]), self._p[2] + h * (vp[2] + v[2]))
            k = self.gain
            out = (pred[0] + k * (p[0] - pred[0]), pred[1] + k * (p[1] - pred[1]), pred[2] + k * (p[2] - pred[2]))
        self._p, self._v, self._t = out, v, s.t
        return VehicleState(s.t, out, v, s.q, s.omega)
