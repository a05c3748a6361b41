"""Quaternion rigid-body plant of the "+" quad-rotor: the truth the sensors will sample.

Frames and units: world NED [m, m/s], body FRD, quaternion q = (w, x, y, z) rotating body vectors
into NED, body rates omega [rad/s], Euler angles ZYX (R = Rz(psi) Ry(theta) Rx(phi)) [rad], rotor
speeds [rad/s], time [s].

Equations (no singularity; equivalent to the paper's Euler-angle model, see docs/paper_notes.md §1):

    p_dot     = v
    m v_dot   = m g e3 + R(q) (0, 0, -T) + f_e                     (f_e: world force of the wrench)
    q_dot     = 1/2 q ⊗ (0, omega)
    I omega_dot = tau_rotors + tau_body_ext + Q(eta)^-T tau_e - omega × I omega

with T, tau_rotors from rotors.rotor_wrench and the external wrench from wrench.ExternalWrench.

Integration: fixed step dt (default 1 ms), classical RK4 (or forward Euler), the rotor command held
constant over the step (zero-order hold). Rotor lag is solved exactly and evaluated at the RK4
stage times (see rotors.py). The quaternion is renormalised after every step.

Ground contact (``ground=True``): the ground is the plane z = 0 (NED: z > 0 is below it).
- While ``on_ground``, if the net vertical force (weight + f_e,z - thrust's vertical component, with
  the rotor speeds at the end of the step) points down or is zero, nothing moves: the vehicle rests
  at z = 0 with zero velocity and body rate, its attitude frozen (no tipping is modelled).
  As soon as it points up, the step is integrated normally and the vehicle lifts off.
- In flight, a step that ends below the ground (z > 0) is a perfectly inelastic touchdown: z is set
  to 0, velocity and body rate to zero (no bounce, no sinking, no sliding), ``on_ground`` becomes True.
A plant created with z >= 0 starts on the ground, at rest.

Held (the paper's start): while ``held``, nothing moves (the pose is frozen, velocity and body rate
are zero), time advances and the rotors still follow their commands (so a released vehicle has
spun-up motors). ``release()`` lets go; the wrench's start time counts from there by default.

Reference: ``state_derivative(vehicle, state, rotor_speeds, omega_cmd, wrench)`` is the same right-hand
side written term by term (plus the rotor lag's derivative); ``step`` unrolls it into its RK4 stages
for speed, and tests/unit/test_plant_reference.py holds one to the other at random states.

Hot path: plain floats and the math module only, no allocation beyond the new state tuples. The
state is kept as a 13-tuple (px, py, pz, vx, vy, vz, qw, qx, qy, qz, wx, wy, wz) and rotor speeds
as a 4-tuple; ``state`` and ``rotor_speeds`` hand those tuples out without copying (immutable).
"""
from __future__ import annotations

import math
from typing import Sequence

from .rotation import to_body
from .rotors import RotorModel, rotor_wrench
from .sensors import specific_force_body
from .vehicle import VehicleParams
from .wrench import NO_WRENCH, ExternalWrench, body_torque_from_euler_torque_sc

__all__ = ["Plant", "quat_from_euler", "euler_from_quat", "INTEGRATORS", "state_derivative", "rotation_matrix",
           "quat_multiply"]

INTEGRATORS = ("rk4", "euler")

Vec3 = tuple[float, float, float]
Vec4 = tuple[float, float, float, float]

_COS_MIN2 = 1e-12  # lower limit of cos^2(theta) in the tau_e map (gimbal lock)


def quat_from_euler(phi: float, theta: float, psi: float) -> Vec4:
    """Unit quaternion (w, x, y, z) body→NED of ZYX Euler angles [rad]."""
    cr, sr = math.cos(0.5 * phi), math.sin(0.5 * phi)
    cp, sp = math.cos(0.5 * theta), math.sin(0.5 * theta)
    cy, sy = math.cos(0.5 * psi), math.sin(0.5 * psi)
    return (cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


def euler_from_quat(q: Sequence[float]) -> Vec3:
    """ZYX Euler angles (phi, theta, psi) [rad] of a unit quaternion (w, x, y, z); psi in (-pi, pi]."""
    w, x, y, z = q
    s = 2.0 * (w * y - x * z)
    if s > 1.0:
        s = 1.0
    elif s < -1.0:
        s = -1.0
    return (math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)),
            math.asin(s),
            math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


# ---------------------------------------------------------------------- reference derivative
# The equations of the module doc written as plainly as possible, one line per physical term.
# Not used on the hot path: Plant.step unrolls the same right-hand side into its RK4 stages, and
# tests/unit/test_plant_dynamics.py holds the two together step for step.


def quat_multiply(p: Sequence[float], q: Sequence[float]) -> Vec4:
    """Hamilton product p ⊗ q of quaternions (w, x, y, z)."""
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return (pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw)


def rotation_matrix(q: Sequence[float]) -> tuple[Vec3, Vec3, Vec3]:
    """R(q) body→NED (rows), in the homogeneous form (|q|^2 R for a non-unit q, as an RK4 stage has)."""
    w, x, y, z = q
    return ((w * w + x * x - y * y - z * z, 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)),
            (2.0 * (x * y + w * z), w * w - x * x + y * y - z * z, 2.0 * (y * z - w * x)),
            (2.0 * (x * z - w * y), 2.0 * (y * z + w * x), w * w - x * x - y * y + z * z))


