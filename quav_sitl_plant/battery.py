"""The vehicle's battery pack, in the plant where its faults act physically: pure numbers, no I/O.

The pack (``[battery]`` of the vehicle file; 4S LiPo, 5 Ah by default) is drained by the rotors' true
shaft power, sum(Q_i w_i) = sum(e_i c_q w_i^3) with e_i a rotor's effectiveness under faults, divided by
a motor and ESC efficiency, plus the avionics. Each live cell's open-circuit voltage falls linearly from
full to empty with the charge used; the pack's internal resistance drops the terminal voltage further
under the current (P = V I with V = OCV - R I, the smaller root). SITL flights are short: the default
pack lasts about 1.5 h in the paper's hover (51 W, 3.2 A).

What the pack reports (BATTERY_STATUS over the HIL link, hil.py) is what a battery monitor measures: the
terminal voltage, the load current, the charge and energy drawn, and ``remaining``: the lower of two
state-of-charge estimates, by charge counted against the capacity and by the load-compensated voltage
per nominal cell (PX4's battery estimator fuses the same two), so a failed cell reads as an empty pack.

Faults (faults/catalogue.py, group "battery"): ``capacity_factor`` (1 - loss: the usable capacity
shrinks, the charge used is kept), ``failed_cells`` (cells at 0 V, the pack's resistance scales with
the live ones), ``drain_factor`` (the charge leaves that many times faster than the load draws it, as
through an internal leak; the current sensor still sees the load). By default the rotors' available speed does not
fall with the voltage (the motors are ideal speed sources, as the paper's); with ``limits_speed`` the top
speed is omega_max x V / (cells x v_full) at each report (a motor's no-load speed is KV x V), so a sagging
or failed pack takes authority away.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class BatteryParams:
    cells: int = 4
    capacity_mah: float = 5000.0
    v_full: float = 4.2            # V per cell
    v_empty: float = 3.5           # V per cell
    resistance_ohm: float = 0.02   # pack internal resistance
    efficiency: float = 0.7        # shaft power / electrical power
    idle_w: float = 2.0            # avionics
    report_hz: float = 10.0        # BATTERY_STATUS rate over the HIL link (and the drain's update rate)
    limits_speed: bool = False     # the rotors' top speed follows the terminal voltage (off: ideal motors)

    def as_dict(self) -> dict:
        return {"cells": self.cells, "capacity_mah": self.capacity_mah, "v_full": self.v_full,
                "v_empty": self.v_empty, "resistance_ohm": self.resistance_ohm,
                "efficiency": self.efficiency, "idle_w": self.idle_w, "report_hz": self.report_hz,
                "limits_speed": self.limits_speed}


class Pack:
    """One pack: `update(dt, shaft_w)` drains it; the attributes are its readings (module doc)."""

    __slots__ = ("p", "used_mah", "energy_j", "current_a", "voltage_v", "capacity_factor", "failed_cells",
                 "drain_factor")

    def __init__(self, params: BatteryParams | None = None):
        self.p = params or BatteryParams()
        self.used_mah = 0.0
        self.energy_j = 0.0
        self.current_a = 0.0
        self.capacity_factor = 1.0
        self.failed_cells = 0
        self.drain_factor = 1.0
        self.voltage_v = self.ocv

    def set_faults(self, capacity_factor: float = 1.0, failed_cells: int = 0, drain_factor: float = 1.0) -> None:
        """The battery faults acting from now on (the defaults: a healthy pack)."""
        self.capacity_factor, self.failed_cells, self.drain_factor = capacity_factor, failed_cells, drain_factor
        self.voltage_v = self.ocv - self._resistance * self.current_a

    @property
    def live_cells(self) -> int:
        return max(0, self.p.cells - self.failed_cells)

    @property
    def charge(self) -> float:
        """State of charge by the charge counted, 0..1, against the usable capacity."""
        cap = self.p.capacity_mah * self.capacity_factor
        return max(0.0, 1.0 - self.used_mah / cap) if cap > 0.0 else 0.0

    @property
    def ocv(self) -> float:
        """Open-circuit voltage [V] of the live cells."""
        p = self.p
        return self.live_cells * (p.v_empty + (p.v_full - p.v_empty) * self.charge)

    @property
    def _resistance(self) -> float:
        p = self.p
        return p.resistance_ohm * self.live_cells / p.cells

    @property
    def remaining(self) -> float:
        """What the monitor reports, 0..1: min(charge, load-compensated voltage per nominal cell)."""
        p = self.p
        v_cell = (self.voltage_v + self._resistance * self.current_a) / p.cells
        by_voltage = min(1.0, max(0.0, (v_cell - p.v_empty) / (p.v_full - p.v_empty)))
        return min(self.charge, by_voltage)

    @property
    def cell_voltages(self) -> tuple[float, ...]:
        """Per cell [V]: the live ones share the terminal voltage, failed ones read 0."""
        live = self.live_cells
        v = self.voltage_v / live if live else 0.0
        return (v,) * live + (0.0,) * (self.p.cells - live)

    @property
    def speed_fraction(self) -> float:
        """Terminal voltage over the full pack's: the fraction of omega_max the motors can reach."""
        p = self.p
        return min(1.0, max(0.0, self.voltage_v / (p.cells * p.v_full)))

    def update(self, dt: float, shaft_w: float) -> None:
        """Drain over dt [s] at the rotors' shaft power shaft_w [W]."""
        if dt <= 0.0:
            return
        p = self.p
        power = max(0.0, shaft_w) / p.efficiency + p.idle_w
        ocv, r = self.ocv, self._resistance
        if ocv <= 0.0:                        # nothing left to give
            self.current_a = self.voltage_v = 0.0
            return
        disc = ocv * ocv - 4.0 * r * power
        current = (ocv - disc ** 0.5) / (2.0 * r) if disc > 0.0 else ocv / (2.0 * r)
        self.current_a = current
        self.voltage_v = ocv - r * current
        self.used_mah += current * self.drain_factor * dt / 3.6
        self.energy_j += self.voltage_v * current * dt
