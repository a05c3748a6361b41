"""Mission encoding (wire items <-> guidance), the quav.xml dialect and the mission files."""
import json
import math
import os
import random
import shutil
import xml.etree.ElementTree as ET
from dataclasses import astuple, replace
from importlib import resources
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

import pytest
from pymavlink.dialects.v20 import common as mavlink

from gcs_tools import mission_files as mf
from quav_config import ConfigError
from quav_autopilot.guidance import (HelixItem, HoldItem, LineItem, Mission, mission_from_dict,
                                     paper_mission)
from quav_autopilot.link import mission_encoding as me
from quav_autopilot.link import mission_items as mi
from quav_autopilot.link.mission_items import MissionItem, MissionItemError
from quav_autopilot.link.mission_protocol import MissionServer
from quav_wire import geodesy

NAN = math.nan
HELIX, LINE = me.MAV_CMD_QUAV_HELIX, me.MAV_CMD_QUAV_LINE
LOCAL, MISSION_FRAME = mi.MAV_FRAME_LOCAL_NED, mi.MAV_FRAME_MISSION
GREL_INT = mi.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
HOME = (47.3977419, 8.5455938)


# ---- helpers ----------------------------------------------------------------------------------

def same(a, b):
    """Equality with NaN == NaN (dataclass equality says NaN != NaN)."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def same_items(xs, ys):
    assert len(xs) == len(ys)
    for x, y in zip(xs, ys):
        tx, ty = astuple(x), astuple(y)
        assert all(same(a, b) for a, b in zip(tx, ty)), (x, y)
        assert all(type(a) is type(b) for a, b in zip(tx, ty)), (x, y)  # ints stay ints
    return True


def max_sample_error(m1, m2, n=12000, segments=True):
    """Largest difference in p, v, a, j, yaw and its rates at n times spread over both missions
    (and a little before and after); the item index in force must agree too."""
    t_end = max(m1.duration, m2.duration) + 2.0
    worst = 0.0
    for k in range(n + 1):
        t = -1.0 + (t_end + 1.0) * k / n
        a, b = m1.sample(t), m2.sample(t)
        for u, v in ((a.p, b.p), (a.v, b.v), (a.a, b.a), (a.j, b.j)):
            worst = max(worst, max(abs(x - y) for x, y in zip(u, v)))
        worst = max(worst, abs(a.yaw - b.yaw), abs(a.yaw_rate - b.yaw_rate),
                    abs(a.yaw_acc - b.yaw_acc))
        if segments:
            assert a.segment == b.segment or min(
                abs(t - e) for e in (*m1.item_ends, *m2.item_ends)) < 1e-6, t
    return worst


def through_wire(items):
    """Pack each item as MISSION_ITEM_INT and decode it again (params/z become float32)."""
    mav = mavlink.MAVLink(None, 255, 230)
    out = []
    for it in items:
        buf = it.to_message(mav, 1, 1).pack(mav)
        out.append(MissionItem.from_message(mav.decode(bytearray(buf))))
    return out


@pytest.fixture(scope="module")
def paper():
    return paper_mission()


# ---- encodings of each command ----------------------------------------------------------------

def test_paper_mission_encodes_as_three_items(paper):
    items = me.items_from_mission(paper)
    assert [it.command for it in items] == [HELIX, LINE, HELIX]
    assert [it.seq for it in items] == [0, 1, 2]  # PX4 convention: seq 0 is the first item
    h1, line, h3 = items
    assert (h1.frame, h1.x, h1.y, h1.z) == (MISSION_FRAME, 1, 18849556, 1.5)
    assert (h1.param1, h1.param2, h1.param3, h1.param4) == (40.0, 15.0, math.pi / 4, 0.5)
    assert (line.frame, line.x, line.y, line.z) == (LOCAL, 25000, 10000, -3.0)
    assert (line.param1, line.param2, line.param3, line.param4) == (20.0, 10.0, -0.3491, 0.0)
    assert (h3.frame, h3.x, h3.y, h3.z) == (MISSION_FRAME, 3, 9424778, -1.5)
    assert (h3.param1, h3.param2, h3.param3, h3.param4) == (40.0, 25.0, 4.71238898038469, 0.75)
    assert all(type(it.x) is int and type(it.y) is int for it in items)


def test_helix_decodes_with_angle_in_microradians_and_nan_yaw_keeps():
    it = MissionItem(0, MISSION_FRAME, HELIX, param1=10.0, param2=2.0, param3=NAN, param4=0.25,
                     x=2, y=-3141593, z=0.5)
    m = me.mission_from_items([it], (1.0, 2.0, 3.0), 0.3)
    (g,) = m.items
    assert g == HelixItem("y", 0.5, 0.25, -3.141593, 10.0, 2.0, None)
    assert m.sample(11.0).yaw == 0.3 and m.duration == 12.0


def test_line_absolute_and_relative():
    rel = MissionItem(0, LOCAL, LINE, param1=4.0, param2=1.0, param3=1.0, param4=1.0,
                      x=10000, y=-5000, z=0.25)
    ab = MissionItem(1, LOCAL, LINE, param1=2.0, param3=NAN, x=-12345, y=0, z=-1.0)
    m = me.mission_from_items([rel, ab], (1.0, 2.0, -3.0), 0.5)
    assert m.items[0] == LineItem(4.0, delta=(1.0, -0.5, 0.25), hold=1.0, yaw=1.0)
    assert m.items[1] == LineItem(2.0, to=(-1.2345, 0.0, -1.0))
    assert m.sample(4.5).p == (2.0, 1.5, -2.75)  # relative to the segment start
    assert m.sample(10.0).p == (-1.2345, 0.0, -1.0) and m.sample(10.0).yaw == 1.0
    back = me.items_from_mission(m)
    same_items(back, [rel, ab])


def test_hold_is_loiter_time():
    items = me.items_from_mission(Mission((0.0, 0.0, -1.0), [HoldItem(7.5)]))
    assert items == [MissionItem(0, MISSION_FRAME, mi.MAV_CMD_NAV_LOITER_TIME, param1=7.5)]
    for frame in (MISSION_FRAME, LOCAL):
        it = MissionItem(0, frame, mi.MAV_CMD_NAV_LOITER_TIME, param1=3.0, param2=NAN, x=5, z=9.0)
        m = me.mission_from_items([it], (1.0, 1.0, -1.0), 0.2)
        assert m.items == (HoldItem(3.0),) and m.sample(2.0).p == (1.0, 1.0, -1.0)


def test_local_waypoint_duration_from_distance_and_cruise_speed():
    wp = MissionItem(0, LOCAL, mi.MAV_CMD_NAV_WAYPOINT, param1=2.0, param4=90.0,
                     x=30000, y=0, z=-2.0)
    m = me.mission_from_items([wp], (0.0, 0.0, -2.0), 0.0)
    (g,) = m.items
    assert g.kind == "waypoint" and g.to == (3.0, 0.0, -2.0) and g.hold == 2.0
    assert g.duration == pytest.approx(2.1875 * 3.0)
    assert g.yaw == pytest.approx(math.pi / 2)
    peak = max(math.hypot(*m.sample(k * 0.01).v) for k in range(700))
    assert peak == pytest.approx(1.0, rel=1e-4)  # the time law peaks at the cruise speed
    fast = me.mission_from_items([wp], (0.0, 0.0, -2.0), 0.0, cruise_speed=2.0)
    assert fast.items[0].duration == pytest.approx(2.1875 * 1.5)
    near = replace(wp, x=1000, param4=NAN)
    m2 = me.mission_from_items([near], (0.0, 0.0, -2.0), 0.7)
    assert m2.items[0].duration == 1.0 and m2.items[0].yaw is None  # minimum 1 s; NaN keeps


def test_global_waypoint_is_projected_about_home():
    lat, lon = geodesy.global_from_ned(10.0, -5.0, HOME)
    assert me.ned_from_global(lat, lon, HOME) == pytest.approx((10.0, -5.0), abs=1e-6)
    wp = MissionItem(0, GREL_INT, mi.MAV_CMD_NAV_WAYPOINT, param4=NAN,
                     x=round(lat * 1e7), y=round(lon * 1e7), z=3.0)
    m = me.mission_from_items([wp], (0.0, 0.0, 0.0), 0.0, home=HOME)
    assert m.items[0].to == pytest.approx((10.0, -5.0, -3.0), abs=0.012)  # degE7 ~ 1.1 cm
    assert m.items[0].duration == pytest.approx(2.1875 * math.dist((0, 0, 0), m.items[0].to))
    legacy = replace(wp, frame=mi.MAV_FRAME_GLOBAL_RELATIVE_ALT)
    assert me.mission_from_items([legacy], (0, 0, 0), 0, home=HOME).items == m.items
    with pytest.raises(MissionItemError, match="home"):
        me.mission_from_items([wp], (0.0, 0.0, 0.0), 0.0)


def test_waypoint_yaw_is_a_heading_reached_the_shortest_way():
    line = MissionItem(0, LOCAL, LINE, param1=5.0, param3=3 * math.pi / 2, x=0, y=0, z=-2.0)
    wp = MissionItem(1, LOCAL, mi.MAV_CMD_NAV_WAYPOINT, param4=0.0, x=10000, y=0, z=-2.0)
    m = me.mission_from_items([line, wp], (0.0, 0.0, -2.0), 0.0)
    assert m.items[1].yaw == pytest.approx(2 * math.pi)  # +90 deg, not -270 deg


def test_takeoff_and_land_are_vertical_tagged_lines():
    tk_local = MissionItem(0, LOCAL, mi.MAV_CMD_NAV_TAKEOFF, param4=NAN, z=-2.0)
    tk_global = MissionItem(0, GREL_INT, mi.MAV_CMD_NAV_TAKEOFF, param4=NAN,
                            x=473977419, y=85455938, z=2.0)
    for tk in (tk_local, tk_global):
        m = me.mission_from_items([tk], (1.0, 2.0, 0.0), 0.1, home=HOME)
        (g,) = m.items
        assert g.kind == "takeoff" and g.to == (1.0, 2.0, -2.0) and g.yaw is None
        assert g.duration == pytest.approx(2.1875 * 2.0 / 0.5)
    slow = me.mission_from_items([tk_local], (0.0, 0.0, 0.0), climb_speed=0.25)
    assert slow.items[0].duration == pytest.approx(17.5)
    land = MissionItem(1, LOCAL, mi.MAV_CMD_NAV_LAND, param4=NAN)
    m = me.mission_from_items([land], (4.0, 1.0, -4.5), 0.0)
    assert m.items[0] == LineItem(2.1875 * 4.5 / 0.5, to=(4.0, 1.0, 0.0), kind="land")
    m = me.mission_from_items([land], (4.0, 1.0, -4.5), 0.0, descent_speed=1.0)
    assert m.items[0].duration == pytest.approx(2.1875 * 4.5)
    with pytest.raises(ValueError, match="climb_speed"):
        me.mission_from_items([tk_local], (0, 0, 0), climb_speed=0.0)


def test_one_guidance_item_per_wire_item():
    items = mf.ground_items()
    m = me.mission_from_items(items, mf.ground_start(), 0.0)
    assert len(m.items) == len(items) == 5
    assert [getattr(g, "kind", "") for g in m.items] == ["takeoff", "helix", "line", "helix",
                                                        "land"]
    for seq, t0 in enumerate(m.item_starts):
        assert m.sample(t0 + 1e-3).segment == seq


# ---- round trips ------------------------------------------------------------------------------

def test_paper_round_trip_through_items(paper):
    m = me.mission_from_items(me.items_from_mission(paper), paper.start, paper.start_yaw)
    assert m.duration == paper.duration == 150.0
    assert max_sample_error(paper, m) < 1e-6


def test_paper_round_trip_through_the_float32_wire(paper):
    items = through_wire(me.items_from_mission(paper))
    assert items[0].param3 != math.pi / 4  # really float32 now
    m = me.mission_from_items(items, paper.start, paper.start_yaw)
    assert max_sample_error(paper, m) < 1e-6


def test_paper_round_trip_through_wpl_text(paper):
    items = me.items_from_mission(paper)
    text = mf.items_to_wpl(items)
    assert text.splitlines()[0] == "QGC WPL 110"
    assert all(len(line.split("\t")) == 12 for line in text.splitlines()[1:])
    back = mf.wpl_to_items(text)
    same_items(back, items)
    m = me.mission_from_items(back, paper.start, paper.start_yaw)
    assert max_sample_error(paper, m) < 1e-6


def test_paper_round_trip_through_json(paper):
    items = me.items_from_mission(paper)
    text = mf.items_to_json(items)
    data = json.loads(text)
    assert data[0] == {"command": "helix", "axis": "x", "advance": 1.5, "radius": 0.5,
                       "angle": 18.849556, "duration": 40.0, "hold": 15.0,
                       "yaw": 0.7853981633974483}
    assert data[1]["command"] == "line" and data[1]["to"] == [2.5, 1.0, -3.0]
    back = mf.json_to_items(text)
    same_items(back, items)
    assert max_sample_error(paper, me.mission_from_items(back, paper.start, paper.start_yaw)) \
        < 1e-6


def test_ground_variant_round_trips_through_both_formats():
    items = mf.ground_items()
    assert [it.command for it in items] == [mi.MAV_CMD_NAV_TAKEOFF, HELIX, LINE, HELIX,
                                            mi.MAV_CMD_NAV_LAND]
    same_items(mf.wpl_to_items(mf.items_to_wpl(items)), items)
    same_items(mf.json_to_items(mf.items_to_json(items)), items)
    m = mf.ground_mission()
    assert m.sample(0.0).p == (0.0, 0.0, 0.0)
    assert m.sample(m.duration).p == pytest.approx((4.0, 1.0, 0.0), abs=1e-6)  # angle in urad
    paper = paper_mission()
    t0 = m.item_starts[1]
    for t in (0.0, 13.7, 60.0, 100.0, 149.9):
        a, b = m.sample(t0 + t), paper.sample(t)
        assert max(abs(x - y) for x, y in zip(a.p, b.p)) < 1e-6


def test_mixed_mission_round_trips_through_items():
    m = Mission((0.0, 0.0, 0.0), [
        LineItem(8.75, to=(0.0, 0.0, -2.0), hold=1.5, yaw=0.5, kind="takeoff"),
        HoldItem(2.0),
        LineItem(3.0, delta=(1.0, -1.0, 0.5), yaw=-0.25),
        LineItem(4.0, to=(2.0, 2.0, -3.0), kind="waypoint"),
        HelixItem((0.0, 0.0, -1.0), 1.0, 0.5, 4.0, 6.0, hold=1.0, centre_dir=(1.0, 0.0, 0.0)),
        HelixItem("y", 0.3, 0.2, -2.0, 5.0, centre_dir=(0.0, 0.0, 2.0)),
        LineItem(2.1875 * 2 * 3.0 + 0.0, delta=(0.0, 0.0, 0.0), yaw=1.0),
    ], start_yaw=0.1)
    items = me.items_from_mission(m)
    assert [it.command for it in items] == [
        mi.MAV_CMD_NAV_TAKEOFF, mi.MAV_CMD_NAV_LOITER_TIME, mi.MAV_CMD_NAV_LOITER_TIME, LINE,
        LINE, HELIX, HELIX, LINE]
    assert items[0].param4 == pytest.approx(math.degrees(0.5)) and items[0].z == -2.0
    assert items[5].x == 3 and items[5].y == -4000000 and items[5].z == -1.0  # axis -z
    back = me.mission_from_items(items, m.start, m.start_yaw)
    assert back.items[0].kind == "takeoff" and back.items[0].duration == pytest.approx(8.75)
    assert max_sample_error(m, back, segments=False) < 1e-9  # the takeoff hold is an item


# ---- MAVProxy wp load -------------------------------------------------------------------------

def mavproxy_wp_load(path):
    """What MAVProxy's `wp load` uploads: pymavlink's loader, then MAVProxy's
    wp_to_mission_item_int (x/y * 1e7 and int() for hasLocation commands, else int())."""
    from pymavlink import mavutil, mavwp

    loader = mavwp.MAVWPLoader(1, 1)
    loader.load(str(path))
    cmds = mavutil.mavlink.enums["MAV_CMD"]
    out = []
    for i in range(loader.count()):
        wp = loader.wp(i)
        has_location = getattr(cmds[wp.command], "has_location", True) if wp.command in cmds \
            else False
        if has_location:
            x, y = int(wp.x * 1.0e7), int(wp.y * 1.0e7)
        else:
            x, y = int(wp.x), int(wp.y)
        out.append(mavutil.mavlink.MAVLink_mission_item_int_message(
            wp.target_system, wp.target_component, wp.seq, wp.frame, wp.command, wp.current,
            wp.autocontinue, wp.param1, wp.param2, wp.param3, wp.param4, x, y, wp.z,
            wp.mission_type))
    return out


def packed(msg):
    return bytes(msg.pack(mavlink.MAVLink(None, 255, 230)))  # fresh encoder: same header


def random_global_items(n=200, seed=7):
    rng = random.Random(seed)
    items = []
    for i in range(n):
        lat, lon = rng.randint(-900000000, 900000000), rng.randint(-1800000000, 1800000000)
        if i % 3 == 0:
            lat, lon = 473977419 + rng.randint(-99999, 99999), 85455938 + rng.randint(-9, 9)
        items.append(MissionItem(0, GREL_INT, mi.MAV_CMD_NAV_WAYPOINT, param1=rng.random(),
                                 param4=NAN if i % 2 else rng.uniform(-180, 180), x=lat, y=lon,
                                 z=rng.uniform(1.0, 50.0)))
    return items


def test_location_commands_match_pymavlink_has_location():
    cmds = mavlink.enums["MAV_CMD"]
    for cmd in me.SUPPORTED_COMMANDS:
        assert bool(cmds[cmd].has_location) == (cmd in mf.LOCATION_COMMANDS), cmd


def test_wpl_numbers_survive_mavproxy_truncation_exactly(tmp_path, paper):
    items = [*mf.ground_items()[:1], *me.items_from_mission(paper),
             MissionItem(0, LOCAL, mi.MAV_CMD_NAV_WAYPOINT, param4=NAN, x=-25001, y=7, z=-1.5),
             MissionItem(0, LOCAL, LINE, param1=1.0, param4=1.0, x=-123457, y=99999, z=-0.1),
             MissionItem(0, MISSION_FRAME, HELIX, param1=3.0, param3=NAN, param4=1.0, x=2,
                         y=-2147483648, z=0.0),
             *random_global_items(), mf.ground_items()[-1]]
    items = [it.renumbered(i) for i, it in enumerate(items)]
    path = tmp_path / "mission.txt"
    mf.write_mission_file(path, items)
    uploaded = mavproxy_wp_load(path)
    assert len(uploaded) == len(items)  # every line, line 0 included
    mav = mavlink.MAVLink(None, 255, 230)
    for ours, theirs in zip(items, uploaded):
        assert packed(theirs) == packed(ours.to_message(mav, 1, 1)), ours
    # and the plain-integer columns really are what int(float(x)) sees
    for line in path.read_text().splitlines()[1:]:
        cols = line.split("\t")
        if int(cols[3]) in (HELIX, LINE):
            assert str(int(float(cols[8]))) == cols[8] and str(int(float(cols[9]))) == cols[9]


def test_wpl_reader_reads_what_mavproxy_uploads_from_hand_written_files(tmp_path):
    lines = ["QGC WPL 110"]
    rng = random.Random(3)
    for i in range(300):
        lat, lon = rng.uniform(-89.9, 89.9), rng.uniform(-179.9, 179.9)
        lines.append(f"{i}\t0\t3\t16\t0\t0\t0\t0\t{lat:.7f}\t{lon:.7f}\t10\t1")
    lines.append("300\t0\t1\t31011\t5\t0\tnan\t1\t-2500\t0\t0.5\t1")
    path = tmp_path / "hand.txt"
    path.write_text("\n".join(lines) + "\n")
    ours = mf.read_mission_file(path)
    mav = mavlink.MAVLink(None, 255, 230)
    for it, theirs in zip(ours, mavproxy_wp_load(path), strict=True):
        assert packed(it.to_message(mav, 1, 1)) == packed(theirs)


def test_naive_degree_text_would_be_truncated_wrongly():
    # the nudge in location_text matters: some degE7 values do not survive x/1e7*1e7 + int()
    bad = [v for v in range(473977000, 473978000) if int((v / 1e7) * 1e7) != v]
    assert bad
    assert all(int(float(mf.location_text(v)) * 1e7) == v for v in bad)
    assert all(round(float(mf.location_text(v)) * 1e7) == v for v in bad)


# ---- validation -------------------------------------------------------------------------------

def helix(**kw):
    base = dict(seq=0, frame=MISSION_FRAME, command=HELIX, param1=40.0, param2=15.0,
                param3=0.5, param4=0.5, x=1, y=18849556, z=1.5)
    return MissionItem(**{**base, **kw})


def line(**kw):
    base = dict(seq=0, frame=LOCAL, command=LINE, param1=20.0, param2=10.0, param3=NAN,
                param4=0.0, x=25000, y=10000, z=-3.0)
    return MissionItem(**{**base, **kw})


def wp(**kw):
    base = dict(seq=0, frame=GREL_INT, command=mi.MAV_CMD_NAV_WAYPOINT, param1=0.0,
                param4=NAN, x=473977419, y=85455938, z=10.0)
    return MissionItem(**{**base, **kw})


def hold(**kw):
    return MissionItem(**{**dict(seq=0, frame=MISSION_FRAME, command=19, param1=5.0), **kw})


def takeoff(**kw):
    return MissionItem(**{**dict(seq=0, frame=LOCAL, command=22, param4=NAN, z=-2.0), **kw})


def land(**kw):
    return MissionItem(**{**dict(seq=0, frame=LOCAL, command=21, param4=NAN), **kw})


R = mi
GOOD = [helix(), helix(param3=NAN, param4=0.0, x=3, y=-5, z=0.0), line(), line(param4=1.0),
        wp(), wp(frame=LOCAL, x=-30000, y=5, z=-2.0), wp(frame=mi.MAV_FRAME_GLOBAL_RELATIVE_ALT),
        hold(), hold(frame=LOCAL, param2=NAN), takeoff(), takeoff(frame=GREL_INT, z=2.0),
        land(), land(frame=GREL_INT, x=473977419, y=85455938), land(frame=MISSION_FRAME)]


@pytest.mark.parametrize("item", GOOD)
def test_validate_item_accepts(item):
    assert me.validate_item(item) == R.MAV_MISSION_ACCEPTED


@pytest.mark.parametrize("item, result", [
    (helix(command=178), R.MAV_MISSION_UNSUPPORTED),          # DO_CHANGE_SPEED
    (helix(command=31012), R.MAV_MISSION_UNSUPPORTED),        # USER_3
    (helix(command=mi.MAV_CMD_NAV_LOITER_UNLIM), R.MAV_MISSION_UNSUPPORTED),
    (helix(frame=LOCAL), R.MAV_MISSION_UNSUPPORTED_FRAME),
    (line(frame=MISSION_FRAME), R.MAV_MISSION_UNSUPPORTED_FRAME),
    (line(frame=GREL_INT), R.MAV_MISSION_UNSUPPORTED_FRAME),
    (wp(frame=mi.MAV_FRAME_GLOBAL_INT), R.MAV_MISSION_UNSUPPORTED_FRAME),
    (wp(frame=MISSION_FRAME), R.MAV_MISSION_UNSUPPORTED_FRAME),
    (hold(frame=GREL_INT), R.MAV_MISSION_UNSUPPORTED_FRAME),
    (takeoff(frame=MISSION_FRAME), R.MAV_MISSION_UNSUPPORTED_FRAME),
    (helix(param1=0.0), R.MAV_MISSION_INVALID_PARAM1),
    (helix(param1=-40.0), R.MAV_MISSION_INVALID_PARAM1),
    (helix(param1=NAN), R.MAV_MISSION_INVALID_PARAM1),
    (helix(param2=-1.0), R.MAV_MISSION_INVALID_PARAM2),
    (helix(param2=NAN), R.MAV_MISSION_INVALID_PARAM2),
    (helix(param3=math.inf), R.MAV_MISSION_INVALID_PARAM3),
    (helix(param4=-0.5), R.MAV_MISSION_INVALID_PARAM4),
    (helix(param4=NAN), R.MAV_MISSION_INVALID_PARAM4),
    (helix(x=0), R.MAV_MISSION_INVALID_PARAM5_X),
    (helix(x=4), R.MAV_MISSION_INVALID_PARAM5_X),
    (helix(y=2**31), R.MAV_MISSION_INVALID_PARAM6_Y),
    (helix(z=NAN), R.MAV_MISSION_INVALID_PARAM7),
    (line(param1=0.0), R.MAV_MISSION_INVALID_PARAM1),
    (line(param1=-1.0), R.MAV_MISSION_INVALID_PARAM1),
    (line(param2=-0.1), R.MAV_MISSION_INVALID_PARAM2),
    (line(param3=-math.inf), R.MAV_MISSION_INVALID_PARAM3),
    (line(param4=0.5), R.MAV_MISSION_INVALID_PARAM4),
    (line(param4=NAN), R.MAV_MISSION_INVALID_PARAM4),
    (line(z=math.inf), R.MAV_MISSION_INVALID_PARAM7),
    (hold(param1=0.0), R.MAV_MISSION_INVALID_PARAM1),
    (hold(param1=NAN), R.MAV_MISSION_INVALID_PARAM1),
    (hold(param3=math.inf), R.MAV_MISSION_INVALID_PARAM3),
    (wp(param1=-1.0), R.MAV_MISSION_INVALID_PARAM1),
    (wp(param4=math.inf), R.MAV_MISSION_INVALID_PARAM4),
    (wp(x=910000000), R.MAV_MISSION_INVALID_PARAM5_X),
    (wp(y=-1800000001), R.MAV_MISSION_INVALID_PARAM6_Y),
    (wp(z=NAN), R.MAV_MISSION_INVALID_PARAM7),
    (takeoff(z=2.0), R.MAV_MISSION_INVALID_PARAM7),             # LOCAL_NED: +2 is below home
    (takeoff(frame=GREL_INT, z=-1.0), R.MAV_MISSION_INVALID_PARAM7),
    (takeoff(z=NAN), R.MAV_MISSION_INVALID_PARAM7),
    (takeoff(param4=math.inf), R.MAV_MISSION_INVALID_PARAM4),
    (land(param4=-math.inf), R.MAV_MISSION_INVALID_PARAM4),
    (helix(current=2), R.MAV_MISSION_INVALID),
    (line(autocontinue=3), R.MAV_MISSION_INVALID),
])
def test_validate_item_refuses(item, result):
    assert me.validate_item(item) == result
    problem = me.check_item(item)
    assert problem.result == result and problem.text


def test_check_item_names_the_field():
    p = me.check_item(helix(param4=-0.5))
    assert p.field == "param4 (radius)" and "radius" in p.text and "-0.5" in p.text
    assert me.check_item(helix(x=7)).field == "x (axis)"


def test_fence_items_go_to_the_default_validator():
    vertex = MissionItem(0, mi.MAV_FRAME_GLOBAL_INT, mi.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                         param1=4.0, x=1, y=2, mission_type=mi.MAV_MISSION_TYPE_FENCE)
    assert me.validate_item(vertex) == R.MAV_MISSION_ACCEPTED
    assert me.validate_item(replace(vertex, command=HELIX)) == R.MAV_MISSION_UNSUPPORTED
    assert me.server_validate_plan(mi.MAV_MISSION_TYPE_FENCE, (vertex,)) == R.MAV_MISSION_ACCEPTED


def test_validate_plan():
    ground = mf.ground_items()
    assert me.validate_plan([]) == R.MAV_MISSION_ACCEPTED
    assert me.validate_plan(ground) == R.MAV_MISSION_ACCEPTED
    after_land = [*ground, hold(seq=5)]
    assert me.validate_plan(after_land) == R.MAV_MISSION_INVALID
    assert "never fly" in me.check_plan(after_land)[1]
    assert me.validate_plan([ground[0], ground[2].renumbered(2)]) == \
        R.MAV_MISSION_INVALID_SEQUENCE
    bad = [ground[0], replace(ground[1], param4=-1.0)]
    assert me.validate_plan(bad) == R.MAV_MISSION_INVALID_PARAM4
    assert "item 1" in me.check_plan(bad)[1]
    assert me.validate_plan(random_global_items(5)[:1]) == R.MAV_MISSION_ACCEPTED  # no home yet


def test_validators_plug_into_the_mission_server(paper):
    server = MissionServer(validate=me.validate_item, validate_plan=me.server_validate_plan)
    assert server.replace_plan(me.items_from_mission(paper)) == R.MAV_MISSION_ACCEPTED
    assert [it.command for it in server.plan()] == [HELIX, LINE, HELIX]
    assert server.replace_plan([helix(x=5)]) == R.MAV_MISSION_INVALID_PARAM5_X
    assert server.replace_plan([*mf.ground_items(), hold()]) == R.MAV_MISSION_INVALID
    assert len(server.plan()) == 3  # refused plans leave the stored one alone


# ---- refusals on the way out ------------------------------------------------------------------

def test_general_axis_helix_is_refused_with_a_clear_message():
    m = Mission((0.0, 0.0, 0.0), [
        HoldItem(1.0),
        HelixItem((1.0, 1.0, 0.0), 0.5, 0.3, 4.0, 3.0, centre_dir=(0.0, 0.0, 1.0)),
    ])
    with pytest.raises(ValueError) as info:
        me.items_from_mission(m)
    text = str(info.value)
    assert "item[1]" in text and "not encodable" in text and "(1.0, 1.0, 0.0)" in text
    shifted = Mission((0.0, 0.0, 0.0), [HelixItem("x", 0.5, 0.3, 4.0, 3.0,
                                                  centre_dir=(0.0, 0.0, 1.0))])
    with pytest.raises(ValueError, match=r"item\[0\].*centre_dir"):
        me.items_from_mission(shifted)


@pytest.mark.parametrize("item, words", [
    (LineItem(5.0, to=(1.0, 0.0, -2.0), kind="takeoff"), "vertical"),
    (LineItem(5.0, to=(0.0, 0.0, 1.0), kind="takeoff"), "above home"),
    (LineItem(5.0, to=(0.0, 0.0, -1.0), kind="land"), "ground"),
    (LineItem(5.0, to=(0.0, 0.0, 0.0), hold=1.0, kind="land"), "hold"),
    (LineItem(5.0, to=(0.0, 0.0, -2.0), yaw=4.0, kind="takeoff"), "half a turn"),
    (LineItem(5.0, to=(1e6, 0.0, -2.0)), "int32"),
    (HelixItem("z", 0.0, 1.0, 3000.0, 5.0), "int32"),
    (LineItem(5e-4, to=(1.0, 0.0, -2.0)), "duration"),
])
def test_unencodable_items_are_refused_naming_the_item(item, words):
    with pytest.raises(ValueError, match=r"item\[1\]") as info:
        me.items_from_mission(Mission((0.0, 0.0, -2.0), [HoldItem(1.0), item]))
    assert words in str(info.value)


def test_line_kind_round_trips_through_the_mission_file_form():
    m = Mission((0.0, 0.0, 0.0), [LineItem(8.75, to=(0.0, 0.0, -2.0), kind="takeoff"),
                                  LineItem(5.0, to=(0.0, 0.0, 0.0), kind="land")])
    d = m.to_dict()
    assert [it["kind"] for it in d["item"]] == ["takeoff", "land"]
    again = mission_from_dict(d)
    assert again.items == m.items and again.to_dict() == d
    with pytest.raises(ValueError, match="kind"):
        LineItem(1.0, to=(0.0, 0.0, 0.0), kind="spline")


# ---- dialect ----------------------------------------------------------------------------------

DIALECT = resources.files("quav_autopilot") / "data" / "quav.xml"
PYMAVLINK_XML = Path(mavlink.__file__).parent


def generate(tmp_path, xml_text, name):
    from pymavlink.generator import mavgen

    for dep in ("common.xml", "standard.xml", "minimal.xml"):
        shutil.copy(PYMAVLINK_XML / dep, tmp_path / dep)
    src = tmp_path / f"{name}.xml"
    src.write_text(xml_text)
    out = tmp_path / "gen"
    out.mkdir(exist_ok=True)
    opts = mavgen.Opts(str(out / f"{name}.py"), wire_protocol="2.0", language="Python3",
                       validate=True, strict_units=True)
    return mavgen.mavgen(opts, [str(src)]), out / f"{name}.py"


def test_dialect_xml_generates_and_documents_the_encoding(tmp_path):
    import importlib.util

    text = DIALECT.read_text()
    root = ET.fromstring(text)
    assert [e.text for e in root.findall("include")] == ["common.xml"]
    enums = {e.get("name"): e for e in root.iter("enum")}
    assert "MAV_CMD" not in enums  # never redefines common's commands
    ok, py = generate(tmp_path, text, "quav")
    assert ok is True and py.exists()
    spec = importlib.util.spec_from_file_location("quav_dialect_test", py)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    cmd = mod.enums["QUAV_MISSION_CMD"]
    assert mod.QUAV_MISSION_CMD_HELIX == mod.MAV_CMD_USER_1 == me.MAV_CMD_QUAV_HELIX == 31010
    assert mod.QUAV_MISSION_CMD_LINE == mod.MAV_CMD_USER_2 == me.MAV_CMD_QUAV_LINE == 31011
    assert set(cmd) - {max(cmd)} == set(me.SUPPORTED_COMMANDS)  # (+ the generated ENUM_END)
    assert "micro-radians" in cmd[31010].param[6] and "1e4" in cmd[31011].param[5]
    assert {k: mod.enums["QUAV_HELIX_AXIS"][k].name for k in me.AXIS_CODES} == {
        1: "QUAV_HELIX_AXIS_X", 2: "QUAV_HELIX_AXIS_Y", 3: "QUAV_HELIX_AXIS_Z"}
    assert mod.enums["MAV_CMD"][31010].has_location is False  # MAVProxy keeps x/y as integers
    for name, entries in mod.enums.items():  # no clash with common's names
        if name.startswith("QUAV_"):
            assert all(e.name.startswith("QUAV_") for e in entries.values())
            assert name not in mavlink.enums


def test_dialect_check_catches_a_redefined_command(tmp_path):
    text = DIALECT.read_text().replace("<enums>", '<enums><enum name="MAV_CMD"><entry '
                                       'value="31010" name="QUAV_DUP"><description>x'
                                       '</description></entry></enum>', 1)
    ok, _ = generate(tmp_path, text, "dup")
    assert ok is False


# ---- files: errors, export --------------------------------------------------------------------

def wpl_with(line_index, column, value):
    lines = mf.items_to_wpl(mf.paper_items()).splitlines()
    cols = lines[line_index].split("\t")
    cols[column] = value
    lines[line_index] = "\t".join(cols)
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("text, field, words", [
    (wpl_with(2, 4, "-20.0"), "line 3 (item 1).param1 (duration)", "duration"),
    (wpl_with(1, 8, "4"), "line 2 (item 0).x (axis)", "axis code"),
    (wpl_with(2, 8, "25000.5"), "line 3 (item 1).x", "whole number"),
    (wpl_with(3, 7, "nan"), "line 4 (item 2).param4 (radius)", "radius"),
    (wpl_with(2, 3, "31012"), "line 3 (item 1).command", "not supported"),
    (wpl_with(2, 2, "2"), "line 3 (item 1).frame", "needs frame"),
    (wpl_with(1, 5, "abc"), "line 2 (item 0).param2", "a number"),
    (wpl_with(1, 11, "1 2"), "line 2 (item 0)", "12 values"),
    ("QGC WPL 100\n", "line 1", "header"),
])
def test_wpl_errors_name_line_and_field(text, field, words):
    with pytest.raises(mf.MissionFileError) as info:
        mf.wpl_to_items(text, "m.txt")
    err = info.value
    assert isinstance(err, ConfigError) and isinstance(err, mf.MissionFileError)
    assert err.field == field and words in str(err) and "m.txt" in str(err)


def test_wpl_reader_skips_comments_and_blank_lines():
    text = mf.items_to_wpl(mf.paper_items()).replace("\n1\t", "\n# the line\n\n1\t", 1)
    same_items(mf.wpl_to_items(text), mf.paper_items())


def paper_json():
    return json.loads(mf.items_to_json(mf.paper_items()))


@pytest.mark.parametrize("edit, field, words", [
    (lambda d: d[0].update(radius=-1.0), "item[0].radius", "below the minimum"),
    (lambda d: d[0].update(axis=[1, 0, 0]), "item[0].axis", "expected a string"),
    (lambda d: d[0].update(axis="w"), "item[0].axis", "not one of"),
    (lambda d: d[1].update(duration=0.0), "item[1].duration", "below the minimum"),
    (lambda d: d[1].update(delta=[1.0, 0.0, 0.0]), "item[1].to", "exactly one"),
    (lambda d: d[1].pop("duration"), "item[1].duration", "missing"),
    (lambda d: d[2].update(speed=1.0), "item[2].speed", "unknown"),
    (lambda d: d[2].update(command="spiral"), "item[2].command", "unknown"),
    (lambda d: d[2].update(angle=1e4), "item[2].angle", "int32"),
    (lambda d: d.append({"command": "takeoff", "alt": -1.0}), "item[3].alt", "above home"),
    (lambda d: d.append({"command": "waypoint", "frame": "global_relative_alt_int",
                         "lat": 47.0, "lon": 8.0}), "item[3].alt", "missing"),
    (lambda d: d.append({"command": "waypoint", "lat": 47.0, "lon": 8.0, "alt": 2.0}),
     "item[3].lat", "global"),
])
def test_json_errors_name_item_and_field(edit, field, words):
    data = paper_json()
    edit(data)
    with pytest.raises(mf.MissionFileError) as info:
        mf.json_to_items(json.dumps(data), "m.json")
    assert info.value.field == field and words in str(info.value) and "m.json" in str(info.value)


def test_json_covers_every_command():
    near = [wp(x=473977419 + 1000, y=85455938 - 2000, param4=30.0, param2=1.5)]
    items = [it.renumbered(i) for i, it in enumerate([*GOOD, *near])]
    back = mf.json_to_items(mf.items_to_json(items))
    for a, b in zip(items, back):  # ignored fields (a local takeoff's x/y...) are not kept
        assert a.command == b.command and a.frame == b.frame
        m1 = me.mission_from_items([a], (0.0, 0.0, -1.0), 0.0, home=HOME)
        m2 = me.mission_from_items([b], (0.0, 0.0, -1.0), 0.0, home=HOME)
        assert max_sample_error(m1, m2, n=500) == 0.0


def test_writers_refuse_invalid_items_naming_them():
    with pytest.raises(mf.MissionFileError, match=r"item\[1\]\.param1"):
        mf.items_to_wpl([helix(), line(param1=-1.0)])
    with pytest.raises(mf.MissionFileError, match=r"item\[0\]\.command"):
        mf.items_to_json([helix(command=178)])


def test_export_mission(tmp_path):
    assert mf.export_mission("paper") == mf.items_to_wpl(me.items_from_mission(paper_mission()))
    out = tmp_path / "ground.json"
    text = mf.export_mission("ground", "json", out)
    assert out.read_text() == text and len(json.loads(text)) == 5
    toml = resources.files("quav_autopilot") / "data" / "missions" / "paper.toml"
    assert mf.export_mission(str(toml), "json") == mf.export_mission("paper", "json")
    wpl = tmp_path / "g.txt"
    mf.export_mission("ground", "wpl", wpl)
    same_items(mf.read_mission_file(wpl), mf.ground_items())
    assert mf.export_mission(str(out), "wpl") == mf.export_mission("ground", "wpl")
    with pytest.raises(ValueError, match="format"):
        mf.export_mission("paper", "kml")
    assert mf.main(["paper", "-o", str(tmp_path / "p.waypoints")]) == 0
    assert (tmp_path / "p.waypoints").read_text() == mf.export_mission("paper")
