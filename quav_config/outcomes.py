"""How a run ended: one enum of run outcomes for the plant, the autopilot and the ground tools, and a
pure outcome monitor that finds the first one that trips.

Neither side imports the other: this module depends on nothing of the project but the config schema
(the thresholds are a scenario file's optional ``[outcome]`` table, see OUTCOME_SCHEMA).

Who judges what (the plant's state is the truth):
- ``quav-sitl offline``: one OutcomeMonitor fed every step with the plant's state, the mission's
  reference and the rotor commands judges everything.
- ``quav-sitl run``: the plant process monitors what it can judge alone, every step (attitude, rotor
  over-speed, non-finite state, ground impact) and ends the run at the first trip with that outcome's
  exit code. The position error needs the reference, which only the autopilot has; the orchestrator
  judges it after the flight from the plant's truth log and the autopilot's setpoint log, time-aligned
  (both in simulated time; see ``gcs_tools.sitl``), with the same monitor and thresholds. The earliest
  trip of either is the run's outcome.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

from .schema import Field

__all__ = ["RunOutcome", "Outcome", "OutcomeLimits", "OutcomeMonitor", "OUTCOME_SCHEMA", "earliest"]


class RunOutcome(enum.Enum):
    """A run's outcome: (name, exit code, what it means). Exit 0 only for a completed run (and a run
    stopped by a signal, as before: stopping is what the caller asked for). Codes 1 and 2 stay the
    tools' own (failure to run, bad usage)."""

    COMPLETED = ("completed", 0, "the run ended as planned")
    STOPPED = ("stopped", 0, "stopped by a signal")
    TIMEOUT = ("timeout", 3, "the autopilot went silent or the mission was not done in time")
    LOST = ("lost", 4, "the vehicle left its reference or tipped over")
    OVER_SPEED = ("over-speed", 5, "a rotor stayed pinned at its top speed")
    NON_FINITE = ("non-finite", 6, "a state or command became NaN or infinite")
    GROUND_IMPACT = ("ground-impact", 7, "the vehicle hit the ground outside a landing")
    FAILSAFE = ("failsafe", 8, "the autopilot took a failsafe action and the mission was not finished")

    @property
    def label(self) -> str:
        return self.value[0]

    @property
    def code(self) -> int:
        return self.value[1]

    @property
    def text(self) -> str:
        return self.value[2]

    @property
    def ok(self) -> bool:
        return self.code == 0

    @classmethod
    def from_label(cls, label: str) -> "RunOutcome":
        for o in cls:
            if o.label == label:
                return o
        raise ValueError(f"unknown run outcome {label!r}")


@dataclass(frozen=True)
class Outcome:
    """One run's outcome: kind, simulated time [s] it tripped at (None: not tied to a time), and a
    message saying what happened."""

    kind: RunOutcome
    t: float | None
    message: str

    @property
    def code(self) -> int:
        return self.kind.code

    def as_dict(self) -> dict:
        return {"name": self.kind.label, "exit_code": self.code,
                "t_s": None if self.t is None else round(self.t, 6), "message": self.message}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "Outcome":
        return cls(RunOutcome.from_label(d["name"]), d.get("t_s"), d.get("message", ""))


@dataclass(frozen=True)
class OutcomeLimits:
    """Thresholds of the monitor (a scenario's ``[outcome]`` table overrides any of them)."""

    position_error_m: float = 1.0       # lost: truth position - reference beyond this ...
    attitude_rad: float = 1.2           # ... or |roll| or |pitch| beyond this ...
    lost_s: float = 0.5                 # ... for longer than this
    over_speed_s: float = 1.0           # a rotor at >= pinned_fraction * omega_max for longer than this
    pinned_fraction: float = 0.999
    impact_speed_m_s: float = 1.0       # touchdown faster than this outside a landing


