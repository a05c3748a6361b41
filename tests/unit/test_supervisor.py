"""Supervisor: arming checks, modes, the mission executor, landing, flown on a kinematic vehicle.

The vehicle here follows the reference exactly with one control period of lag (the state at t_k is
the reference computed at t_{k-1}); with no reference (disarmed, or idling on the ground) it stays
where it is, at rest. Times are simulated (integer steps of DT); nothing reads a clock.
"""
import math

import pytest

from gcs_tools.mission_files import ground_items, paper_items
from quav_autopilot.estimation.state import VehicleState
from quav_autopilot.guidance import paper_mission
from quav_autopilot.link import mission_items as mi
from quav_autopilot.link.mission_encoding import mission_from_items
from quav_autopilot.link.mission_items import MissionItem
from quav_autopilot.runtime.supervisor import Landed, Mode, Result, Supervisor, SupervisorConfig

DT = 0.01                       # s: the supervisor does not care about the rate; 100 Hz keeps this fast
HOME_LL = (47.397742, 8.545594)
PAPER = paper_mission()
PAPER_END = (4.0, 1.0, -4.5)


def quat(roll=0.0, pitch=0.0, yaw=0.0):
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def make_supervisor(**cfg) -> Supervisor:
    c = SupervisorConfig(**cfg)
    speeds = dict(cruise_speed=c.cruise_speed, climb_speed=c.climb_speed, descent_speed=c.descent_speed)
    return Supervisor(c, lambda items, start, yaw: mission_from_items(items, start, yaw, HOME_LL, **speeds))


def local(seq, command, x=0.0, y=0.0, z=0.0, **kw):
    return MissionItem.from_float(seq, mi.MAV_FRAME_LOCAL_NED, command, x, y, z, **kw)


class Kinematic:
    """A vehicle that flies the supervisor's reference perfectly (one step late)."""

    def __init__(self, sup: Supervisor, p=(0.0, 0.0, 0.0), yaw=0.0):
        self.sup = sup
        self.k = 0
        self.p, self.v, self.yaw = tuple(p), (0.0, 0.0, 0.0), yaw
        self.refs = []             # (t, Reference or None) of every step
        self.cursor = 0            # events seen so far (see new_events)

    @property
    def t(self) -> float:
        return self.k * DT

    def state(self) -> VehicleState:
        return VehicleState(self.t, self.p, self.v, quat(yaw=self.yaw), (0.0, 0.0, 0.0))

    def step(self):
        s = self.state()
        self.sup.observe(s)
        ref = self.sup.reference(self.t, s)
        self.refs.append((self.t, ref))
        if ref is not None:
            self.p, self.v, self.yaw = ref.p, ref.v, ref.yaw
        else:
            self.v = (0.0, 0.0, 0.0)
        self.k += 1
        return ref

    def run(self, seconds, until=None) -> bool:
        for _ in range(int(round(seconds / DT))):
            self.step()
            if until is not None and until():
                return True
        return until is None

    def events(self, kind):
        return [e.value for e in self.sup.events if e.kind == kind]

    def texts(self):
        return self.events("text")


def armed_on_ground(sup=None, p=(0.0, 0.0, 0.0)):
    sup = sup or make_supervisor()
    kin = Kinematic(sup, p)
    kin.step()
    res, why = sup.arm(kin.t, kin.state())
    assert res == Result.ACCEPTED, why
    kin.step()
    return sup, kin


def armed_in_air(p=PAPER.start):
    """Armed at the held paper start, as the app does it (the vehicle is in the air)."""
    sup = make_supervisor()
    kin = Kinematic(sup, p)
    kin.step()
    res, why = sup.arm(kin.t, kin.state())
    assert res == Result.ACCEPTED, why
    kin.step()
    return sup, kin


# ---------------------------------------------------------------------------------------- arming

