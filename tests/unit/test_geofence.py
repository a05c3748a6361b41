"""The geofence: geometry (guidance/geofence.py), FENCE plans (link/fence_encoding.py), and what the
Supervisor does on a breach."""
import dataclasses
import math

import pytest

from quav_autopilot.estimation.state import VehicleState
from quav_autopilot.guidance import LineItem, Mission
from quav_autopilot.guidance.geofence import Geofence, Zone
from quav_autopilot.link import mission_items as mi
from quav_autopilot.link.fence_encoding import check_fence, fence_from_items
from quav_wire.geodesy import global_from_ned
from quav_autopilot.link.mission_items import MissionItem
from quav_autopilot.runtime.supervisor import Landed, Mode, Result, Supervisor, SupervisorConfig

HOME_LL = (47.397742, 8.545594)
SQUARE = ((-5.0, -5.0), (-5.0, 5.0), (5.0, 5.0), (5.0, -5.0))
U_SHAPE = ((0.0, 0.0), (0.0, 6.0), (6.0, 6.0), (6.0, 4.0), (2.0, 4.0), (2.0, 2.0), (6.0, 2.0), (6.0, 0.0))


# --- geometry -----------------------------------------------------------------------------------------

def test_polygons_convex_and_concave_and_circles():
    sq = Zone(True, SQUARE)
    assert sq.contains(0.0, 0.0) and sq.contains(4.9, -4.9) and not sq.contains(5.1, 0.0)
    u = Zone(True, U_SHAPE)                     # the notch (north 2..6, east 2..4) is outside
    assert u.contains(1.0, 3.0) and u.contains(4.0, 1.0) and u.contains(4.0, 5.0)
    assert not u.contains(4.0, 3.0) and not u.contains(7.0, 3.0)
    c = Zone(False, center=(1.0, 1.0), radius=2.0)
    assert c.contains(2.0, 2.0) and not c.contains(3.5, 1.0)


def test_union_of_inclusions_minus_exclusions_and_the_limits():
    f = Geofence((Zone(True, SQUARE), Zone(True, center=(10.0, 0.0), radius=3.0),
                  Zone(False, center=(0.0, 0.0), radius=1.0)))
    home = (0.0, 0.0, 0.0)
    assert f.breach((3.0, 3.0, -2.0), home) is None
    assert f.breach((11.0, 1.0, -2.0), home) is None                # in the second inclusion
    assert f.breach((6.0, 3.0, -2.0), home) == "outside every inclusion zone"
    assert "exclusion circle" in f.breach((0.5, 0.0, -2.0), home)
    assert "from home" in f.breach((3.0, 3.0, -2.0), home, max_horizontal=4.0)
    assert "above home" in f.breach((3.0, 3.0, -6.0), home, max_vertical=5.0)
    assert Geofence().breach((1e6, 0.0, -1e4), home) is None and not Geofence().active()
    assert Geofence().active(max_vertical=10.0)


# --- FENCE plans ----------------------------------------------------------------------------------------

def vertex(seq, n, e, count, inclusion=True):
    lat, lon = global_from_ned(n, e, HOME_LL)
    cmd = mi.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION if inclusion else mi.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
    return MissionItem(seq, mi.MAV_FRAME_GLOBAL_INT, cmd, param1=float(count), x=round(lat * 1e7),
                       y=round(lon * 1e7), mission_type=mi.MAV_MISSION_TYPE_FENCE)


def circle(seq, n, e, r, inclusion=True, frame=mi.MAV_FRAME_GLOBAL_INT):
    cmd = mi.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION if inclusion else mi.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
    if frame == 1:
        return MissionItem.from_float(seq, frame, cmd, n, e, param1=r, mission_type=mi.MAV_MISSION_TYPE_FENCE)
    lat, lon = global_from_ned(n, e, HOME_LL)
    return MissionItem(seq, frame, cmd, param1=r, x=round(lat * 1e7), y=round(lon * 1e7),
                       mission_type=mi.MAV_MISSION_TYPE_FENCE)


