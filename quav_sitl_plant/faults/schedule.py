"""The faults of one run: the scenario's timeline and the ones injected live, and which act at each step.

The plant calls `advance(t, release_t, rotor_speeds)` once per step, before it integrates: faults whose
onset has come are switched on, those whose duration has run out are switched off, and the effects the
plant reads (`rotor`, `wrench`, `wind`, `battery`, `sensors`, `links`) are rebuilt only when something changed.
Every transition is an event (`drain_events`) stamped with the plant time of the step it takes effect
on, for /plant/faults.

Timeline faults count their onset from the release (or plant time, from_release = false); a live
request's onset counts from its arrival (0: the next step). Each fault draws its randomness (noise, drops,
gusts) from a generator seeded by the run's seed and the fault's id, so a run is reproduced from both.
"""
from __future__ import annotations

import dataclasses
import random
from typing import Sequence

from .catalogue import Fault, FaultError
from .channels import LinkChannel, SensorChannel
from .effects import BatteryFaults, RotorFaults, WrenchFaults
from .wind import Wind

_INF = float("inf")
MAX_FAULTS = 64           # pending + active: a bound on what a request can make the plant carry


@dataclasses.dataclass
class _Active:
    fault: Fault
    t_on: float                    # plant time it took effect
    t_off: float | None            # plant time it ends
    stuck_speed: float | None = None