def test_arming_refused_without_a_fresh_state():
    sup = make_supervisor()
    s0 = VehicleState(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), quat(), (0.0, 0.0, 0.0))
    res, why = sup.arm(0.0, None)
    assert res == Result.DENIED and "state" in why
    res, why = sup.arm(0.0, s0)              # a state handed in, but never observed
    assert res == Result.DENIED and "state" in why
    sup.observe(s0)
    res, why = sup.arm(0.5, s0)              # observed, but 0.5 s old (> state_timeout_s)
    assert res == Result.DENIED and "fresh" in why
    assert not sup.armed and not [e for e in sup.events if e.kind == "armed"]
    res, _ = sup.arm(0.05, s0)               # 50 ms old: fresh
    assert res == Result.ACCEPTED and sup.armed


def test_arming_refused_for_a_non_finite_state():
    sup = make_supervisor()
    s = VehicleState(0.0, (0.0, 0.0, math.nan), (0.0, 0.0, 0.0), quat(), (0.0, 0.0, 0.0))
    sup.observe(s)
    res, why = sup.arm(0.0, s)
    assert res == Result.DENIED and "finite" in why and not sup.armed


@pytest.mark.parametrize("roll_deg,pitch_deg,ok", [(0, 0, True), (7, 0, True), (0, -9, True),
                                                   (15, 0, False), (0, 12, False), (8, 8, False)])
def test_arming_refused_when_tilted(roll_deg, pitch_deg, ok):
    sup = make_supervisor()
    s = VehicleState(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                     quat(math.radians(roll_deg), math.radians(pitch_deg), 1.0), (0.0, 0.0, 0.0))
    sup.observe(s)
    res, why = sup.arm(0.0, s)
    assert (res == Result.ACCEPTED) == ok, why
    assert sup.armed == ok
    if not ok:
        assert "tilted" in why


@pytest.mark.parametrize("v,ok", [((0.0, 0.0, 0.0), True), ((0.15, 0.0, 0.0), True),
                                  ((0.5, 0.0, 0.0), False), ((0.0, 0.0, -0.3), False),
                                  ((0.15, 0.15, 0.0), False)])
def test_arming_refused_when_moving(v, ok):
    sup = make_supervisor()
    s = VehicleState(0.0, (0.0, 0.0, 0.0), v, quat(), (0.0, 0.0, 0.0))
    sup.observe(s)
    res, why = sup.arm(0.0, s)
    assert (res == Result.ACCEPTED) == ok, why
    if not ok:
        assert "moving" in why and not sup.armed


def test_force_arm_skips_the_checks():
    sup = make_supervisor()
    res, why = sup.arm(0.0, None, force=True)                      # no state at all
    assert res == Result.ACCEPTED and sup.armed and "forced" in sup.events[-1].value
    assert sup.mode == Mode.HOLD
    sup2 = make_supervisor()
    tilted = VehicleState(0.0, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), quat(0.5, 0.0, 0.0), (0.0, 0.0, 0.0))
    sup2.observe(tilted)
    assert sup2.arm(0.0, tilted)[0] == Result.DENIED
    assert sup2.arm(0.0, tilted, force=True)[0] == Result.ACCEPTED and sup2.armed


def test_armed_on_the_ground_idles_and_reports_on_ground():
    sup, kin = armed_on_ground()
    kin.run(2.0)
    assert all(ref is None for _, ref in kin.refs)      # idle: no reference, motors at idle
    assert sup.armed and sup.mode == Mode.HOLD and sup.landed == Landed.ON_GROUND
    assert kin.p == (0.0, 0.0, 0.0)
    assert kin.events("landed") == [Landed.ON_GROUND]
    assert kin.events("armed") == [True]


def test_armed_in_the_air_holds_where_it_is():
    sup, kin = armed_in_air()
    kin.run(1.0)
    refs = [ref for _, ref in kin.refs[1:]]
    assert all(r is not None and r.p == PAPER.start and r.v == (0.0, 0.0, 0.0) for r in refs)
    assert sup.mode == Mode.HOLD and sup.landed == Landed.IN_AIR


def test_disarm_in_the_air_needs_force():
    sup, kin = armed_in_air()
    assert sup.disarm(kin.t)[0] == Result.DENIED and sup.armed
    assert sup.disarm(kin.t, force=True)[0] == Result.ACCEPTED and not sup.armed
    assert kin.step() is None


