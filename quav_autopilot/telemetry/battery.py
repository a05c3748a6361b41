"""A simulated battery, as PX4's SITL battery simulator runs in the autopilot: pure numbers, no I/O.

The pack (4S LiPo by default) is drained by the rotors' shaft power, sum(c_q w^3) over the four
rotors, divided by a motor and ESC efficiency. Open-circuit voltage falls linearly per cell from full
to empty with the charge used, and the current through the pack's internal resistance drops it further.
SITL flights are short: the default 5 Ah pack lasts about an hour in the paper's hover.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class BatteryConfig:
    cells: int = 4
    capacity_mah: float = 5000.0
    v_full: float = 4.2            # V per cell
    v_empty: float = 3.5           # V per cell
    resistance_ohm: float = 0.02   # pack internal resistance
    efficiency: float = 0.7        # shaft power / electrical power
    idle_w: float = 2.0            # avionics


class Battery:
    __slots__ = ("cfg", "used_mah", "energy_j", "current_a", "voltage_v", "_t")

    def __init__(self, cfg: BatteryConfig | None = None):
        self.cfg = cfg or BatteryConfig()
        self.used_mah = 0.0
        self.energy_j = 0.0
        self.current_a = 0.0
        self.voltage_v = self.cfg.cells * self.cfg.v_full
        self._t: float | None = None

    @property
    def remaining(self) -> float:
        """Charge left, 0..1."""
        return max(0.0, 1.0 - self.used_mah / self.cfg.capacity_mah)

    def update(self, t: float, omega: tuple, c_q: float) -> None:
        """Drain from the last call's time to t [s] at the rotor speeds omega [rad/s] (commands)."""
        cfg = self.cfg
        if self._t is None or t <= self._t:
            self._t = t
            return
        dt, self._t = t - self._t, t
        shaft = sum(c_q * abs(w) ** 3 for w in omega)
        power = shaft / cfg.efficiency + cfg.idle_w
        ocv = cfg.cells * (cfg.v_empty + (cfg.v_full - cfg.v_empty) * self.remaining)
        # P = V I with V = ocv - R I  =>  R I^2 - ocv I + P = 0 (the smaller root)
        disc = ocv * ocv - 4.0 * cfg.resistance_ohm * power
        current = (ocv - disc ** 0.5) / (2.0 * cfg.resistance_ohm) if disc > 0 else ocv / (2.0 * cfg.resistance_ohm)
        self.current_a = current
        self.voltage_v = ocv - cfg.resistance_ohm * current
        self.used_mah += current * dt / 3.6
        self.energy_j += self.voltage_v * current * dt