OUTCOME_SCHEMA = {
    "position_error_m": Field("float", default=1.0, lo=1e-6, doc="m; lost: truth position error beyond this"),
    "attitude_rad": Field("float", default=1.2, lo=1e-3, hi=3.2, doc="rad; lost: |roll| or |pitch| beyond this"),
    "lost_s": Field("float", default=0.5, lo=0.0, doc="s a lost condition must last"),
    "over_speed_s": Field("float", default=1.0, lo=0.0, doc="s a rotor may stay pinned at omega_max"),
    "pinned_fraction": Field("float", default=0.999, lo=0.5, hi=1.0, doc="share of omega_max counting as pinned"),
    "impact_speed_m_s": Field("float", default=1.0, lo=0.0, doc="m/s; faster touchdown outside a landing"),
}


def _fmt_t(t: float) -> str:
    return f"{t:.3f}".rstrip("0").rstrip(".") if t == t else "nan"


class OutcomeMonitor:
    """Fed once per step; ``step()`` returns the first outcome that tripped (latched) or None.

    Pure and I/O-free. The per-step cost on a healthy vehicle is a handful of float compares: the
    attitude is only converted to roll and pitch when the tilt (R33 = cos(roll) cos(pitch)) says one
    of them may be past the limit. ``omega_max`` [rad/s] is the rotors' top speed.
    """

    __slots__ = ("limits", "outcome", "_pin", "_cos_att", "_err2", "_pos_since", "_att_since",
                 "_pin_since", "_pinning", "_was_ground", "_vz", "_pos_err", "_lost_s", "_over_s")

    def __init__(self, limits: OutcomeLimits | None = None, omega_max: float = math.inf):
        self.limits = lim = limits or OutcomeLimits()
        self.outcome: Outcome | None = None
        self._pin = lim.pinned_fraction * omega_max
        self._cos_att = math.cos(min(lim.attitude_rad, math.pi))
        self._err2 = lim.position_error_m ** 2
        # "for more than": the durations, plus a margin far below a step, so float noise in the step
        # times (0.804 - 0.704 > 0.1) never decides
        self._lost_s = lim.lost_s + 1e-9
        self._over_s = lim.over_speed_s + 1e-9
        self._pos_since: float | None = None
        self._att_since: float | None = None
        self._pin_since: list[float | None] = [None] * 4
        self._pinning = False
        self._was_ground: bool | None = None
        self._vz = 0.0
        self._pos_err = 0.0

    def trip(self, kind: RunOutcome, t: float | None, message: str) -> Outcome:
        """Record an outcome found elsewhere (a timeout, a signal); the first one recorded stays."""
        if self.outcome is None:
            self.outcome = Outcome(kind, t, message)
        return self.outcome

    def step(self, t: float, p: Sequence[float], q: Sequence[float], vz: float, rotors: Sequence[float],
             on_ground: bool = False, ref: Sequence[float] | None = None, landing: bool = False) -> Outcome | None:
        """One step at time t [s]: truth position p [m NED], attitude q (w, x, y, z), vertical speed vz
        [m/s, down +], rotor speeds [rad/s], ground contact, the reference position (None: not judged
        here) and whether the vehicle is landing (a touchdown is then expected)."""
        if self.outcome is not None:
            return self.outcome
        r0, r1, r2, r3 = rotors
        qw, qx, qy, qz = q
        s = p[0] + p[1] + p[2] + qw + qx + qy + qz + vz + r0 + r1 + r2 + r3
        if s - s != 0.0:
            return self._non_finite(t, p, q, vz, rotors)
        if 1.0 - 2.0 * (qx * qx + qy * qy) < self._cos_att:
            self._attitude(t, qw, qx, qy, qz)
        elif self._att_since is not None:
            self._att_since = None
        if ref is not None:
            self.position(t, p, ref)
        pin = self._pin
        if r0 >= pin or r1 >= pin or r2 >= pin or r3 >= pin or self._pinning:
            self._pinned(t, rotors)
        if on_ground != self._was_ground:
            if on_ground and self._was_ground is not None and not landing \
                    and self._vz > self.limits.impact_speed_m_s:
                self.trip(RunOutcome.GROUND_IMPACT, t, f"ground impact at {self._vz:.2f} m/s > "
                          f"{self.limits.impact_speed_m_s:g} m/s outside a landing at t = {_fmt_t(t)} s")
            self._was_ground = on_ground
        self._vz = vz
        return self.outcome

    def command(self, t: float, cmd: Sequence[float]) -> Outcome | None:
        """A rotor command about to be applied: NaN or infinite is the non-finite outcome."""
        s = 0.0
        for c in cmd:
            s += c
        if s - s != 0.0:
            self.trip(RunOutcome.NON_FINITE, t, f"non-finite rotor command {tuple(cmd)!r} at t = {_fmt_t(t)} s")
        return self.outcome

    def position(self, t: float, p: Sequence[float], ref: Sequence[float]) -> Outcome | None:
        """The position part alone (the orchestrator judges it from the logs with this)."""
        dx, dy, dz = p[0] - ref[0], p[1] - ref[1], p[2] - ref[2]
        e2 = dx * dx + dy * dy + dz * dz
        if e2 > self._err2:
            since = self._pos_since
            if since is None:
                self._pos_since = t
                self._pos_err = e2
            else:
                if e2 > self._pos_err:
                    self._pos_err = e2
                if t - since > self._lost_s:
                    lim = self.limits
                    self.trip(RunOutcome.LOST, t, f"lost: truth position error {math.sqrt(e2):.3g} m > "
                              f"{lim.position_error_m:g} m for {lim.lost_s:g} s at t = {_fmt_t(t)} s "
                              f"(since t = {_fmt_t(since)} s)")
        elif self._pos_since is not None:
            self._pos_since = None
        return self.outcome

    # ---- the slow paths

    def _attitude(self, t: float, qw: float, qx: float, qy: float, qz: float) -> None:
        roll = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
        pitch = math.asin(max(-1.0, min(1.0, 2.0 * (qw * qy - qz * qx))))
        lim = self.limits
        if abs(roll) > lim.attitude_rad or abs(pitch) > lim.attitude_rad:
            since = self._att_since
            if since is None:
                self._att_since = t
            elif t - since > self._lost_s:
                which, angle = ("roll", roll) if abs(roll) > lim.attitude_rad else ("pitch", pitch)
                self.trip(RunOutcome.LOST, t, f"lost: |{which}| {abs(angle):.3g} rad > {lim.attitude_rad:g} rad "
                          f"for {lim.lost_s:g} s at t = {_fmt_t(t)} s (since t = {_fmt_t(since)} s)")
        else:
            self._att_since = None

    def _pinned(self, t: float, rotors: Sequence[float]) -> None:
        since, pin, lim = self._pin_since, self._pin, self.limits
        self._pinning = False
        for i, w in enumerate(rotors):
            if w >= pin:
                self._pinning = True
                if since[i] is None:
                    since[i] = t
                elif t - since[i] > self._over_s:
                    self.trip(RunOutcome.OVER_SPEED, t, f"over-speed: rotor {i + 1} pinned at {w:.1f} rad/s "
                              f"(>= {lim.pinned_fraction:g} omega_max) for {lim.over_speed_s:g} s at "
                              f"t = {_fmt_t(t)} s (since t = {_fmt_t(since[i])} s)")
                    return
            else:
                since[i] = None

    def _non_finite(self, t, p, q, vz, rotors) -> Outcome:
        for name, vals in (("position", p), ("attitude", q), ("vertical speed", (vz,)), ("rotor speeds", rotors)):
            if any(not math.isfinite(v) for v in vals):
                return self.trip(RunOutcome.NON_FINITE, t, f"non-finite {name} {tuple(vals)!r} at t = {_fmt_t(t)} s")
        return self.trip(RunOutcome.NON_FINITE, t, f"non-finite state at t = {_fmt_t(t)} s")


def earliest(*outcomes: Outcome | None) -> Outcome | None:
    """The outcome that tripped first among those given (one without a time counts as last)."""
    found = [o for o in outcomes if o is not None]
    if not found:
        return None
    return min(found, key=lambda o: math.inf if o.t is None else o.t)