# ---------------------------------------------------------------------------------------- takeoff

def test_takeoff_refused_when_disarmed():
    sup = make_supervisor()
    kin = Kinematic(sup)
    kin.step()
    assert sup.takeoff(kin.t, kin.state(), 2.0)[0] == Result.DENIED
    assert sup.mode == Mode.HOLD and kin.step() is None


def test_takeoff_climbs_to_the_altitude_then_holds():
    sup, kin = armed_on_ground(p=(1.0, -2.0, 0.0))
    t0 = kin.t
    res, why = sup.takeoff(kin.t, kin.state(), 3.0)
    assert res == Result.ACCEPTED, why
    assert sup.mode == Mode.TAKEOFF
    done = kin.run(20.0, until=lambda: sup.mode == Mode.HOLD)
    assert done and "takeoff complete" in kin.texts()
    t_done = kin.t
    # a vertical climb, monotonic, at most climb_speed fast, to 3 m above home
    climb = [ref for _, ref in kin.refs if ref is not None]
    zs = [r.p[2] for r in climb]
    assert all(b <= a + 1e-12 for a, b in zip(zs, zs[1:]))
    assert all(abs(r.p[0] - 1.0) < 1e-12 and abs(r.p[1] + 2.0) < 1e-12 for r in climb)
    assert max(abs(r.v[2]) for r in climb) <= sup.cfg.climb_speed + 1e-9
    assert zs[-1] == pytest.approx(-3.0, abs=1e-12)
    # the time law's peak speed is 2.1875 d / T: T = 2.1875 * 3 m / climb_speed
    assert t_done - t0 == pytest.approx(2.1875 * 3.0 / sup.cfg.climb_speed, abs=2 * DT)
    kin.run(3.0)
    assert sup.mode == Mode.HOLD and sup.landed == Landed.IN_AIR
    assert kin.p == pytest.approx((1.0, -2.0, -3.0), abs=1e-12)
    assert kin.events("landed") == [Landed.ON_GROUND, Landed.TAKEOFF, Landed.IN_AIR]
    assert kin.texts().count("takeoff complete") == 1


def test_takeoff_without_altitude_uses_the_default():
    sup, kin = armed_on_ground()
    sup.takeoff(kin.t, kin.state(), None)
    kin.run(20.0, until=lambda: sup.mode == Mode.HOLD)
    assert kin.p[2] == pytest.approx(-sup.cfg.takeoff_alt, abs=1e-12)


# ---------------------------------------------------------------------------------------- missions

def test_mission_start_refused_without_a_plan_or_when_disarmed():
    sup, kin = armed_on_ground()
    res, why = sup.start_mission(kin.t, kin.state())
    assert res == Result.DENIED and "no mission" in why
    sup.set_plan(paper_items())
    res, why = sup.start_mission(kin.t, kin.state(), first=3)
    assert res == Result.DENIED and "no item 3" in why
    sup.disarm(kin.t)
    res, why = sup.start_mission(kin.t, kin.state())
    assert res == Result.DENIED and "not armed" in why
    assert sup.mode == Mode.HOLD and kin.step() is None


