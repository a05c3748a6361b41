"""The battery failsafe (PX4's BAT_LOW_THR, BAT_CRIT_THR, BAT_EMERGEN_THR, COM_LOW_BAT_ACT): a pure state
machine on the remaining charge the plant's pack reports (BATTERY_STATUS.battery_remaining over the HIL
link); no I/O, no clock.

Levels (PX4's battery warning): remaining below low_thr is LOW, below crit_thr CRITICAL, below
emergen_thr EMERGENCY. A level only rises (as PX4's warning does): a pack that reads higher again, a
fault cleared, does not take a failsafe back. Each new level is said once (STATUSTEXT: LOW a warning,
CRITICAL and EMERGENCY critical) and answered by `action` (COM_LOW_BAT_ACT):

    0  warning only, at every level (the default here)
    2  land at CRITICAL (and at EMERGENCY)
    3  return (RTL) at CRITICAL, land at EMERGENCY
    1  PX4's former "return" value: as 3 (where we differ: PX4 no longer lists it)

The action is taken only in flight (the owner, app.py, checks: armed and not on the ground) and not
again when the vehicle already does it (a landing is not restarted by a later level). Arming is refused from
CRITICAL on unless forced (vehicle.py, PX4's pre-arm check).
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import Mapping, NamedTuple


class BatteryLevel(IntEnum):
    NONE = 0
    LOW = 1
    CRITICAL = 2
    EMERGENCY = 3

    @property
    def charge_state(self) -> int:
        """MAV_BATTERY_CHARGE_STATE: OK 1, LOW 2, CRITICAL 3, EMERGENCY 4."""
        return int(self) + 1


@dataclass(frozen=True)
class BatteryFailsafeConfig:
    low_thr: float = 0.15          # BAT_LOW_THR
    crit_thr: float = 0.07         # BAT_CRIT_THR
    emergen_thr: float = 0.05      # BAT_EMERGEN_THR
    action: int = 0                # COM_LOW_BAT_ACT

    @classmethod
    def of(cls, section: Mapping) -> BatteryFailsafeConfig:
        """From the autopilot's [battery] section."""
        return cls(section["low_thr"], section["crit_thr"], section["emergen_thr"], section["low_bat_act"])


class BatteryDecision(NamedTuple):
    """A level just reached: what to say (and how loud), and the action due ("land", "rtl" or None)."""

    level: BatteryLevel
    text: str
    severity: int          # MAV_SEVERITY: 4 warning, 2 critical
    action: str | None


class BatteryFailsafe:
    def __init__(self, cfg: BatteryFailsafeConfig = BatteryFailsafeConfig()):
        self.cfg = cfg
        self.level = BatteryLevel.NONE
        self.remaining: float | None = None

    def classify(self, remaining: float) -> BatteryLevel:
        c = self.cfg
        if remaining < c.emergen_thr:
            return BatteryLevel.EMERGENCY
        if remaining < c.crit_thr:
            return BatteryLevel.CRITICAL
        if remaining < c.low_thr:
            return BatteryLevel.LOW
        return BatteryLevel.NONE

    def update(self, remaining: float) -> BatteryDecision | None:
        """A new reading (0..1; a non-finite one is ignored): the decision when the level rose, else None."""
        if not 0.0 <= remaining <= 1.0:
            return None
        self.remaining = remaining
        new = self.classify(remaining)
        if new <= self.level:
            return None
        self.level = new
        pct = f"{100.0 * remaining:.0f} %"
        act = self.cfg.action
        if new == BatteryLevel.LOW:
            return BatteryDecision(new, f"battery low: {pct} remaining", 4, None)
        action = None
        if act == 2 or (act in (1, 3) and new == BatteryLevel.EMERGENCY):
            action = "land"
        elif act in (1, 3):
            action = "rtl"
        what = {"land": ", landing", "rtl": ", returning", None: ""}[action]
        name = "critical" if new == BatteryLevel.CRITICAL else "emergency"
        return BatteryDecision(new, f"battery {name}: {pct} remaining{what}", 2, action)