def _euler_torque_in_body(tau_e: Sequence[float], R: tuple[Vec3, Vec3, Vec3]) -> Vec3:
    """Q(eta)^-T tau_e with theta and phi read off R's third row (-sθ, sφ cθ, cφ cθ)."""
    _, r32, r33 = R[2]
    ct = math.sqrt(max(r32 * r32 + r33 * r33, _COS_MIN2))   # cos theta, limited at gimbal lock
    return body_torque_from_euler_torque_sc(tau_e, r32 / ct, r33 / ct, -R[2][0], ct)


def state_derivative(vehicle: VehicleParams, state: Sequence[float], rotor_speeds: Sequence[float],
                     omega_cmd: Sequence[float] | None = None, wrench: ExternalWrench = NO_WRENCH
                     ) -> tuple[tuple[float, ...], Vec4 | None]:
    """(x_dot, rotor_dot) of the free rigid body (no ground, not held) with the wrench acting.

    state: the Plant's 13-tuple (p, v, q, omega); rotor_speeds [rad/s]; omega_cmd: the clamped
    command the rotors lag towards. x_dot = (p_dot, v_dot, q_dot, omega_dot); rotor_dot =
    (omega_cmd - rotor_speeds) / motor_tau, or None when the model has no lag (speed = command).
    """
    v = vehicle
    p_dot = tuple(state[3:6])
    q = state[6:10]
    omega = state[10:13]
    R = rotation_matrix(q)
    thrust, *tau_rotors = rotor_wrench(*rotor_speeds, v.c_t, v.c_q, v.arm)

    # m v_dot = m g e3 + R (0, 0, -T) + f_e
    thrust_world = tuple(R[i][2] * -thrust for i in range(3))
    gravity = (0.0, 0.0, v.g)
    v_dot = tuple(gravity[i] + (thrust_world[i] + wrench.force_world[i]) / v.mass for i in range(3))

    # q_dot = 1/2 q ⊗ (0, omega)
    q_dot = tuple(0.5 * c for c in quat_multiply(q, (0.0, *omega)))

    # I omega_dot = tau_rotors + tau_body_ext + Q^-T tau_e - omega × I omega
    inertia = v.inertia
    tau_e = _euler_torque_in_body(wrench.torque_euler, R)
    tau = tuple(tau_rotors[i] + wrench.torque_body[i] + tau_e[i] for i in range(3))
    gyro = _cross(omega, tuple(inertia[i] * omega[i] for i in range(3)))
    omega_dot = tuple((tau[i] - gyro[i]) / inertia[i] for i in range(3))

    rotor_dot = None
    if v.motor_tau > 0.0 and omega_cmd is not None:
        rotor_dot = tuple((c - r) / v.motor_tau for c, r in zip(omega_cmd, rotor_speeds))
    return p_dot + v_dot + q_dot + omega_dot, rotor_dot


def _cross(a: Sequence[float], b: Sequence[float]) -> Vec3:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _vec(value: Sequence[float], n: int, name: str) -> tuple[float, ...]:
    out = tuple(float(x) for x in value)
    if len(out) != n or not all(math.isfinite(x) for x in out):
        raise ValueError(f"{name} must be {n} finite numbers, got {value!r}")
    return out