def test_mission_from_the_ground_climbs_first_and_reports_each_item_once():
    sup, kin = armed_on_ground()
    sup.set_plan(paper_items())
    res, why = sup.start_mission(kin.t, kin.state())
    assert res == Result.ACCEPTED, why
    t0 = kin.t
    assert sup.mode == Mode.MISSION
    climb_s = 2.1875 * 2.0 / sup.cfg.climb_speed
    done = kin.run(climb_s + PAPER.duration + 1.0, until=lambda: sup.mode == Mode.HOLD)
    assert done and sup.mission_done
    # the climb: straight up to takeoff_alt, reported as nothing
    during_climb = [(t, r) for t, r in kin.refs if r is not None and t - t0 < climb_s - 1e-9]
    assert during_climb and all(r.p[0] == 0.0 and r.p[1] == 0.0 for _, r in during_climb)
    assert kin.events("reached") == [0, 1, 2]
    assert kin.events("current") == [1, 2]           # current_seq starts at 0
    assert kin.texts().count("mission complete") == 1
    assert kin.events("mission_done") == [True]
    # then the paper mission, shifted by the climb, item by item
    reached_at = {}
    prev = None
    for t, r in kin.refs:
        if r is not None and prev is not None and r.segment != prev.segment:
            reached_at[prev.segment] = t - t0
        prev = r if r is not None else prev
    ends = [climb_s + e for e in PAPER.item_ends]
    for seg, end in zip((1, 2, 3), ends):
        assert reached_at[seg] == pytest.approx(end, abs=2 * DT)
    for t, r in kin.refs[::500]:
        if r is not None and sup.cfg.home[2] - r.p[2] > 0 and climb_s < t - t0 < climb_s + PAPER.duration:
            want = PAPER.sample(t - t0 - climb_s)
            if want.segment == r.segment - 1:
                assert r.p == pytest.approx(want.p, abs=1e-6)   # wire quantisation
    kin.run(5.0)
    assert sup.mode == Mode.HOLD and sup.armed and sup.landed == Landed.IN_AIR
    assert kin.p == pytest.approx(PAPER_END, abs=1e-6)
    assert kin.events("reached") == [0, 1, 2] and kin.texts().count("mission complete") == 1


def test_mission_in_the_air_flies_the_paper_mission_exactly():
    sup, kin = armed_in_air()
    sup.set_plan(paper_items())
    sup.start_mission(kin.t, kin.state())
    t0 = kin.t
    done = kin.run(PAPER.duration + 1.0, until=lambda: sup.mode == Mode.HOLD)
    assert done
    worst = max(math.dist(r.p, PAPER.sample(t - t0).p) for t, r in kin.refs if t >= t0)
    assert worst < 1e-6                      # the wire's quantisation (0.1 mm, 1 urad) at most
    assert kin.events("reached") == [0, 1, 2]
    assert kin.texts().count("mission complete") == 1


def test_mission_ending_with_land_touches_down_and_disarms():
    sup, kin = armed_on_ground()
    items = ground_items()
    assert items[0].command == mi.MAV_CMD_NAV_TAKEOFF and items[-1].command == mi.MAV_CMD_NAV_LAND
    sup.set_plan(items)
    res, why = sup.start_mission(kin.t, kin.state())
    assert res == Result.ACCEPTED, why
    done = kin.run(250.0, until=lambda: not sup.armed)
    assert done, (sup.mode, sup.landed)
    assert kin.p == pytest.approx((4.0, 1.0, 0.0), abs=1e-6)
    assert sup.mode == Mode.HOLD and sup.landed == Landed.ON_GROUND and sup.mission_done
    texts = kin.texts()
    assert texts.count("mission complete") == 1 and "landed: disarming" in texts
    assert texts.index("landed: disarming") < texts.index("disarmed")
    assert kin.events("landed") == [Landed.ON_GROUND, Landed.TAKEOFF, Landed.IN_AIR, Landed.LANDING,
                                    Landed.ON_GROUND]
    # every item, the land included, reported once and in order (no auto-climb: item 0 is a takeoff)
    assert kin.events("reached") == [0, 1, 2, 3, 4]
    assert kin.events("armed") == [True, False]
    kin.run(2.0)
    assert all(r is None for _, r in kin.refs[-150:])   # disarmed: motors off
    assert kin.events("reached") == [0, 1, 2, 3, 4]


