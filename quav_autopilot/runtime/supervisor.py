"""Arming, flight modes and the mission executor: what the vehicle is doing and which reference it flies.

A pure state machine (no I/O, no clock of its own): commands come in as method calls with the run's
time and the latest state estimate; `reference(t, state)` gives the guidance reference of this control
step (or None while the motors must be off or idle); `events` collects what the GCS link reports
(STATUSTEXT, MISSION_ITEM_REACHED, MISSION_CURRENT changes) until its owner takes them (`take_events`);
`status()` is the immutable record of what the vehicle is doing, the mission's phase included.

Modes: HOLD (position hold), TAKEOFF, MISSION, LAND, RTL. Landed states follow MAV_LANDED_STATE. Every
manoeuvre is a guidance Mission started from where the vehicle is meant to be (the current reference
point, at rest), so references stay continuous in position.

The ground is the horizontal plane at home's altitude (``home[2]``, NED: the ground below the start;
0 for the plant's ground plane): the world is flat, as the plant's is. A mission whose reference would
go below it (z > home z + GROUND_TOLERANCE_M anywhere along the plan, sampled with path_samples) is
refused at its start, naming the item; take-off, land and RTL end on it at most by construction.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Callable, NamedTuple, Sequence

from ..estimation.state import VehicleState
from ..guidance import LineItem, Mission
from ..guidance.brake import BrakeToRest, PlanSequence, is_moving
from ..guidance.geofence import Geofence
from ..guidance.mission import path_samples
from ..guidance.reference import Reference


#: m: a reference this far below home's altitude still counts as on the ground (the vehicle resting
#: there, a landing's end, float noise of the start point).
GROUND_TOLERANCE_M = 0.01


class Mode(IntEnum):
    HOLD = 1
    TAKEOFF = 2
    MISSION = 3
    LAND = 4
    RTL = 5


class Landed(IntEnum):     # MAV_LANDED_STATE
    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class Result(IntEnum):     # MAV_RESULT subset
    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4


@dataclass
class SupervisorConfig:
    takeoff_alt: float = 2.0        # m above home, for NAV_TAKEOFF without altitude and mission auto-takeoff
    climb_speed: float = 0.5        # m/s, peak of the time law
    descent_speed: float = 0.5      # m/s
    cruise_speed: float = 1.0       # m/s, waypoints and RTL
    rtl_alt: float = 2.0            # m above home
    ground_alt: float = 0.15        # m: closer than this to the ground counts as on it
    land_detect_s: float = 0.5      # s at rest on the ground before the vehicle counts as landed
    land_speed_max: float = 0.1     # m/s: slower than this counts as at rest
    state_timeout_s: float = 0.1    # s without a state estimate before arming is refused
    home: tuple[float, float, float] = (0.0, 0.0, 0.0)   # NED of home (ground below the start)
    fence_action: int = 2           # breach: 0 none, 1 warn, 2 hold, 3 RTL, 4 terminate, 5 land (GF_ACTION)
    fence_max_hor: float = 0.0      # m from home (0 = off)
    fence_max_ver: float = 0.0      # m above home (0 = off)
    fence_check_s: float = 0.05     # s between geofence checks (of state time)


class MissionPhase(IntEnum):   # MISSION_STATE (MISSION_CURRENT.mission_state)
    NOT_STARTED = 2
    ACTIVE = 3
    PAUSED = 4
    COMPLETE = 5


class SupervisorStatus(NamedTuple):
    """What the supervisor is doing, as one immutable record (the GCS side's view of it).
    flown_items: `Supervisor.flying_replaced_plan`; home: NED of home."""

    mode: Mode
    armed: bool
    landed: Landed
    current_seq: int
    mission_phase: MissionPhase
    flown_items: int | None
    fence_active: bool
    fence_action: int
    fence_breach: str | None
    state_timeout_s: float
    home: tuple[float, float, float]
    sensors: tuple[int, int] = (0, 0)    # SYS_STATUS bits the failsafes know (alive, lost): runtime/failsafe.py
    failsafe: str | None = None         # the failsafe whose action is in force (runtime/failsafe.py)


@dataclass
class Event:
    kind: str          # "text", "reached", "current", "mode", "armed", "landed", "fence", "failsafe"
    value: object = None
    severity: int = 6  # MAV_SEVERITY for texts (6 info, 4 warning, 3 error)


MissionBuilder = Callable[[Sequence, tuple, float], Mission]


def _rest_time(distance: float, speed: float) -> float:
    """Duration of a time-law move whose peak speed is `speed` (peak = 2.1875 d / T), at least 1 s."""
    return max(1.0, 2.1875 * distance / max(speed, 1e-6))


class Supervisor:
    def __init__(self, cfg: SupervisorConfig, build_mission: MissionBuilder):
        self.cfg = cfg
        self.build_mission = build_mission
        self.armed = False
        self.mode = Mode.HOLD
        self.landed = Landed.UNDEFINED
        self.plan_items: list = []          # the active uploaded mission (wire items)
        self.current_seq = 0
        self.events: list[Event] = []
        self.mission_done = False
        self.mission_phase = MissionPhase.NOT_STARTED
        self._plan: Mission | None = None   # the manoeuvre in force
        self._plan_t0 = 0.0
        self._plan_seqs: list[int] = []     # wire seq of each guidance item of a MISSION plan
        self._plan_lands = False
        self._hold_point: tuple | None = None
        self._last_ref: Reference | None = None
        self._rest_since: float | None = None
        self._last_state_t: float | None = None
        self._plan_replaced_in_flight = False   # current_seq counts the flown plan, not plan_items
        self._flown_count = 0                   # items of the uploaded plan the mission in force flies
        self.fence = Geofence()                 # the uploaded FENCE plan's zones (none: limits only)
        self.fence_breach: str | None = None    # what the vehicle breaks now (None: inside, or no fence)
        self._fence_due = -math.inf
        self.sensors = (0, 0)                   # (alive, lost) SYS_STATUS sensor bits (runtime/failsafe.py)
        self.failsafe: str | None = None        # the failsafe in force (runtime/failsafe.py sets it)
        self.failsafes_taken: list[dict] = []   # every failsafe action taken in flight (the run's outcome)

    # ------------------------------------------------------------------ state input

    def observe(self, s: VehicleState) -> None:
        """Feed every new state estimate (landed detection, freshness)."""
        self._last_state_t = s.t
        height = self.cfg.home[2] - s.p[2]
        speed = math.sqrt(s.v[0] ** 2 + s.v[1] ** 2 + s.v[2] ** 2)
        near_ground = height < self.cfg.ground_alt
        at_rest = speed < self.cfg.land_speed_max
        if near_ground and at_rest:
            if self._rest_since is None:
                self._rest_since = s.t
        else:
            self._rest_since = None
        on_ground = self._rest_since is not None and s.t - self._rest_since >= self.cfg.land_detect_s
        if not self.armed:
            new = Landed.ON_GROUND if near_ground else Landed.IN_AIR
        elif self._plan is None:
            new = Landed.ON_GROUND                      # armed, idling on the ground
        elif self._landing():
            new = Landed.ON_GROUND if on_ground and self._plan_finished(s.t) else Landed.LANDING
        elif self.mode == Mode.TAKEOFF or near_ground:
            new = Landed.TAKEOFF
        else:
            new = Landed.IN_AIR
        if new != self.landed:
            self.landed = new
            self.events.append(Event("landed", int(new)))
        if self.armed and self._landing() and new == Landed.ON_GROUND:
            self._finish_landing(s.t)
        if s.t >= self._fence_due:
            self._fence_due = s.t + self.cfg.fence_check_s
            self._check_fence(s)

    # ------------------------------------------------------------------ geofence

    @property
    def fence_active(self) -> bool:
        """There is a fence to keep to (zones uploaded, or a distance / height limit set)."""
        return self.fence.active(self.cfg.fence_max_hor, self.cfg.fence_max_ver)

    def set_fence(self, fence: Geofence) -> None:
        """A FENCE plan was uploaded (or cleared: no zones); checked at the next state."""
        self.fence = fence
        self._fence_due = -math.inf

    def _fence_violation(self, p) -> str | None:
        c = self.cfg
        return self.fence.breach(p, c.home, c.fence_max_hor, c.fence_max_ver) if self.fence_active else None

    def _path_violation(self, plan, seqs: list[int]) -> str | None:
        """Where a plan's reference would leave the fence (sampled with path_samples: every 0.25 s, at
        most 4001 samples, so a check of any plan is bounded), or None. A plan that starts outside (the
        vehicle is in breach) may fly back in; it must not leave again."""
        inside = False
        for tau, ref in path_samples(plan):
            why = self._fence_violation(ref.p)
            if why is None:
                inside = True
            elif inside:
                seq = seqs[ref.segment] if 0 <= ref.segment < len(seqs) else -1
                item = f"item {seq}" if seq >= 0 else "the climb or brake before it"
                return f"{item} leaves the geofence {tau:.1f} s in ({why})"
        return None if inside else "the whole plan is outside the geofence"

    def _below_ground(self, plan, seqs: list[int]) -> str | None:
        """Where a plan's reference would go below the ground (home's altitude), or None."""
        ground = self.cfg.home[2]
        first, deepest = None, 0.0
        for tau, ref in path_samples(plan):
            if first is not None and ref.segment != first[1].segment:
                break
            if ref.p[2] > ground + GROUND_TOLERANCE_M:
                first = first or (tau, ref)
                deepest = max(deepest, ref.p[2] - ground)
        if first is None:
            return None
        tau, ref = first
        seq = seqs[ref.segment] if 0 <= ref.segment < len(seqs) else -1
        item = f"item {seq}" if seq >= 0 else "the climb or brake before it"
        return f"{item} goes below the ground {tau:.1f} s in, down to {deepest:.2f} m under home's altitude"

    def _check_fence(self, s: VehicleState) -> None:
        """On entering a breach: say so, and in flight act as `fence_action` says (once per breach)."""
        was, why = self.fence_breach, self._fence_violation(s.p)
        self.fence_breach = why
        if why is None or was is not None:
            if why is None and was is not None:
                self.events.append(Event("fence", None))
                self.text("geofence: back inside")
            return
        self.events.append(Event("fence", why))
        action = self.cfg.fence_action
        flying = self.armed and self.landed not in (Landed.ON_GROUND, Landed.UNDEFINED)
        if action == 0:
            return
        self.text(f"geofence breached: {why}", 2 if flying else 4)
        if not flying:
            return
        self.failsafe_taken(s.t, "geofence", {2: "hold", 3: "rtl", 4: "terminate", 5: "land"}.get(action, "warn"))
        if action == 2 and self.mode != Mode.HOLD:
            self.hold(s.t, s)
        elif action == 3 and self.mode != Mode.RTL:
            self.rtl(s.t, s)
        elif action == 5 and self.mode != Mode.LAND:
            self.land(s.t, s)
        elif action == 4:
            self.terminate(s.t, "geofence")

    def _landing(self) -> bool:
        return self.mode == Mode.LAND or (self.mode in (Mode.MISSION, Mode.RTL) and self._plan_lands
                                          and self._in_last_item())

    def _in_last_item(self) -> bool:
        return self._last_ref is not None and self._plan is not None and \
            self._last_ref.segment >= len(self._plan.items) - 1

    def _plan_finished(self, t: float) -> bool:
        return self._plan is None or t - self._plan_t0 >= self._plan.duration

    def _finish_landing(self, t: float) -> None:
        self.text("landed: disarming")
        if self.mode == Mode.MISSION:
            # touchdown is the land item's end: report it (reference() never saw the plan end)
            seg = self._last_ref.segment if self._last_ref is not None else -1
            if 0 <= seg < len(self._plan_seqs) and self._plan_seqs[seg] >= 0:
                self.events.append(Event("reached", self._plan_seqs[seg]))
            self._complete_mission()
        self.disarm(t, force=True)

    # ------------------------------------------------------------------ commands

    def text(self, msg: str, severity: int = 6) -> None:
        self.events.append(Event("text", msg, severity))

    def take_events(self) -> list[Event]:
        """The events since the last call (the list starts empty again: it does not grow for the run)."""
        events = self.events
        if events:
            self.events = []
        return events

    def status(self) -> SupervisorStatus:
        cfg = self.cfg
        return SupervisorStatus(self.mode, self.armed, self.landed, self.current_seq, self.mission_phase,
                                self.flying_replaced_plan, self.fence_active, cfg.fence_action,
                                self.fence_breach, cfg.state_timeout_s, cfg.home, self.sensors, self.failsafe)

    @property
    def flying_replaced_plan(self) -> int | None:
        """While a mission flies a plan that an upload (or a clear) has since replaced: how many items
        that flown plan has (MISSION_CURRENT reports it, not the new plan's); else None."""
        if self._plan_replaced_in_flight and self.mode == Mode.MISSION and not self.mission_done:
            return self._flown_count
        return None

    def progress(self, t: float) -> tuple[float, float, float]:
        """(elapsed [s], duration [s], fraction) of the plan in force at t; zeros without one."""
        p = self._plan
        if p is None or p.duration <= 0.0:
            return (0.0, 0.0, 0.0)
        e = min(max(0.0, t - self._plan_t0), p.duration)
        return (e, p.duration, e / p.duration)

    @property
    def plan(self) -> Mission | None:
        """The manoeuvre in force (a mission, takeoff, landing, RTL or brake-and-hold), if any."""
        return self._plan

    def _state_fresh(self, t: float) -> bool:
        return self._last_state_t is not None and t - self._last_state_t <= self.cfg.state_timeout_s

    def arm(self, t: float, s: VehicleState | None, force: bool = False) -> tuple[Result, str]:
        if self.armed:
            return Result.ACCEPTED, "already armed"
        if not force:
            if s is None or not self._state_fresh(t):
                return Result.DENIED, "pre-arm: no fresh state estimate"
            if not s.is_finite():
                return Result.DENIED, "pre-arm: state estimate not finite"
            w, x, y, z = s.q
            tilt = math.degrees(math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (x * x + y * y)))))
            if tilt > 10.0:
                return Result.DENIED, f"pre-arm: tilted {tilt:.0f} deg"
            if math.sqrt(sum(v * v for v in s.v)) > 0.2:
                return Result.DENIED, "pre-arm: vehicle is moving"
            why = self._fence_violation(s.p)
            if why is not None:
                return Result.DENIED, f"pre-arm: geofence: {why}"
        self.armed = True
        self.mission_done = False
        self.events.append(Event("armed", True))
        self.text("armed" + (" (forced)" if force else ""))
        # armed on the ground: idle until a take-off; armed in the air (held paper start): hold here
        if s is not None and self.cfg.home[2] - s.p[2] >= self.cfg.ground_alt:
            self._enter_hold(t, s.p, self._yaw_of(s))
        else:
            self._plan = None
            self._set_mode(Mode.HOLD)
        return Result.ACCEPTED, "armed"

    def disarm(self, t: float, force: bool = False) -> tuple[Result, str]:
        if not self.armed:
            return Result.ACCEPTED, "already disarmed"
        if not force and self.landed not in (Landed.ON_GROUND, Landed.UNDEFINED):
            return Result.DENIED, "refusing to disarm in the air (use force)"
        self.armed = False
        self._plan = None
        self._set_mode(Mode.HOLD)
        self.events.append(Event("armed", False))
        self.text("disarmed")
        return Result.ACCEPTED, "disarmed"

    MAX_FAILSAFES_KEPT = 32

    def failsafe_taken(self, t: float, name: str, action: str) -> None:
        """Record a failsafe action taken in flight (geofence, state or link loss, battery, rotor failure):
        the orchestrator names a run that took one "failsafe" instead of calling it a timeout."""
        if action in ("warn", "none", None):
            return
        if len(self.failsafes_taken) < self.MAX_FAILSAFES_KEPT:
            self.failsafes_taken.append({"t": round(t, 6), "name": name, "action": action})

    def terminate(self, t: float, why: str) -> None:
        """Flight termination: motors off at once, in the air too (PX4's; the failsafes and GF_ACTION 4)."""
        self.disarm(t, force=True)
        self.text(f"{why}: flight termination, motors off", 2)

    def failsafe_descent(self, t: float) -> None:
        """The state-loss failsafe flies a descent itself (runtime/failsafe.py): LAND, no plan, LANDING."""
        self._plan = None
        self._last_ref = None
        self._set_mode(Mode.LAND)
        self.set_landed(Landed.LANDING)

    def set_landed(self, new: Landed) -> None:
        """The landed state, from a failsafe that judges it without a state estimate."""
        if new != self.landed:
            self.landed = new
            self.events.append(Event("landed", int(new)))

    def takeoff(self, t: float, s: VehicleState, alt: float | None = None) -> tuple[Result, str]:
        if not self.armed:
            return Result.DENIED, "takeoff: not armed"
        alt = self.cfg.takeoff_alt if alt is None or not math.isfinite(alt) or alt <= 0 else alt
        start = self._here(s)
        target = (start[0], start[1], self.cfg.home[2] - alt)
        d = abs(target[2] - start[2])
        items = [LineItem(duration=_rest_time(d, self.cfg.climb_speed), to=target)]
        self._start_plan(t, Mission(start, items, self._yaw_here(s)), Mode.TAKEOFF, seqs=[], lands=False)
        return Result.ACCEPTED, f"taking off to {alt:.2f} m"

    def start_mission(self, t: float, s: VehicleState, first: int | None = None) -> tuple[Result, str]:
        if not self.armed:
            return Result.DENIED, "mission: not armed"
        if not self.plan_items:
            return Result.DENIED, "mission: no mission uploaded"
        if first is None:
            first = 0 if self._plan_replaced_in_flight else self.current_seq
        if not 0 <= first < len(self.plan_items):
            return Result.DENIED, f"mission: no item {first}"
        items = self.plan_items[first:]
        brake, start, yaw = self._stop_point(s)
        try:
            mission = self.build_mission(items, start, yaw)
        except ValueError as exc:
            return Result.DENIED, f"mission: {exc}"
        seqs = [it.seq for it in items]
        lands = bool(getattr(mission.items[-1], "kind", "") == "land") if mission.items else False
        needs_climb = self.landed in (Landed.ON_GROUND, Landed.UNDEFINED) and \
            self.cfg.home[2] - start[2] < self.cfg.ground_alt and \
            getattr(mission.items[0], "kind", "") != "takeoff"
        if needs_climb:
            target = (start[0], start[1], self.cfg.home[2] - self.cfg.takeoff_alt)
            climb = LineItem(duration=_rest_time(abs(target[2] - start[2]), self.cfg.climb_speed), to=target)
            mission = self.build_mission(items, target, yaw)
            mission = Mission(start, [climb, *mission.items], yaw)
            seqs = [-1, *seqs]          # the automatic climb is no mission item: nothing to report
        if brake is not None:
            mission, seqs = PlanSequence([brake, mission]), [-1, *seqs]
        why = self._below_ground(mission, seqs)
        if why is not None:
            return Result.DENIED, f"mission: {why}"
        if self.fence_active:
            why = self._path_violation(mission, seqs)
            if why is not None:
                return Result.DENIED, f"mission: {why}"
        self.mission_done = False
        self._plan_replaced_in_flight = False
        self._flown_count = len(self.plan_items)
        self._start_plan(t, mission, Mode.MISSION, seqs=seqs, lands=lands)
        self._set_current(first)
        self.mission_phase = MissionPhase.ACTIVE
        return Result.ACCEPTED, "mission started"

    def hold(self, t: float, s: VehicleState) -> tuple[Result, str]:
        if not self.armed:
            self._set_mode(Mode.HOLD)
            return Result.ACCEPTED, "hold"
        brake, start, yaw = self._stop_point(s)
        if brake is None:
            self._enter_hold(t, start, yaw)
        else:
            self._start_plan(t, PlanSequence([brake, Mission(start, [], yaw)]), Mode.HOLD, seqs=[], lands=False)
        return Result.ACCEPTED, "holding"

    def land(self, t: float, s: VehicleState) -> tuple[Result, str]:
        if not self.armed:
            return Result.DENIED, "land: not armed"
        brake, start, yaw = self._stop_point(s)
        target = (start[0], start[1], self.cfg.home[2])
        items = [LineItem(duration=_rest_time(abs(target[2] - start[2]), self.cfg.descent_speed), to=target)]
        self._start_plan(t, self._after(brake, Mission(start, items, yaw)), Mode.LAND, seqs=[], lands=True)
        return Result.ACCEPTED, "landing"

    def rtl(self, t: float, s: VehicleState) -> tuple[Result, str]:
        if not self.armed:
            return Result.DENIED, "RTL: not armed"
        h = self.cfg.home
        brake, start, yaw = self._stop_point(s)
        z = min(start[2], h[2] - self.cfg.rtl_alt)
        up = (start[0], start[1], z)
        over = (h[0], h[1], z)
        items = []
        if abs(up[2] - start[2]) > 1e-3:
            items.append(LineItem(duration=_rest_time(abs(up[2] - start[2]), self.cfg.climb_speed), to=up))
        dist = math.dist(up, over)
        if dist > 1e-3:
            items.append(LineItem(duration=_rest_time(dist, self.cfg.cruise_speed), to=over))
        items.append(LineItem(duration=_rest_time(abs(h[2] - z), self.cfg.descent_speed), to=(h[0], h[1], h[2])))
        self._start_plan(t, self._after(brake, Mission(start, items, yaw)), Mode.RTL, seqs=[], lands=True)
        return Result.ACCEPTED, "returning to launch"

    def set_current(self, seq: int, t: float | None = None, s: VehicleState | None = None) -> bool:
        """DO_SET_MISSION_CURRENT / MISSION_SET_CURRENT. During a mission (given the time and state) the
        vehicle goes to that item at once, braking first, as PX4 does; otherwise it is where the next
        mission start begins."""
        if not 0 <= seq < max(len(self.plan_items), 1):
            return False
        if t is not None and s is not None and self.armed and self.mode == Mode.MISSION and not self.mission_done:
            return self.start_mission(t, s, first=seq)[0] == Result.ACCEPTED
        self._set_current(seq)
        return True

    def set_plan(self, items: list) -> None:
        """A new mission was uploaded (atomically). A mission in flight keeps flying the old plan."""
        self.plan_items = list(items)
        if self.mode != Mode.MISSION:
            self._set_current(0)
        else:
            self._plan_replaced_in_flight = True    # current goes to 0 of the new plan when it ends
        if self.flying_replaced_plan is None:       # a mission in flight keeps its phase (ACTIVE)
            self.mission_phase = MissionPhase.NOT_STARTED

    # ------------------------------------------------------------------ per step

    def reference(self, t: float, s: VehicleState) -> Reference | None:
        """The reference for this control step; None = motors off (disarmed) or idle on the ground."""
        if not self.armed or self._plan is None:
            return None
        plan = self._plan
        ref = plan.sample(t - self._plan_t0)
        prev = self._last_ref
        self._last_ref = ref
        if self.mode == Mode.MISSION:
            n = len(plan.items)
            if prev is not None and ref.segment != prev.segment and 0 <= prev.segment < n:
                done_seq = self._plan_seqs[prev.segment]
                if done_seq >= 0:
                    self.events.append(Event("reached", done_seq))
                if ref.segment < n and self._plan_seqs[ref.segment] >= 0:
                    self._set_current(self._plan_seqs[ref.segment])
            if ref.segment >= n and not self._plan_lands:
                self._complete_mission()
                self._enter_hold(t, ref.p, ref.yaw)
        elif self.mode == Mode.TAKEOFF and ref.segment >= len(plan.items):
            self.text("takeoff complete")
            self._enter_hold(t, ref.p, ref.yaw)
        return ref

    # ------------------------------------------------------------------ helpers

    def _complete_mission(self) -> None:
        if not self.mission_done:
            self.mission_done = True
            self.text("mission complete")
            self.events.append(Event("mission_done", True))
            self.mission_phase = MissionPhase.COMPLETE

    def _start_plan(self, t: float, mission: Mission, mode: Mode, seqs: list[int], lands: bool) -> None:
        self._plan, self._plan_t0, self._plan_seqs, self._plan_lands = mission, t, seqs, lands
        self._last_ref = None
        self._set_mode(mode)

    def _enter_hold(self, t: float, p, yaw: float) -> None:
        self._start_plan(t, Mission(tuple(p), [], yaw), Mode.HOLD, seqs=[], lands=False)

    def _set_mode(self, mode: Mode) -> None:
        if mode != self.mode:
            if self.mode == Mode.MISSION and self._plan_replaced_in_flight:
                self._plan_replaced_in_flight = False
                self._set_current(0)
            self.mode = mode
            self.events.append(Event("mode", mode))
            if mode == Mode.MISSION:
                self.mission_phase = MissionPhase.ACTIVE
            elif self.mission_phase == MissionPhase.ACTIVE:
                self.mission_phase = MissionPhase.PAUSED

    def _set_current(self, seq: int) -> None:
        if seq != self.current_seq:
            self.current_seq = seq
            self.events.append(Event("current", seq))

    def _stop_point(self, s: VehicleState):
        """(brake, start, yaw): a new manoeuvre starts where the reference in force comes to rest. When it
        is moving, a BrakeToRest leads there without a jump (the paper's loop saturates on a 1e-3 m/s
        step of the reference); at rest, brake is None and the start is the reference point itself."""
        ref = self._last_ref if self._plan is not None else None
        if is_moving(ref):
            brake = BrakeToRest(ref)
            return brake, brake.end, brake.end_ref.yaw
        return None, self._here(s), self._yaw_here(s)

    @staticmethod
    def _after(brake, plan):
        return plan if brake is None else PlanSequence([brake, plan])

    def _here(self, s: VehicleState):
        """Where the next manoeuvre starts: the reference point in force (continuity), else the estimate."""
        if self._last_ref is not None and self._plan is not None:
            return self._last_ref.p
        return s.p

    def _yaw_here(self, s: VehicleState) -> float:
        if self._last_ref is not None and self._plan is not None:
            return self._last_ref.yaw
        return self._yaw_of(s)

    @staticmethod
    def _yaw_of(s: VehicleState) -> float:
        w, x, y, z = s.q
        return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