def test_a_plan_of_polygons_and_circles_maps_to_local_ned():
    items = [vertex(i, n, e, 4) for i, (n, e) in enumerate(SQUARE)]
    items += [circle(4, 1.0, 1.0, 0.5, inclusion=False), circle(5, 20.0, 0.0, 2.0, frame=1),
              MissionItem(6, mi.MAV_FRAME_GLOBAL_INT, mi.MAV_CMD_NAV_FENCE_RETURN_POINT,
                          x=round(HOME_LL[0] * 1e7), y=round(HOME_LL[1] * 1e7), mission_type=1)]
    f = fence_from_items(items, HOME_LL)
    assert [z.inclusion for z in f.zones] == [True, False, True]
    # degE7 resolution: ~1 cm
    assert [v for v in f.zones[0].vertices] == [pytest.approx(v, abs=0.02) for v in SQUARE]
    assert f.zones[1].center == pytest.approx((1.0, 1.0), abs=0.02) and f.zones[1].radius == 0.5
    assert f.zones[2].center == pytest.approx((20.0, 0.0))
    assert check_fence(items, HOME_LL) is None


@pytest.mark.parametrize("items, result, words", [
    ([vertex(0, 0, 0, 2), vertex(1, 1, 1, 2)], mi.MAV_MISSION_INVALID_PARAM1, "vertex count"),
    ([vertex(0, 0, 0, 4), vertex(1, 1, 1, 4), vertex(2, 1, 0, 4)], mi.MAV_MISSION_INVALID_SEQUENCE, "consecutive"),
    ([vertex(0, 0, 0, 3), vertex(1, 1, 1, 3), vertex(2, 1, 0, 3, inclusion=False)],
     mi.MAV_MISSION_INVALID_SEQUENCE, "same kind"),
    ([circle(0, 0, 0, 0.0)], mi.MAV_MISSION_INVALID_PARAM1, "radius"),
    ([circle(0, 0, 0, math.nan)], mi.MAV_MISSION_INVALID_PARAM1, "radius"),
    ([MissionItem(0, 2, mi.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, param1=3.0, mission_type=1)],
     mi.MAV_MISSION_UNSUPPORTED_FRAME, "frame 2"),
    ([MissionItem(0, 5, mi.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, param1=3.0, x=95 * 10 ** 7, mission_type=1)],
     mi.MAV_MISSION_INVALID_PARAM5_X, "out of range"),
    ([MissionItem(0, 5, mi.MAV_CMD_NAV_WAYPOINT, mission_type=1)], mi.MAV_MISSION_UNSUPPORTED, "not a fence"),
])
def test_bad_plans_are_refused_naming_the_item(items, result, words):
    got = check_fence(items, HOME_LL)
    assert got is not None and got[0] == result and words in got[1] and "fence item 0" in got[1], got


# --- the Supervisor ----------------------------------------------------------------------------------------

def line_builder(items, start, yaw):
    return Mission(tuple(start), [LineItem(duration=20.0, to=it.position()) for it in items], yaw)