def test_land_from_hover_descends_and_disarms_on_touchdown():
    sup, kin = armed_on_ground(p=(0.5, 0.5, 0.0))
    assert sup.land(kin.t, kin.state())[0] == Result.ACCEPTED   # armed but idle: harmless
    sup.disarm(kin.t)
    assert sup.land(kin.t, kin.state())[0] == Result.DENIED      # disarmed
    sup.arm(kin.t, kin.state())
    sup.takeoff(kin.t, kin.state(), 2.5)
    kin.run(20.0, until=lambda: sup.mode == Mode.HOLD)
    kin.run(2.0)
    assert sup.landed == Landed.IN_AIR
    res, why = sup.land(kin.t, kin.state())
    assert res == Result.ACCEPTED, why
    assert sup.mode == Mode.LAND
    n0 = len(kin.refs)
    done = kin.run(30.0, until=lambda: not sup.armed)
    assert done
    descent = [r for _, r in kin.refs[n0:] if r is not None]
    assert all(r.p[0] == pytest.approx(0.5, abs=1e-12) and r.p[1] == pytest.approx(0.5, abs=1e-12)
               for r in descent)
    zs = [r.p[2] for r in descent]
    assert all(b >= a - 1e-12 for a, b in zip(zs, zs[1:]))
    assert max(abs(r.v[2]) for r in descent) <= sup.cfg.descent_speed + 1e-9
    assert kin.p == pytest.approx((0.5, 0.5, 0.0), abs=1e-9)   # (one step before the line's end)
    assert sup.landed == Landed.ON_GROUND and sup.mode == Mode.HOLD
    assert kin.events("landed")[-2:] == [Landed.LANDING, Landed.ON_GROUND]
    assert "landed: disarming" in kin.texts() and "mission complete" not in kin.texts()
    # touchdown is declared only after land_detect_s at rest on the ground, once the descent has ended
    t_end = kin.refs[n0][0] + 2.1875 * 2.5 / sup.cfg.descent_speed
    assert t_end - DT <= kin.t <= t_end + sup.cfg.land_detect_s + 3 * DT


def test_touchdown_needs_the_descent_over_and_land_detect_s_at_rest_near_the_ground():
    sup, kin = armed_on_ground()
    sup.takeoff(kin.t, kin.state(), 1.0)
    assert kin.run(20.0, until=lambda: sup.mode == Mode.HOLD)
    sup.land(kin.t, kin.state())
    t_land = kin.t
    t_end = t_land + 2.1875 * 1.0 / sup.cfg.descent_speed

    def feed(t, z, vz):
        s = VehicleState(t, (0.0, 0.0, z), (0.0, 0.0, vz), quat(), (0.0, 0.0, 0.0))
        sup.observe(s)
        sup.reference(t, s)

    k = int(round(t_land / DT))
    # a vehicle that lags the descent: still 0.5 m up after the line has ended
    while k * DT < t_end + 1.0:
        feed(k * DT, -0.5, 0.2)
        k += 1
    assert sup.armed and sup.landed == Landed.LANDING
    # near the ground but still moving
    for _ in range(100):
        feed(k * DT, -0.05, 0.3)
        k += 1
    assert sup.armed and sup.landed == Landed.LANDING
    # on the ground at rest: touchdown after land_detect_s
    t_rest = k * DT
    while sup.armed:
        feed(k * DT, 0.0, 0.0)
        k += 1
        assert k * DT < t_rest + 2.0
    assert k * DT - t_rest == pytest.approx(sup.cfg.land_detect_s, abs=2.5 * DT)
    assert sup.landed == Landed.ON_GROUND and "landed: disarming" in kin.texts()


def test_rtl_climbs_flies_home_and_lands():
    sup, kin = armed_on_ground()
    sup.set_plan([local(0, mi.MAV_CMD_NAV_TAKEOFF, z=-1.0, param4=math.nan),
                  local(1, mi.MAV_CMD_NAV_WAYPOINT, 3.0, 2.0, -1.0, param4=math.nan)])
    sup.start_mission(kin.t, kin.state())
    assert kin.run(30.0, until=lambda: sup.mode == Mode.HOLD)
    kin.run(1.0)
    assert kin.p == pytest.approx((3.0, 2.0, -1.0), abs=1e-9)
    res, why = sup.rtl(kin.t, kin.state())
    assert res == Result.ACCEPTED, why
    assert sup.mode == Mode.RTL
    n0 = len(kin.refs)
    assert kin.run(60.0, until=lambda: not sup.armed)
    path = [r.p for _, r in kin.refs[n0:] if r is not None]
    # 1) climb at (3, 2) to rtl_alt, 2) across at rtl_alt, 3) down at home
    top = next(i for i, p in enumerate(path) if p[2] <= -sup.cfg.rtl_alt + 1e-9)
    assert all(p[0] == pytest.approx(3.0) and p[1] == pytest.approx(2.0) for p in path[:top + 1])
    home_i = next(i for i, p in enumerate(path) if math.hypot(p[0], p[1]) < 1e-9)
    assert top < home_i
    assert all(p[2] == pytest.approx(-2.0, abs=1e-9) for p in path[top:home_i + 1])
    assert all(math.hypot(p[0], p[1]) < 1e-9 for p in path[home_i:])
    assert min(p[2] for p in path) == pytest.approx(-2.0, abs=1e-9)
    assert kin.p == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
    assert sup.landed == Landed.ON_GROUND and not sup.armed and sup.mode == Mode.HOLD
    assert kin.events("landed")[-2:] == [Landed.LANDING, Landed.ON_GROUND]


