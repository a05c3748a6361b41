"""Rotor model of the "+" quad-rotor: speed limits, first-order motor lag, thrust and body torque.

Layout (docs/paper_notes.md §1): rotor 1 on +x_b, 2 on +y_b, 3 on -x_b, 4 on -y_b, each at distance
``arm`` from the centre of mass; rotors 1 and 3 spin clockwise (seen from above). With s_i = w_i^2:

    T   = c_t (s1 + s2 + s3 + s4)        total thrust [N], along -z_b
    tau_x = arm c_t (s4 - s2)            roll torque  [N m]  (rotor 4, left, pushes up: roll right)
    tau_y = arm c_t (s1 - s3)            pitch torque [N m]  (rotor 1, front, pushes up: nose up)
    tau_z = c_q (-s1 + s2 - s3 + s4)     yaw torque   [N m]

Rotor speeds are magnitudes [rad/s]. A command is clamped to [omega_min, omega_max]; with motor lag
(motor_tau > 0) the actual speed follows  dw/dt = (w_cmd - w) / motor_tau  with the clamped command
held constant over the step (zero-order hold). The lag is *not* part of the RK4 state: it is solved
exactly, w(t_k + s) = w_cmd + (w_k - w_cmd) exp(-s / motor_tau), and the plant evaluates that exact
solution at the RK4 stage times (s = 0, dt/2, dt). Since the lag is linear and decoupled from the
rigid body, this is the exact rotor trajectory, not an approximation. With motor_tau = 0 the clamped
command is the speed at once.

Wire command (HIL_ACTUATOR_CONTROLS, normalised u in [0, 1]) ↔ rotor speed: linear in *speed*,

    w = u * omega_max            u = w / omega_max

(so thrust goes as u^2). u outside [0, 1] is clamped; NaN is refused (ValueError).
"""
from __future__ import annotations

import math
from typing import Sequence

__all__ = [
    "RotorModel",
    "rotor_wrench",
    "omega_from_command",
    "command_from_omega",
]

Vec4 = tuple[float, float, float, float]


def rotor_wrench(w1: float, w2: float, w3: float, w4: float, c_t: float, c_q: float,
                 arm: float) -> tuple[float, float, float, float]:
    """(T [N], tau_x, tau_y, tau_z [N m]) in body FRD from the four rotor speeds [rad/s]."""
    s1 = w1 * w1
    s2 = w2 * w2
    s3 = w3 * w3
    s4 = w4 * w4
    lct = arm * c_t
    return (c_t * (s1 + s2 + s3 + s4), lct * (s4 - s2), lct * (s1 - s3), c_q * (s2 + s4 - s1 - s3))


def omega_from_command(u: float, omega_max: float) -> float:
    """Rotor speed [rad/s] for the normalised wire command u (clamped to [0, 1]): w = u * omega_max."""
    if u != u:
        raise ValueError("rotor command is NaN")
    if u < 0.0:
        u = 0.0
    elif u > 1.0:
        u = 1.0
    return u * omega_max


def command_from_omega(omega: float, omega_max: float) -> float:
    """Normalised wire command in [0, 1] for rotor speed omega [rad/s]: u = omega / omega_max."""
    if omega != omega:
        raise ValueError("rotor speed is NaN")
    u = omega / omega_max
    if u < 0.0:
        return 0.0
    if u > 1.0:
        return 1.0
    return u


class RotorModel:
    """Limits, lag and wrench of four rotors (immutable parameters; the speeds live in the caller).

    omega_min, omega_max [rad/s]; motor_tau [s] (0 = no lag); dt [s] the step the decay factors are
    precomputed for (``decay`` = exp(-dt/tau), ``decay_half`` = exp(-dt/(2 tau)); both 0 without lag).
    """

    __slots__ = ("omega_min", "omega_max", "motor_tau", "dt", "decay", "decay_half", "c_t", "c_q", "arm")

    def __init__(self, c_t: float, c_q: float, arm: float, omega_min: float = 0.0,
                 omega_max: float = 1000.0, motor_tau: float = 0.0, dt: float = 0.001):
        if not (math.isfinite(omega_min) and math.isfinite(omega_max) and 0.0 <= omega_min < omega_max):
            raise ValueError(f"rotor limits must satisfy 0 <= omega_min < omega_max, got "
                             f"{omega_min!r}, {omega_max!r}")
        if not (math.isfinite(motor_tau) and motor_tau >= 0.0):
            raise ValueError(f"motor_tau must be >= 0, got {motor_tau!r}")
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be > 0, got {dt!r}")
        self.c_t = float(c_t)
        self.c_q = float(c_q)
        self.arm = float(arm)
        self.omega_min = float(omega_min)
        self.omega_max = float(omega_max)
        self.motor_tau = float(motor_tau)
        self.dt = float(dt)
        if motor_tau > 0.0:
            self.decay = math.exp(-dt / motor_tau)
            self.decay_half = math.exp(-0.5 * dt / motor_tau)
        else:
            self.decay = 0.0
            self.decay_half = 0.0

    @classmethod
    def from_vehicle(cls, vehicle, dt: float = 0.001) -> "RotorModel":
        """Build from a VehicleParams."""
        return cls(vehicle.c_t, vehicle.c_q, vehicle.arm, vehicle.omega_min, vehicle.omega_max,
                   vehicle.motor_tau, dt)

    @property
    def has_lag(self) -> bool:
        return self.motor_tau > 0.0

    def clamp(self, omega_cmd: Sequence[float]) -> Vec4:
        """Commanded speeds clamped to [omega_min, omega_max]; NaN raises ValueError."""
        lo = self.omega_min
        hi = self.omega_max
        out = []
        for c in omega_cmd:
            if c != c:
                raise ValueError("rotor command is NaN")
            out.append(lo if c < lo else hi if c > hi else float(c))
        if len(out) != 4:
            raise ValueError(f"expected 4 rotor commands, got {len(out)}")
        return (out[0], out[1], out[2], out[3])

    def advance(self, omega: Sequence[float], omega_cmd: Sequence[float], dt: float | None = None) -> Vec4:
        """Actual speeds after ``dt`` (default: the model's dt) from speeds ``omega`` under the held
        command ``omega_cmd`` (clamped first). Exact solution of the first-order lag."""
        c = self.clamp(omega_cmd)
        if self.motor_tau <= 0.0:
            return c
        a = self.decay if dt is None else math.exp(-dt / self.motor_tau)
        return tuple(ci + (wi - ci) * a for wi, ci in zip(omega, c))  # type: ignore[return-value]

    def wrench(self, omega: Sequence[float]) -> tuple[float, float, float, float]:
        """(T [N], tau_x, tau_y, tau_z [N m]) for rotor speeds omega [rad/s]."""
        w1, w2, w3, w4 = omega
        return rotor_wrench(w1, w2, w3, w4, self.c_t, self.c_q, self.arm)

    def omega_from_command(self, u: float) -> float:
        """w = u * omega_max (u clamped to [0, 1])."""
        return omega_from_command(u, self.omega_max)

    def command_from_omega(self, omega: float) -> float:
        """u = w / omega_max (clamped to [0, 1])."""
        return command_from_omega(omega, self.omega_max)

    def omegas_from_commands(self, u: Sequence[float]) -> Vec4:
        """Four wire commands → four rotor speeds [rad/s]."""
        m = self.omega_max
        return tuple(omega_from_command(x, m) for x in u)  # type: ignore[return-value]