class FaultSchedule:
    def __init__(self, faults: Sequence[Fault] = (), *, seed: int = 0, dt: float = 0.001):
        self.seed, self.dt = seed, dt
        self._n = 0
        self.pending: list[tuple[Fault, bool]] = []    # (fault, live): waiting for their onset
        self.active: dict[str, _Active] = {}
        self._live_t0: dict[str, float] = {}           # live request arrival times
        self._events: list[dict] = []
        self.rotor = RotorFaults()
        self.wrench = WrenchFaults([])
        self.wind: Wind | None = None
        self.battery = BatteryFaults()
        self.sensors: dict[str, SensorChannel] = {}
        self.links: dict[str, LinkChannel] = {}
        self.released_frames: dict[str, list] = {}   # frames a cleared link fault still held, by direction
        self.version = 0                # bumped on every change of the active set, however it came
        self.revision = 0               # bumped on every request and every change: terms set before are stale
        self._next_off = _INF           # the earliest end of an active fault (the step looks only at it)
        self._ready_wind: dict[str, Wind] = {}   # wind faults' models, built when scheduled
        for f in faults:
            self._add(f, live=False)

    # ------------------------------------------------------------------ requests

    def _add(self, fault: Fault, live: bool, t_now: float | None = None) -> Fault:
        if len(self.pending) + len(self.active) >= MAX_FAULTS:
            raise FaultError("fault", "", f"too many faults (at most {MAX_FAULTS} pending or active)")
        if not fault.id:
            self._n += 1
            fault = dataclasses.replace(fault, id=f"{fault.kind}.{fault.target}.{self._n}")
        if fault.id in self.active or any(p.id == fault.id for p, _ in self.pending):
            raise FaultError("fault", "id", f"a fault named {fault.id!r} is already pending or active")
        if fault.kind == "wind":
            # built now, not at the onset: its filters' discretisation (and numpy / scipy's import) takes
            # long enough to stall a step (about a second on a loaded machine); its draws are its own
            self._ready_wind[fault.id] = self._make_wind(fault)
        self.pending.append((fault, live))
        self.revision += 1
        if live:
            self._live_t0[fault.id] = t_now
        return fault

    def _make_wind(self, fault: Fault) -> Wind:
        p = fault.params
        return Wind(p["mean_ned"], p["gust_sigma"], p["altitude_m"], self.dt,
                    seed=hash_seed(self.seed, fault.id), fault_id=fault.id)

    def inject(self, fault: Fault, t_now: float) -> Fault:
        """A live request, arrived at plant time t_now: acts from the first step at or after
        t_now + onset_s. Returns the fault as scheduled (with its id)."""
        return self._add(fault, live=True, t_now=t_now)

    def clear(self, fault_id: str, t_now: float) -> Fault:
        """End a pending or active fault now (the next step runs without it)."""
        for i, (f, _) in enumerate(self.pending):
            if f.id == fault_id:
                del self.pending[i]
                self.revision += 1
                self._ready_wind.pop(fault_id, None)
                self._event(t_now, "cancelled", f)
                return f
        a = self.active.get(fault_id)
        if a is None:
            raise FaultError("fault", "id", f"no pending or active fault named {fault_id!r}")
        self._deactivate(a, t_now, "cleared")
        self._rebuild()
        return a.fault

    def clear_all(self, t_now: float) -> list[Fault]:
        ids = [f.id for f, _ in self.pending] + list(self.active)
        return [self.clear(i, t_now) for i in ids]

    # ------------------------------------------------------------------ the step

    def _onset(self, f: Fault, live: bool, release_t: float | None) -> float | None:
        if live:
            return self._live_t0[f.id] + f.onset_s
        if not f.from_release:
            return f.onset_s
        return None if release_t is None else release_t + f.onset_s

    def advance(self, t: float, release_t: float | None, rotor_speeds: Sequence[float] = (0.0,) * 4) -> bool:
        """Switch faults on and off for the step that begins at plant time t; True if anything changed.
        A tiny tolerance keeps an onset that lands on a step boundary on that step despite rounding."""
        changed = False
        eps = 1e-9
        if self.active and t >= self._next_off - eps:
            for a in list(self.active.values()):
                if a.t_off is not None and t >= a.t_off - eps:
                    self._deactivate(a, t, "expired")
                    changed = True
        if self.pending:
            keep = []
            for f, live in self.pending:
                t_on = self._onset(f, live, release_t)
                if t_on is None or t < t_on - eps:
                    keep.append((f, live))
                    continue
                self._live_t0.pop(f.id, None)
                end = None if f.duration_s is None else t + f.duration_s
                stuck = None
                if f.kind == "rotor_stuck":
                    stuck = rotor_speeds[f.rotor] if f.params["speed_frac"] is None else None
                self.active[f.id] = _Active(f, t, end, stuck)
                self._event(t, "injected", f)
                changed = True
            self.pending = keep
        if changed:
            self._rebuild()
        return changed

    def _deactivate(self, a: _Active, t: float, why: str) -> None:
        f = a.fault
        del self.active[f.id]
        if f.group == "link":               # what it did, for the log: the frames it acted on
            ch = self.links.get(f.target)
            self._event(t, why, f, frames=0 if ch is None else ch.frames.pop(f.id, 0))
        else:
            self._event(t, why, f)

    def _rng(self, f: Fault) -> random.Random:
        return random.Random(hash_seed(self.seed, f.id))

    def _rebuild(self) -> None:
        """Effects from the active set (on a change only: the step reads them as plain attributes)."""
        self.version += 1
        self.revision += 1
        self._next_off = min((a.t_off for a in self.active.values() if a.t_off is not None), default=_INF)
        rotor, wrench, wind, battery = [], [], None, []
        sensors: dict[str, SensorChannel] = {}
        links: dict[str, LinkChannel] = {}
        for a in self.active.values():
            f = a.fault
            g = f.group
            if g == "rotor":
                rotor.append((f, a.stuck_speed))
            elif f.kind == "wind":
                wind = a
            elif g == "wrench":
                wrench.append((f, a.t_on))
            elif g == "battery":
                battery.append(f)
        self.rotor = RotorFaults.from_faults(rotor)
        self.battery = BatteryFaults(battery)
        self.wrench = WrenchFaults(wrench)
        if wind is None:
            self.wind = None
        elif self.wind is None or self.wind.fault_id != wind.fault.id:
            self.wind = self._ready_wind.pop(wind.fault.id, None) or self._make_wind(wind.fault)
        # channels keep their state (stuck values, queues) across changes of other faults
        for a in self.active.values():
            f = a.fault
            if f.group in ("sensor", "gps"):
                ch = self.sensors.get(f.target) or SensorChannel(f.target)
                sensors[f.target] = ch
            elif f.group == "link":
                ch = self.links.get(f.target) or LinkChannel(f.target)
                links[f.target] = ch
        for unit, ch in sensors.items():
            have = {f.id for f, _, _ in ch.faults}
            want = {a.fault.id for a in self.active.values()
                    if a.fault.target == unit and a.fault.group in ("sensor", "gps")}
            for fid in have - want:
                ch.remove(fid)
            for fid in want - have:
                a = self.active[fid]
                ch.add(a.fault, a.t_on, self._rng(a.fault))
        for direction, ch in list(self.links.items()):
            if direction not in links:
                self.released_frames.setdefault(direction, []).extend(ch.remove_all())
        for direction, ch in links.items():
            have = {f.id for f, _ in ch.faults}
            want = {a.fault.id for a in self.active.values()
                    if a.fault.group == "link" and a.fault.target == direction}
            for fid in have - want:
                self.released_frames.setdefault(direction, []).extend(ch.remove(fid))
            for fid in want - have:
                ch.add(self.active[fid].fault, self._rng(self.active[fid].fault))
        self.sensors, self.links = sensors, links

    # ------------------------------------------------------------------ events

    def _event(self, t: float, what: str, f: Fault, **extra) -> None:
        self._events.append({"t": t, "event": what, **f.as_dict(), **extra})

    def drain_events(self) -> list[dict]:
        out, self._events = self._events, []
        return out

    @property
    def any_active(self) -> bool:
        return bool(self.active)

    def describe(self) -> list[dict]:
        """Pending and active faults, for a 'list' request."""
        return ([{"state": "active", "since": a.t_on, **a.fault.as_dict()} for a in self.active.values()]
                + [{"state": "pending", **f.as_dict()} for f, _ in self.pending])


def hash_seed(seed: int, name: str) -> int:
    """A 64-bit seed from the run's seed and a name (stable across processes and Python runs)."""
    return random.Random(f"{seed}:{name}").getrandbits(64)