def test_rtl_from_above_rtl_alt_keeps_its_altitude():
    sup, kin = armed_on_ground()
    sup.takeoff(kin.t, kin.state(), 4.0)
    kin.run(30.0, until=lambda: sup.mode == Mode.HOLD)
    sup.rtl(kin.t, kin.state())
    n0 = len(kin.refs)
    assert kin.run(60.0, until=lambda: not sup.armed)
    assert min(r.p[2] for _, r in kin.refs[n0:] if r is not None) == pytest.approx(-4.0, abs=1e-9)


def test_hold_mid_mission_holds_the_reference_point():
    sup, kin = armed_in_air()
    sup.set_plan(paper_items())
    sup.start_mission(kin.t, kin.state())
    kin.run(20.0)                                   # mid helix, moving at speed
    last = kin.refs[-1][1]
    assert last.segment == 0 and math.hypot(*last.v) > 0.1
    # the estimate is off the reference: the hold must start from the reference (continuity)
    s = VehicleState(kin.t, tuple(c + 0.05 for c in kin.p), kin.v, quat(yaw=kin.yaw), (0.0, 0.0, 0.0))
    res, why = sup.hold(kin.t, s)
    assert res == Result.ACCEPTED, why
    assert sup.mode == Mode.HOLD
    n0 = len(kin.refs)
    kin.run(30.0)
    held = [r for _, r in kin.refs[n0:]]
    # continuous at the switch: the reference brakes from where it was, with its velocity and acceleration
    first = held[0]
    assert math.dist(first.p, last.p) < 0.01 and math.dist(first.v, last.v) < 0.02
    assert math.dist(first.a, last.a) < 0.05 and abs(first.yaw - last.yaw) < 0.01
    # then it comes to rest near the switch point and stays there
    rest = held[-1]
    assert rest.v == (0.0, 0.0, 0.0) and math.dist(rest.p, last.p) < 0.5
    assert all(r.p == rest.p and r.yaw == rest.yaw for r in held[-100:])
    speeds = [math.hypot(*r.v) for r in held]
    assert max(speeds) <= math.hypot(*last.v) * 1.05          # braking, not accelerating away
    assert sup.mode == Mode.HOLD and not sup.mission_done
    assert kin.events("reached") == [] and "mission complete" not in kin.texts()
    assert sup.current_seq == 0


def test_set_plan_during_a_mission_does_not_change_the_flown_plan():
    sup, kin = armed_in_air()
    twin, tkin = armed_in_air()
    for s, k in ((sup, kin), (twin, tkin)):
        s.set_plan(paper_items())
        assert s.start_mission(k.t, k.state())[0] == Result.ACCEPTED
    new_plan = [local(0, mi.MAV_CMD_NAV_WAYPOINT, 0.0, 0.0, -2.0, param4=math.nan)]
    for i in range(int(round((PAPER.duration + 2.0) / DT))):
        if i == int(round(30.0 / DT)):
            sup.set_plan(new_plan)                   # uploaded in flight
            assert sup.mode == Mode.MISSION and sup.current_seq == 0
        a, b = kin.step(), tkin.step()
        assert a == b, (kin.t, a, b)
    assert kin.events("reached") == tkin.events("reached") == [0, 1, 2]
    assert sup.mission_done and sup.mode == Mode.HOLD
    assert kin.p == pytest.approx(PAPER_END, abs=1e-6)
    # while it flew, the current item counted the flown plan; once it ended, the new plan's first
    assert tkin.events("current") == [1, 2] and twin.current_seq == 2
    assert kin.events("current") == [1, 2, 0] and sup.current_seq == 0
    # the new plan is the one flown next, from its start (a resume: MISSION_START p1 = -1)
    assert sup.plan_items == new_plan
    res, why = sup.start_mission(kin.t, kin.state())
    assert res == Result.ACCEPTED, why
    assert kin.run(20.0, until=lambda: sup.mode == Mode.HOLD)
    assert kin.p == pytest.approx((0.0, 0.0, -2.0), abs=1e-9)