class Plant:
    """The simulated vehicle (see the module doc).

    Plant(vehicle, dt=0.001, integrator="rk4", *, position=(0,0,0) [m NED], velocity [m/s NED],
          quaternion=(1,0,0,0) (w,x,y,z) body→NED, body_rates [rad/s FRD], rotor_speeds [rad/s]
          (default: omega_min), held=False, ground=True, wrench=None, t0=0.0 [s])

    step(omega_cmd): advance one dt under the commanded rotor speeds (4 magnitudes, rad/s), clamped
    to [omega_min, omega_max]; a NaN command raises ValueError and changes nothing.
    """

    __slots__ = (
        "vehicle", "dt", "integrator", "rotors", "ground",
        # constants
        "_rk4", "_lag", "_a", "_ah", "_lo", "_hi", "_m", "_minv", "_g", "_ct", "_cq", "_lct",
        "_jx", "_jy", "_jz", "_kx", "_ky", "_kz",
        # state
        "_x", "_r", "_c", "_k", "_t0", "_held", "_on_ground", "_k_release",
        # wrench
        "_wrench", "_w_on", "_k_on", "_fex", "_fey", "_fez", "_tbx", "_tby", "_tbz",
        "_te", "_te1", "_te2", "_te3",
        # faults (set_rotor_faults, set_fault_wrench): rotor speed rules, effectiveness, per-rotor lag, extra wrench, mass
        "_rf", "_eff", "_eff_sqrt", "_a4", "_ah4", "_xf_on", "_xfx", "_xfy", "_xfz", "_xtx", "_xty", "_xtz", "_m0",
    )

    def __init__(self, vehicle: VehicleParams, dt: float = 0.001, integrator: str = "rk4", *,
                 position: Sequence[float] = (0.0, 0.0, 0.0),
                 velocity: Sequence[float] = (0.0, 0.0, 0.0),
                 quaternion: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
                 body_rates: Sequence[float] = (0.0, 0.0, 0.0),
                 rotor_speeds: Sequence[float] | None = None,
                 held: bool = False, ground: bool = True,
                 wrench: ExternalWrench | None = None, t0: float = 0.0):
        if not isinstance(vehicle, VehicleParams):
            raise TypeError(f"vehicle must be VehicleParams, got {type(vehicle).__name__}")
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {', '.join(INTEGRATORS)}, got {integrator!r}")
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        self.vehicle = vehicle
        self.dt = float(dt)
        self.integrator = integrator
        self.ground = bool(ground)
        self.rotors = RotorModel.from_vehicle(vehicle, self.dt)
        v = vehicle
        self._rk4 = integrator == "rk4"
        self._lag = self.rotors.has_lag
        self._a = self.rotors.decay
        self._ah = self.rotors.decay_half
        self._a4 = (self._a,) * 4
        self._ah4 = (self._ah,) * 4
        self._rf = None
        self._eff = self._eff_sqrt = None
        self._xf_on = False
        self._xfx = self._xfy = self._xfz = self._xtx = self._xty = self._xtz = 0.0
        self._m0 = v.mass
        self._lo = v.omega_min
        self._hi = v.omega_max
        self._m = v.mass
        self._minv = 1.0 / v.mass
        self._g = v.g
        self._ct = v.c_t
        self._cq = v.c_q
        self._lct = v.arm * v.c_t
        self._jx = 1.0 / v.ixx
        self._jy = 1.0 / v.iyy
        self._jz = 1.0 / v.izz
        self._kx = (v.iyy - v.izz) / v.ixx
        self._ky = (v.izz - v.ixx) / v.iyy
        self._kz = (v.ixx - v.iyy) / v.izz
        self._wrench = NO_WRENCH
        self._clear_wrench_terms()
        self._k_on = None
        self.reset(position=position, velocity=velocity, quaternion=quaternion, body_rates=body_rates,
                   rotor_speeds=rotor_speeds, held=held, t0=t0)
        self.set_wrench(wrench)

    # ------------------------------------------------------------------ set-up

    def reset(self, *, position: Sequence[float] = (0.0, 0.0, 0.0),
              velocity: Sequence[float] = (0.0, 0.0, 0.0),
              quaternion: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
              body_rates: Sequence[float] = (0.0, 0.0, 0.0),
              rotor_speeds: Sequence[float] | None = None,
              held: bool = False, t0: float = 0.0) -> None:
        """Put the vehicle in a new state at time t0 (the wrench restarts its timing)."""
        p = _vec(position, 3, "position")
        vel = _vec(velocity, 3, "velocity")
        q = _vec(quaternion, 4, "quaternion")
        w = _vec(body_rates, 3, "body_rates")
        if not math.isfinite(t0):
            raise ValueError(f"t0 must be finite, got {t0!r}")
        n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        if n < 1e-9:
            raise ValueError("quaternion must not be zero")
        q = tuple(c / n for c in q)
        if rotor_speeds is None:
            r = (self._lo,) * 4
        else:
            r = self.rotors.clamp(_vec(rotor_speeds, 4, "rotor_speeds"))
        self._on_ground = False
        if self.ground and p[2] >= 0.0:
            p = (p[0], p[1], 0.0)
            vel = (0.0, 0.0, 0.0)
            w = (0.0, 0.0, 0.0)
            self._on_ground = True
        if held:
            vel = (0.0, 0.0, 0.0)
            w = (0.0, 0.0, 0.0)
        self._x = p + vel + q + w
        self._r = r
        self._c = r
        self._k = 0
        self._t0 = float(t0)
        self._held = bool(held)
        self._k_release = None if held else 0
        self._schedule_wrench()

    def set_wrench(self, wrench: ExternalWrench | None) -> None:
        """Install an external wrench (None = none); its timing follows ExternalWrench's rules."""
        if wrench is not None and not isinstance(wrench, ExternalWrench):
            raise TypeError(f"wrench must be ExternalWrench or None, got {type(wrench).__name__}")
        self._wrench = NO_WRENCH if wrench is None else wrench
        self._schedule_wrench()

    def _clear_wrench_terms(self) -> None:
        self._w_on = False
        self._fex = self._fey = self._fez = 0.0
        self._tbx = self._tby = self._tbz = 0.0
        self._te = False
        self._te1 = self._te2 = self._te3 = 0.0

    def _schedule_wrench(self) -> None:
        """Work out the step index from which the wrench acts (None = not scheduled yet)."""
        self._clear_wrench_terms()
        self._k_on = None
        w = self._wrench
        if w.is_zero:
            return
        dt = self.dt
        if w.from_release:
            if self._k_release is None:
                return  # still held: scheduled at release
            k0 = self._k_release
            rel = w.t_start
        else:
            k0 = 0
            rel = w.t_start - self._t0
        k = k0 + max(0, math.ceil(rel / dt - 1e-9))
        self._k_on = k
        if self._k >= k:
            self._activate_wrench()

    def _activate_wrench(self) -> None:
        w = self._wrench
        minv = self._minv
        self._fex = w.force_world[0] * minv
        self._fey = w.force_world[1] * minv
        self._fez = w.force_world[2] * minv
        self._tbx, self._tby, self._tbz = w.torque_body
        self._te1, self._te2, self._te3 = w.torque_euler
        self._te = any(w.torque_euler)
        self._w_on = True
        self._k_on = None

    def set_rotor_faults(self, rotor=None) -> None:
        """Rotor faults from the next step on (quav_sitl_plant.faults): rotor is a
        faults.effects.RotorFaults (None: nominal) giving the speed each motor is driven to, its
        effectiveness on thrust and drag torque, and its lag."""
        if rotor is None or rotor.nominal:
            self._rf = self._eff = None
            self._a4, self._ah4 = (self._a,) * 4, (self._ah,) * 4
            self._lag = self.rotors.has_lag
            return
        self._rf = rotor if rotor.any_speed else None
        self._eff = None if rotor.effectiveness == [1.0, 1.0, 1.0, 1.0] else tuple(rotor.effectiveness)
        self._eff_sqrt = None if self._eff is None else tuple(math.sqrt(e) for e in self._eff)
        taus = [self.vehicle.motor_tau if lag is None else lag for lag in rotor.lag]
        dt = self.dt
        self._a4 = tuple(math.exp(-dt / tau) if tau > 0.0 else 0.0 for tau in taus)
        self._ah4 = tuple(math.exp(-0.5 * dt / tau) if tau > 0.0 else 0.0 for tau in taus)
        self._lag = any(tau > 0.0 for tau in taus)

    def set_speed_limit(self, omega: float) -> None:
        """The rotors' top speed [rad/s] from the next step on, within [omega_min, omega_max] (a pack
        whose voltage limits the motors: battery.py)."""
        v = self.vehicle
        self._hi = min(v.omega_max, max(v.omega_min, float(omega)))

    def set_fault_wrench(self, force_world: Sequence[float] = (0.0, 0.0, 0.0),
                         torque_body: Sequence[float] = (0.0, 0.0, 0.0), extra_mass: float = 0.0) -> None:
        """Fault wrenches from the next step on, held until set again: an extra world force [N] and
        body torque [N m] (wrench faults, drag, a payload's weight lever) and extra_mass [kg] (a payload;
        the inertia is kept). The defaults restore the nominal vehicle."""
        m = self._m0 + extra_mass
        if not (math.isfinite(m) and m >= 1e-3 * self._m0):
            raise ValueError(f"a payload of {extra_mass!r} kg leaves no vehicle (nominal mass {self._m0} kg)")
        if m != self._m:
            self._m, self._minv = m, 1.0 / m
            if self._w_on:
                self._activate_wrench()            # its force per unit mass changes with the mass
        fx, fy, fz = force_world
        tx, ty, tz = torque_body
        minv = self._minv
        self._xfx, self._xfy, self._xfz = fx * minv, fy * minv, fz * minv
        self._xtx, self._xty, self._xtz = float(tx), float(ty), float(tz)
        self._xf_on = bool(fx or fy or fz or tx or ty or tz)

    def hold(self) -> None:
        """Hold the vehicle still where it is (velocity and body rate set to zero)."""
        x = self._x
        self._x = x[0:3] + (0.0, 0.0, 0.0) + x[6:10] + (0.0, 0.0, 0.0)
        self._held = True

    def release(self) -> None:
        """Let the held vehicle go; a from-release wrench is timed from this instant."""
        if not self._held:
            return
        self._held = False
        self._k_release = self._k
        if self._wrench.from_release:
            self._schedule_wrench()

    # ------------------------------------------------------------------ stepping

    def steps(self, omega_cmd: Sequence[float], n: int) -> None:
        """n steps under the same command."""
        step = self.step
        for _ in range(n):
            step(omega_cmd)

    def step(self, omega_cmd: Sequence[float]) -> None:
        """Advance one dt under the commanded rotor speeds (w1..w4 [rad/s], held over the step)."""
        c1, c2, c3, c4 = omega_cmd
        lo = self._lo
        hi = self._hi
        rf = self._rf
        if rf is not None:
            c1, c2 = rf.command(0, c1, hi), rf.command(1, c2, hi)
            c3, c4 = rf.command(2, c3, hi), rf.command(3, c4, hi)
        if c1 < lo:
            c1 = lo
        elif c1 > hi:
            c1 = hi
        if c2 < lo:
            c2 = lo
        elif c2 > hi:
            c2 = hi
        if c3 < lo:
            c3 = lo
        elif c3 > hi:
            c3 = hi
        if c4 < lo:
            c4 = lo
        elif c4 > hi:
            c4 = hi
        s = c1 + c2 + c3 + c4
        if s != s:
            raise ValueError(f"rotor command contains NaN: {tuple(omega_cmd)!r}")
        self._c = (c1, c2, c3, c4)
        ct = self._ct
        cq = self._cq
        lct = self._lct
        minv = self._minv

        # ---- rotor speeds at the stage times, and the rotor wrench there
        if self._lag:
            a1, a2, a3, a4 = self._r                     # start of step
            e1, e2, e3, e4 = self._ah4
            b1 = c1 + (a1 - c1) * e1                     # mid step
            b2 = c2 + (a2 - c2) * e2
            b3 = c3 + (a3 - c3) * e3
            b4 = c4 + (a4 - c4) * e4
            e1, e2, e3, e4 = self._a4
            d1 = c1 + (a1 - c1) * e1                     # end of step
            d2 = c2 + (a2 - c2) * e2
            d3 = c3 + (a3 - c3) * e3
            d4 = c4 + (a4 - c4) * e4
            self._r = (d1, d2, d3, d4)
            s1 = d1 * d1
            s2 = d2 * d2
            s3 = d3 * d3
            s4 = d4 * d4
            eff = self._eff
            if eff is not None:                          # a weakened rotor: thrust and drag torque
                s1, s2, s3, s4 = s1 * eff[0], s2 * eff[1], s3 * eff[2], s4 * eff[3]
            Fd = ct * (s1 + s2 + s3 + s4) * minv          # end: thrust / m
            Xd = lct * (s4 - s2)
            Yd = lct * (s1 - s3)
            Zd = cq * (s2 + s4 - s1 - s3)
        else:
            self._r = self._c
            s1 = c1 * c1
            s2 = c2 * c2
            s3 = c3 * c3
            s4 = c4 * c4
            eff = self._eff
            if eff is not None:
                s1, s2, s3, s4 = s1 * eff[0], s2 * eff[1], s3 * eff[2], s4 * eff[3]
            Fd = ct * (s1 + s2 + s3 + s4) * minv
            Xd = lct * (s4 - s2)
            Yd = lct * (s1 - s3)
            Zd = cq * (s2 + s4 - s1 - s3)

        k = self._k
        self._k = k + 1
        if self._held:
            return
        if self._k_on is not None and k >= self._k_on:
            self._activate_wrench()

        px, py, pz, vx, vy, vz, qw, qx, qy, qz, wx, wy, wz = self._x
        G = self._g
        if self._w_on:
            AX = self._fex
            AY = self._fey
            G += self._fez
            tbx = self._tbx
            tby = self._tby
            tbz = self._tbz
            Xd += tbx
            Yd += tby
            Zd += tbz
        else:
            AX = AY = 0.0
            tbx = tby = tbz = 0.0
        if self._xf_on:                                  # fault wrenches (set_fault_wrench)
            AX += self._xfx
            AY += self._xfy
            G += self._xfz
            tbx += self._xtx
            tby += self._xty
            tbz += self._xtz
            Xd += self._xtx
            Yd += self._xty
            Zd += self._xtz

        if self._on_ground:
            # net downward specific force with the end-of-step thrust; rest while it is >= 0
            if G - Fd * (qw * qw - qx * qx - qy * qy + qz * qz) >= 0.0:
                return
            self._on_ground = False

        if self._lag:
            s1 = a1 * a1
            s2 = a2 * a2
            s3 = a3 * a3
            s4 = a4 * a4
            if eff is not None:
                s1, s2, s3, s4 = s1 * eff[0], s2 * eff[1], s3 * eff[2], s4 * eff[3]
            Fa = ct * (s1 + s2 + s3 + s4) * minv
            Xa = lct * (s4 - s2) + tbx
            Ya = lct * (s1 - s3) + tby
            Za = cq * (s2 + s4 - s1 - s3) + tbz
            s1 = b1 * b1
            s2 = b2 * b2
            s3 = b3 * b3
            s4 = b4 * b4
            if eff is not None:
                s1, s2, s3, s4 = s1 * eff[0], s2 * eff[1], s3 * eff[2], s4 * eff[3]
            Fb = ct * (s1 + s2 + s3 + s4) * minv
            Xb = lct * (s4 - s2) + tbx
            Yb = lct * (s1 - s3) + tby
            Zb = cq * (s2 + s4 - s1 - s3) + tbz
        else:
            Fa = Fb = Fd
            Xa = Xb = Xd
            Ya = Yb = Yd
            Za = Zb = Zd

        jx = self._jx
        jy = self._jy
        jz = self._jz
        kx = self._kx
        ky = self._ky
        kz = self._kz
        te = self._te
        if te:
            te1 = self._te1
            te2 = self._te2
            te3 = self._te3
        h = self.dt

        # ---- stage 1 at (q, w), rotor speeds at the start
        R33 = qw * qw - qx * qx - qy * qy + qz * qz
        X = Xa
        Y = Ya
        Z = Za
        if te:
            R31 = 2.0 * (qx * qz - qw * qy)
            R32 = 2.0 * (qy * qz + qw * qx)
            cc = R32 * R32 + R33 * R33
            if cc < _COS_MIN2:
                cc = _COS_MIN2
            c = math.sqrt(cc)
            r = (te3 - R31 * te1) / c
            X += te1
            Y += (R33 * te2 + R32 * r) / c
            Z += (R33 * r - R32 * te2) / c
        F2 = Fa + Fa
        k1qw = -0.5 * (qx * wx + qy * wy + qz * wz)
        k1qx = 0.5 * (qw * wx + qy * wz - qz * wy)
        k1qy = 0.5 * (qw * wy - qx * wz + qz * wx)
        k1qz = 0.5 * (qw * wz + qx * wy - qy * wx)
        k1wx = X * jx + kx * wy * wz
        k1wy = Y * jy + ky * wz * wx
        k1wz = Z * jz + kz * wx * wy
        k1vx = AX - F2 * (qx * qz + qw * qy)
        k1vy = AY - F2 * (qy * qz - qw * qx)
        k1vz = G - Fa * R33

        if not self._rk4:
            # forward Euler
            qw += h * k1qw
            qx += h * k1qx
            qy += h * k1qy
            qz += h * k1qz
            px += h * vx
            py += h * vy
            pz += h * vz
            vx += h * k1vx
            vy += h * k1vy
            vz += h * k1vz
            wx += h * k1wx
            wy += h * k1wy
            wz += h * k1wz
        else:
            h2 = 0.5 * h
            # ---- stage 2 at (q + h/2 k1, w + h/2 k1), rotor speeds at mid step
            sw = qw + h2 * k1qw
            sx = qx + h2 * k1qx
            sy = qy + h2 * k1qy
            sz = qz + h2 * k1qz
            ox = wx + h2 * k1wx
            oy = wy + h2 * k1wy
            oz = wz + h2 * k1wz
            R33 = sw * sw - sx * sx - sy * sy + sz * sz
            X = Xb
            Y = Yb
            Z = Zb
            if te:
                R31 = 2.0 * (sx * sz - sw * sy)
                R32 = 2.0 * (sy * sz + sw * sx)
                cc = R32 * R32 + R33 * R33
                if cc < _COS_MIN2:
                    cc = _COS_MIN2
                c = math.sqrt(cc)
                r = (te3 - R31 * te1) / c
                X += te1
                Y += (R33 * te2 + R32 * r) / c
                Z += (R33 * r - R32 * te2) / c
            F2 = Fb + Fb
            k2qw = -0.5 * (sx * ox + sy * oy + sz * oz)
            k2qx = 0.5 * (sw * ox + sy * oz - sz * oy)
            k2qy = 0.5 * (sw * oy - sx * oz + sz * ox)
            k2qz = 0.5 * (sw * oz + sx * oy - sy * ox)
            k2wx = X * jx + kx * oy * oz
            k2wy = Y * jy + ky * oz * ox
            k2wz = Z * jz + kz * ox * oy
            k2vx = AX - F2 * (sx * sz + sw * sy)
            k2vy = AY - F2 * (sy * sz - sw * sx)
            k2vz = G - Fb * R33

            # ---- stage 3 at (q + h/2 k2, w + h/2 k2), rotor speeds at mid step
            sw = qw + h2 * k2qw
            sx = qx + h2 * k2qx
            sy = qy + h2 * k2qy
            sz = qz + h2 * k2qz
            ox = wx + h2 * k2wx
            oy = wy + h2 * k2wy
            oz = wz + h2 * k2wz
            R33 = sw * sw - sx * sx - sy * sy + sz * sz
            X = Xb
            Y = Yb
            Z = Zb
            if te:
                R31 = 2.0 * (sx * sz - sw * sy)
                R32 = 2.0 * (sy * sz + sw * sx)
                cc = R32 * R32 + R33 * R33
                if cc < _COS_MIN2:
                    cc = _COS_MIN2
                c = math.sqrt(cc)
                r = (te3 - R31 * te1) / c
                X += te1
                Y += (R33 * te2 + R32 * r) / c
                Z += (R33 * r - R32 * te2) / c
            k3qw = -0.5 * (sx * ox + sy * oy + sz * oz)
            k3qx = 0.5 * (sw * ox + sy * oz - sz * oy)
            k3qy = 0.5 * (sw * oy - sx * oz + sz * ox)
            k3qz = 0.5 * (sw * oz + sx * oy - sy * ox)
            k3wx = X * jx + kx * oy * oz
            k3wy = Y * jy + ky * oz * ox
            k3wz = Z * jz + kz * ox * oy
            k3vx = AX - F2 * (sx * sz + sw * sy)
            k3vy = AY - F2 * (sy * sz - sw * sx)
            k3vz = G - Fb * R33

            # ---- stage 4 at (q + h k3, w + h k3), rotor speeds at the end
            sw = qw + h * k3qw
            sx = qx + h * k3qx
            sy = qy + h * k3qy
            sz = qz + h * k3qz
            ox = wx + h * k3wx
            oy = wy + h * k3wy
            oz = wz + h * k3wz
            R33 = sw * sw - sx * sx - sy * sy + sz * sz
            X = Xd
            Y = Yd
            Z = Zd
            if te:
                R31 = 2.0 * (sx * sz - sw * sy)
                R32 = 2.0 * (sy * sz + sw * sx)
                cc = R32 * R32 + R33 * R33
                if cc < _COS_MIN2:
                    cc = _COS_MIN2
                c = math.sqrt(cc)
                r = (te3 - R31 * te1) / c
                X += te1
                Y += (R33 * te2 + R32 * r) / c
                Z += (R33 * r - R32 * te2) / c
            F2 = Fd + Fd
            h6 = h / 6.0
            qw += h6 * (k1qw + 2.0 * (k2qw + k3qw) - 0.5 * (sx * ox + sy * oy + sz * oz))
            qx += h6 * (k1qx + 2.0 * (k2qx + k3qx) + 0.5 * (sw * ox + sy * oz - sz * oy))
            qy += h6 * (k1qy + 2.0 * (k2qy + k3qy) + 0.5 * (sw * oy - sx * oz + sz * ox))
            qz += h6 * (k1qz + 2.0 * (k2qz + k3qz) + 0.5 * (sw * oz + sx * oy - sy * ox))
            wx += h6 * (k1wx + 2.0 * (k2wx + k3wx) + X * jx + kx * oy * oz)
            wy += h6 * (k1wy + 2.0 * (k2wy + k3wy) + Y * jy + ky * oz * ox)
            wz += h6 * (k1wz + 2.0 * (k2wz + k3wz) + Z * jz + kz * ox * oy)
            # p depends on q only through v: RK4 gives p + h v + h^2/6 (a1 + a2 + a3)
            hh6 = h * h6
            px += h * vx + hh6 * (k1vx + k2vx + k3vx)
            py += h * vy + hh6 * (k1vy + k2vy + k3vy)
            pz += h * vz + hh6 * (k1vz + k2vz + k3vz)
            vx += h6 * (k1vx + 2.0 * (k2vx + k3vx) + AX - F2 * (sx * sz + sw * sy))
            vy += h6 * (k1vy + 2.0 * (k2vy + k3vy) + AY - F2 * (sy * sz - sw * sx))
            vz += h6 * (k1vz + 2.0 * (k2vz + k3vz) + G - Fd * R33)

        n = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        qw *= n
        qx *= n
        qy *= n
        qz *= n
        if pz > 0.0 and self.ground:
            # touchdown: perfectly inelastic, no sinking, no sliding
            self._x = (px, py, 0.0, 0.0, 0.0, 0.0, qw, qx, qy, qz, 0.0, 0.0, 0.0)
            self._on_ground = True
        else:
            self._x = (px, py, pz, vx, vy, vz, qw, qx, qy, qz, wx, wy, wz)

    # ------------------------------------------------------------------ truth

    @property
    def t(self) -> float:
        """Plant time [s] (t0 + steps * dt)."""
        return self._t0 + self._k * self.dt

    @property
    def step_count(self) -> int:
        return self._k

    @property
    def held(self) -> bool:
        return self._held

    @property
    def on_ground(self) -> bool:
        return self._on_ground

    @property
    def release_time(self) -> float | None:
        """Plant time [s] of the release (t0 if never held), None while still held."""
        k = self._k_release
        return None if k is None else self._t0 + k * self.dt

    @property
    def wrench(self) -> ExternalWrench:
        return self._wrench

    @property
    def wrench_active(self) -> bool:
        return self._w_on

    @property
    def state(self) -> tuple[float, ...]:
        """(px, py, pz [m], vx, vy, vz [m/s], qw, qx, qy, qz, wx, wy, wz [rad/s]) — no copy."""
        return self._x

    @property
    def position(self) -> Vec3:
        """[m] NED."""
        return self._x[0:3]

    @property
    def velocity(self) -> Vec3:
        """[m/s] NED."""
        return self._x[3:6]

    @property
    def quaternion(self) -> Vec4:
        """(w, x, y, z) body→NED, unit."""
        return self._x[6:10]

    @property
    def body_rates(self) -> Vec3:
        """(p, q, r) [rad/s] body FRD."""
        return self._x[10:13]

    @property
    def euler(self) -> Vec3:
        """(phi, theta, psi) [rad], ZYX; psi wrapped to (-pi, pi]."""
        return euler_from_quat(self._x[6:10])

    @property
    def euler_rates(self) -> Vec3:
        """(phi_dot, theta_dot, psi_dot) [rad/s] = Q(eta)^-1 omega (singular at theta = ±90°)."""
        phi, theta, _ = self.euler
        p, q, r = self._x[10:13]
        sp, cp = math.sin(phi), math.cos(phi)
        ct = math.cos(theta)
        if abs(ct) < 1e-6:
            ct = math.copysign(1e-6, ct)
        tt = math.sin(theta) / ct
        return (p + (q * sp + r * cp) * tt, q * cp - r * sp, (q * sp + r * cp) / ct)

    @property
    def rotor_speeds(self) -> Vec4:
        """Actual rotor speeds [rad/s] at the current time — no copy."""
        return self._r

    @property
    def rotor_command(self) -> Vec4:
        """The last command after clamping [rad/s]."""
        return self._c

    def _effective_speeds(self) -> Vec4:
        """Rotor speeds scaled so that their squares carry each rotor's effectiveness."""
        if self._eff is None:
            return self._r
        r1, r2, r3, r4 = self._r
        s1, s2, s3, s4 = self._eff_sqrt
        return (r1 * s1, r2 * s2, r3 * s3, r4 * s4)

    @property
    def effective_rotor_speeds(self) -> Vec4:
        """Rotor speeds [rad/s] scaled so that c_t * omega^2 is each rotor's delivered thrust (its
        effectiveness under a rotor fault; the speeds themselves otherwise)."""
        return self._effective_speeds()

    @property
    def mass(self) -> float:
        """The mass [kg] now (a payload fault's included)."""
        return self._m

    @property
    def thrust(self) -> float:
        """Total rotor thrust [N] (along -z_b) at the current rotor speeds (with rotor faults)."""
        return self.rotors.wrench(self._effective_speeds())[0]

    @property
    def rotor_torque(self) -> Vec3:
        """Rotor torque (tau_x, tau_y, tau_z) [N m] body FRD at the current rotor speeds (with rotor
        faults)."""
        return self.rotors.wrench(self._effective_speeds())[1:4]

    @property
    def shaft_power(self) -> float:
        """Mechanical power [W] the rotors take now: sum of drag torque x speed, e_i c_q |w_i|^3 (with
        the effectiveness e_i of rotor faults); what drains the battery."""
        cq, eff = self.vehicle.c_q, self._eff
        if eff is None:
            return cq * sum(abs(w) ** 3 for w in self._r)
        return cq * sum(e * abs(w) ** 3 for w, e in zip(self._r, eff))

    @property
    def rotor_faults_active(self) -> bool:
        return self._eff is not None or self._rf is not None

    @property
    def rotor_deficit(self) -> tuple[float, Vec3]:
        """(thrust [N], torque [N m] body) the rotors' faults withhold now: nominal minus delivered, at
        the current speeds; what the wrench estimator sees of a weakened rotor."""
        nominal = self.rotors.wrench(self._r)
        actual = self.rotors.wrench(self._effective_speeds())
        return nominal[0] - actual[0], (nominal[1] - actual[1], nominal[2] - actual[2], nominal[3] - actual[3])

    def _third_rows(self) -> tuple[Vec3, Vec3]:
        """(R e3, R^T e3) of the current attitude."""
        _, _, _, _, _, _, w, x, y, z, _, _, _ = self._x
        r33 = 1.0 - 2.0 * (x * x + y * y)
        return ((2.0 * (x * z + w * y), 2.0 * (y * z - w * x), r33),
                (2.0 * (x * z - w * y), 2.0 * (y * z + w * x), r33))

    @property
    def external_force_world(self) -> Vec3:
        """The wrench's world force [N] acting now ((0, 0, 0) before it starts), fault forces included."""
        m = self._m
        if not self._xf_on:
            return (self._fex * m, self._fey * m, self._fez * m)
        return ((self._fex + self._xfx) * m, (self._fey + self._xfy) * m, (self._fez + self._xfz) * m)

    @property
    def external_torque_body(self) -> Vec3:
        """The wrench's body torque plus Q(eta)^-T tau_e [N m] acting now, fault torques included."""
        X, Y, Z = self._tbx + self._xtx, self._tby + self._xty, self._tbz + self._xtz
        if self._te:
            (_, _, _), (r31, r32, r33) = self._third_rows()
            cc = max(r32 * r32 + r33 * r33, _COS_MIN2)
            c = math.sqrt(cc)
            r = (self._te3 - r31 * self._te1) / c
            X += self._te1
            Y += (r33 * self._te2 + r32 * r) / c
            Z += (r33 * r - r32 * self._te2) / c
        return (X, Y, Z)

    @property
    def force_world(self) -> Vec3:
        """Total applied force [N] NED now: weight + rotor thrust + wrench force (ground reaction
        and holding force excluded)."""
        T = self.thrust
        (ex, ey, ez), _ = self._third_rows()
        fx, fy, fz = self.external_force_world
        m = self._m
        return (fx - T * ex, fy - T * ey, m * self._g + fz - T * ez)

    @property
    def torque_body(self) -> Vec3:
        """Total applied torque [N m] body FRD now: rotors + wrench (gyroscopic term excluded)."""
        rx, ry, rz = self.rotor_torque
        ex, ey, ez = self.external_torque_body
        return (rx + ex, ry + ey, rz + ez)

    @property
    def acceleration(self) -> Vec3:
        """Linear acceleration [m/s^2] NED now (zero while held or resting on the ground)."""
        if self._held or self._on_ground:
            return (0.0, 0.0, 0.0)
        fx, fy, fz = self.force_world
        minv = self._minv
        return (fx * minv, fy * minv, fz * minv)

    def sensed_specific_force(self, c_t: float, g: float) -> Vec3:
        """sensors.specific_force_body of the plant as it is now with its faults (the delivered thrust, the
        mass with a payload, the fault forces), fed from its own fields rather than its public properties:
        the HIL link's accelerometer on every step a fault acts."""
        return specific_force_body(self._x, self._effective_speeds(), self._held or self._on_ground,
                                   self.external_force_world, c_t, self._m, g)

    @property
    def specific_force_body(self) -> Vec3:
        """What an ideal accelerometer at the centre of mass reads [m/s^2], body FRD:
        R^T (a - g e3). Hover: (0, 0, -g); free fall: (0, 0, 0); resting or held: -g R^T e3."""
        ax, ay, az = self.acceleration
        az -= self._g
        x = self._x
        return to_body(x[6], x[7], x[8], x[9], ax, ay, az)

    def __repr__(self) -> str:
        return (f"Plant(t={self.t:.6f}, p={self.position}, held={self._held}, "
                f"on_ground={self._on_ground}, integrator={self.integrator!r})")