def state(t, p, v=(0.0, 0.0, 0.0)):
    return VehicleState(t, tuple(p), tuple(v), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def fly_out(action, fence=Geofence((Zone(True, SQUARE),)), **cfg):
    """Armed, flying a 20 s line north to 10 m (peak 1.1 m/s), the fence set once it flies; the state
    follows the reference.
    (sup, texts, (time, mode) at the breach, last state)."""
    sup = Supervisor(SupervisorConfig(fence_action=action), line_builder)
    s = state(0.0, (0.0, 0.0, -2.0))
    sup.observe(s)
    assert sup.arm(0.0, s)[0] == Result.ACCEPTED
    sup.set_plan([MissionItem.from_float(0, mi.MAV_FRAME_LOCAL_NED, mi.MAV_CMD_NAV_WAYPOINT, 10.0, 0.0, -2.0)])
    assert sup.start_mission(0.0, s, 0)[0] == Result.ACCEPTED
    # the fence comes after the start (a mission leaving it would not start: the last test)
    sup.set_fence(fence)
    sup.cfg = dataclasses.replace(sup.cfg, **cfg)
    breach = None
    t = 0.0
    while t < 25.0 and sup.armed:
        t = round(t + 0.01, 6)
        ref = sup.reference(t, s)
        s = state(t, ref.p if ref is not None else s.p, ref.v if ref is not None else (0.0, 0.0, 0.0))
        sup.observe(s)
        if breach is None and sup.fence_breach is not None:
            breach = (t, sup.mode)
    return sup, [e.value for e in sup.events if e.kind == "text"], breach, s


def test_a_breach_holds_by_default_and_says_so_once():
    sup, texts, breach, s = fly_out(2)
    assert breach is not None and sup.mode == Mode.HOLD
    assert texts.count("geofence breached: outside every inclusion zone") == 1
    # braked to rest past the edge (the reference brakes continuously), not back inside by itself
    assert 5.0 < s.p[0] < 7.0 and sup.fence_breach is not None
    fence_events = [e for e in sup.events if e.kind == "fence"]
    assert len(fence_events) == 1


@pytest.mark.parametrize("action, mode", [(3, Mode.RTL), (5, Mode.LAND), (1, Mode.MISSION), (0, Mode.MISSION)])
def test_the_action_is_the_parameters(action, mode):
    sup, texts, breach, _ = fly_out(action)
    assert breach is not None and breach[1] == mode
    said = any("geofence breached" in t for t in texts)
    assert said == (action != 0)


def test_terminate_stops_the_motors_and_a_distance_limit_alone_works():
    sup, texts, breach, _ = fly_out(4, fence=Geofence(), fence_max_hor=3.0)
    assert breach is not None and not sup.armed
    assert "geofence: flight termination, motors off" in texts and any("from home" in t for t in texts)


def test_arming_outside_is_refused_and_coming_back_inside_clears_the_breach():
    sup = Supervisor(SupervisorConfig(), line_builder)
    sup.set_fence(Geofence((Zone(True, SQUARE),)))
    s = state(0.0, (8.0, 0.0, 0.0))
    sup.observe(s)
    result, why = sup.arm(0.0, s)
    assert result == Result.DENIED and why == "pre-arm: geofence: outside every inclusion zone"
    assert sup.fence_breach is not None and sup.landed == Landed.ON_GROUND
    s = state(1.0, (0.0, 0.0, 0.0))
    sup.observe(s)
    assert sup.fence_breach is None and "geofence: back inside" in [e.value for e in sup.events if e.kind == "text"]
    assert sup.arm(1.0, s)[0] == Result.ACCEPTED


def test_a_mission_that_would_leave_the_fence_is_refused_at_its_start():
    sup = Supervisor(SupervisorConfig(), line_builder)
    sup.set_fence(Geofence((Zone(True, SQUARE),)))
    s = state(0.0, (0.0, 0.0, -2.0))
    sup.observe(s)
    assert sup.arm(0.0, s)[0] == Result.ACCEPTED
    wp = lambda seq, n: MissionItem.from_float(seq, mi.MAV_FRAME_LOCAL_NED, mi.MAV_CMD_NAV_WAYPOINT, n, 0.0, -2.0)  # noqa: E731
    sup.set_plan([wp(0, 3.0), wp(1, 10.0)])
    result, why = sup.start_mission(0.0, s, 0)
    assert result == Result.DENIED and why.startswith("mission: item 1 leaves the geofence"), why
    assert "outside every inclusion zone" in why and sup.mode == Mode.HOLD
    sup.set_plan([wp(0, 3.0), wp(1, -4.0)])
    assert sup.start_mission(0.0, s, 0) == (Result.ACCEPTED, "mission started")
    # from outside (in breach): a plan back in is flown, one that stays out is not
    s = state(1.0, (8.0, 0.0, -2.0))
    sup.observe(s)
    sup.hold(1.0, s)
    sup.set_plan([wp(0, 2.0)])
    assert sup.start_mission(1.0, s, 0) == (Result.ACCEPTED, "mission started")
    sup.set_plan([wp(0, 9.0)])
    assert sup.start_mission(1.0, s, 0) == (Result.DENIED, "mission: the whole plan is outside the geofence")