def test_plan_replaced_during_an_interrupted_mission_resumes_from_its_start():
    sup, kin = armed_in_air()
    sup.set_plan(paper_items())
    sup.start_mission(kin.t, kin.state())
    kin.run(60.0)
    assert sup.current_seq == 1
    sup.set_plan(paper_items()[:1])                  # one item: seq 1 no longer exists
    assert sup.current_seq == 1                       # still flying the old plan's item 1
    sup.hold(kin.t, kin.state())
    assert sup.current_seq == 0
    res, why = sup.start_mission(kin.t, kin.state())
    assert res == Result.ACCEPTED, why
    assert kin.run(60.0, until=lambda: sup.mode == Mode.HOLD)     # the 55 s helix item, once more
    assert kin.events("reached") == [0, 0] and sup.mission_done


def test_set_plan_outside_a_mission_resets_the_current_item():
    sup, kin = armed_in_air()
    sup.set_plan(paper_items())
    assert sup.set_current(2) and sup.current_seq == 2
    sup.set_plan(paper_items())
    assert sup.current_seq == 0
    assert not sup.set_current(3)


def test_set_current_during_a_mission_goes_there_at_once():
    """DO_SET_MISSION_CURRENT mid-mission (PX4 behaviour): brake, then fly the chosen item."""
    sup, kin = armed_in_air()
    sup.set_plan(paper_items())
    sup.start_mission(kin.t, kin.state())
    kin.run(20.0)                                   # in the first helix
    last = kin.refs[-1][1]
    assert sup.set_current(2, kin.t, kin.state())
    assert sup.mode == Mode.MISSION and sup.current_seq == 2
    n0 = len(kin.refs)
    kin.run(80.0)
    flown = [r for _, r in kin.refs[n0:]]
    assert math.dist(flown[0].p, last.p) < 0.01 and math.dist(flown[0].v, last.v) < 0.02   # no jump
    assert 2 in kin.events("reached") and 1 not in kin.events("reached")
    assert sup.mission_done


def test_a_mission_below_the_ground_is_refused_at_its_start_naming_the_item():
    """The ground is home's altitude (z = 0 here): the whole planned path is sampled at the start."""
    def start(p, items):
        sup = make_supervisor()
        kin = Kinematic(sup, p=p)
        kin.step()
        assert sup.arm(kin.t, kin.state())[0] == Result.ACCEPTED
        sup.set_plan(items)
        return sup, sup.start_mission(kin.t, kin.state())

    sup, (res, why) = start((0.0, 0.0, -0.3), paper_items())      # the first helix (r 0.5 m) dips 0.5 m below its start
    assert res == Result.DENIED and why.startswith("mission: item 0 goes below the ground") and "down to 0.20 m under" in why, why
    assert sup.mode == Mode.HOLD and not sup.mission_done
    wp = [local(0, mi.MAV_CMD_NAV_WAYPOINT, 1.0, 0.0, -2.0), local(1, mi.MAV_CMD_NAV_WAYPOINT, 2.0, 0.0, 0.5)]
    res, why = start((0.0, 0.0, -2.0), wp)[1]
    assert res == Result.DENIED and why.startswith("mission: item 1 goes below the ground") and "down to 0.50 m under" in why, why
    assert start((0.0, 0.0, -2.0), paper_items())[1] == (Result.ACCEPTED, "mission started")
    assert start((0.0, 0.0, 0.0), ground_items())[1] == (Result.ACCEPTED, "mission started")   # take-off, land
