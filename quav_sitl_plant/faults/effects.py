"""What the active rotor and wrench faults do to the plant's physics (pure; the plant calls these).

RotorFaults, per rotor: ``effectiveness`` multiplies its thrust and drag torque (1 - loss; losses of
several faults multiply); ``command(i, omega_cmd, omega_max)`` is the speed the motor is driven to (0 when
off; the stuck speed: the one it had at the onset, or speed_frac x omega_max; at most frac x omega_max);
``lag`` a motor time constant that replaces the vehicle file's (None: unchanged).

BatteryFaults: what the battery faults do to the pack (battery.Pack.set_faults): capacities multiply,
failed cells add up, drain factors multiply.

WrenchFaults: the sum of the step, ramp and sine wrenches at a time, world force [N] and body torque
[N m], and the payload (mass and where it sits); wind is its own object (wind.py) because its drag
depends on the vehicle's motion.
"""
from __future__ import annotations

import math

from .catalogue import Fault


class RotorFaults:
    __slots__ = ("effectiveness", "off", "stuck", "stuck_frac", "max_frac", "lag", "any_speed")

    def __init__(self):
        self.effectiveness = [1.0, 1.0, 1.0, 1.0]
        self.off = [False] * 4
        self.stuck: list[float | None] = [None] * 4          # [rad/s] the speed at the onset
        self.stuck_frac: list[float | None] = [None] * 4     # of omega_max, when the fault gave one
        self.max_frac = [1.0] * 4
        self.lag: list[float | None] = [None] * 4
        self.any_speed = False

    @classmethod
    def from_faults(cls, faults: list[tuple[Fault, float | None]]) -> "RotorFaults":
        """faults: (fault, stuck speed [rad/s] resolved at its onset, for rotor_stuck)."""
        r = cls()
        for f, stuck_speed in faults:
            i = f.rotor
            if f.kind == "rotor_loss":
                r.effectiveness[i] *= 1.0 - f.params["loss"]
            elif f.kind == "rotor_off":
                r.off[i] = True
            elif f.kind == "rotor_stuck":
                if stuck_speed is not None:
                    r.stuck[i] = stuck_speed
                else:
                    r.stuck_frac[i] = f.params["speed_frac"]
            elif f.kind == "rotor_max_speed":
                r.max_frac[i] = min(r.max_frac[i], f.params["frac"])
            elif f.kind == "motor_lag":
                r.lag[i] = f.params["tau_s"]
        r.any_speed = (any(r.off) or any(s is not None for s in r.stuck + r.stuck_frac)
                       or any(m < 1.0 for m in r.max_frac))
        return r

    @property
    def nominal(self) -> bool:
        return (not self.any_speed and self.effectiveness == [1.0, 1.0, 1.0, 1.0]
                and all(x is None for x in self.lag))

    def command(self, i: int, omega_cmd: float, omega_max: float) -> float:
        if self.off[i]:
            return 0.0
        s = self.stuck[i]
        if s is not None:
            return s
        s = self.stuck_frac[i]
        if s is not None:
            return s * omega_max
        cap = self.max_frac[i] * omega_max
        return omega_cmd if omega_cmd < cap else cap


class WrenchFaults:
    """Step, ramp and sine wrenches and payloads (module doc); onset times are plant times."""

    __slots__ = ("terms", "mass_kg", "com_moment", "constant")

    def __init__(self, faults: list[tuple[Fault, float]]):
        self.terms = []
        self.mass_kg = 0.0
        mx = my = mz = 0.0
        for f, t0 in faults:
            p = f.params
            if f.kind == "wrench_sine":         # sin(w (t - t0) + phase): w and the phase in radians once
                k = (2.0 * math.pi * p["freq_hz"], math.radians(p["phase_deg"]))
                self.terms.append((f.kind, t0, p["force_world"], p["torque_body"], k))
            elif f.kind == "wrench_ramp":
                self.terms.append((f.kind, t0, p["force_world"], p["torque_body"], p["ramp_s"]))
            elif f.kind == "wrench_step":
                self.terms.append((f.kind, t0, p["force_world"], p["torque_body"], None))
            elif f.kind == "payload":
                m = p["mass_kg"]
                self.mass_kg += m
                c = p["com_body"]
                mx, my, mz = mx + m * c[0], my + m * c[1], mz + m * c[2]
        self.com_moment = (mx, my, mz)          # sum of m_i r_i [kg m]: its weight's lever in the body
        self.constant = all(k == "wrench_step" for k, *_ in self.terms)

    def at(self, t: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """(force_world [N], torque_body [N m]) of the step, ramp and sine terms at plant time t."""
        fx = fy = fz = tx = ty = tz = 0.0
        for kind, t0, f, tau, p in self.terms:
            if kind == "wrench_step":
                k = 1.0
            elif kind == "wrench_ramp":
                k = min((t - t0) / p, 1.0)
            else:
                k = math.sin(p[0] * (t - t0) + p[1])
            fx, fy, fz = fx + k * f[0], fy + k * f[1], fz + k * f[2]
            tx, ty, tz = tx + k * tau[0], ty + k * tau[1], tz + k * tau[2]
        return (fx, fy, fz), (tx, ty, tz)

    def payload_torque_body(self, gravity_body: tuple[float, float, float]) -> tuple[float, float, float]:
        """Torque [N m] of the payload's weight about the centre of mass: (sum m_i r_i) x g_body."""
        mx, my, mz = self.com_moment
        gx, gy, gz = gravity_body
        return (my * gz - mz * gy, mz * gx - mx * gz, mx * gy - my * gx)


class BatteryFaults:
    __slots__ = ("capacity_factor", "failed_cells", "drain_factor")

    def __init__(self, faults: list[Fault] = ()):
        self.capacity_factor, self.failed_cells, self.drain_factor = 1.0, 0, 1.0
        for f in faults:
            p = f.params
            if f.kind == "battery_capacity_loss":
                self.capacity_factor *= 1.0 - p["loss"]
            elif f.kind == "battery_cell_fail":
                self.failed_cells += p["cells"]
            elif f.kind == "battery_drain":
                self.drain_factor *= p["factor"]

    def apply(self, pack) -> None:
        pack.set_faults(self.capacity_factor, self.failed_cells, self.drain_factor)
