"""QGroundControl .plan files: round trips with the wire items, QGC's structure, and clear refusals."""
import json
import math

import pytest

from gcs_tools.mission_files import (MissionFileError, ground_items, items_to_text, paper_items, read_mission_file,
                                     text_to_items)
from gcs_tools.plan_files import items_to_plan, plan_to_items
from quav_autopilot.link import mission_items as mi
from quav_autopilot.link.mission_items import MissionItem


def same(a, b):
    def eq(x, y):
        return (math.isnan(x) and math.isnan(y)) or x == y
    return (a.frame, a.command, a.autocontinue, a.x, a.y) == (b.frame, b.command, b.autocontinue, b.x, b.y) \
        and all(eq(x, y) for x, y in zip((*a.params, a.z), (*b.params, b.z)))


def global_waypoint():
    return MissionItem(0, mi.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mi.MAV_CMD_NAV_WAYPOINT, param4=math.nan,
                       x=473977501, y=85455912, z=3.0)


@pytest.mark.parametrize("items", [paper_items(), ground_items(), [global_waypoint()]])
def test_round_trip_keeps_every_wire_field(items):
    back = plan_to_items(items_to_plan(items))
    assert len(back) == len(items) and all(same(a, b) for a, b in zip(back, items))
    # and through the other formats: plan -> wpl -> json -> plan
    via = text_to_items(items_to_text(text_to_items(items_to_text(back, "wpl"), "wpl"), "json"), "json")
    assert all(same(a, b) for a, b in zip(via, items))


def test_the_file_has_qgcs_structure():
    doc = json.loads(items_to_plan(paper_items() + [global_waypoint()], home_lla=(1.0, 2.0, 3.0)))
    assert doc["fileType"] == "Plan" and doc["mission"]["version"] == 2 and doc["mission"]["firmwareType"] == 12
    assert doc["mission"]["plannedHomePosition"] == [1.0, 2.0, 3.0]
    assert doc["geoFence"]["polygons"] == [] and doc["rallyPoints"]["points"] == []
    items = doc["mission"]["items"]
    assert [it["doJumpId"] for it in items] == [1, 2, 3, 4]
    assert items[0]["params"][4:6] == [1, 18849556]                      # helix: raw axis code, micro-rad
    assert items[1]["params"][4:6] == [2.5, 1.0]                         # line (LOCAL_NED): metres
    assert items[3]["params"][4:6] == pytest.approx([47.3977501, 8.5455912])   # global: degrees
    assert items[3]["params"][3] is None                                 # NaN yaw: null


def test_read_from_file(tmp_path):
    f = tmp_path / "m.plan"
    f.write_text(items_to_plan(paper_items()))
    assert all(same(a, b) for a, b in zip(read_mission_file(f), paper_items()))


def plan_with(item_changes=None, drop=None, **top):
    doc = json.loads(items_to_plan(paper_items()))
    it = doc["mission"]["items"][1]
    if item_changes:
        it.update(item_changes)
    if drop:
        it.pop(drop)
    doc.update(top)
    return json.dumps(doc)


@pytest.mark.parametrize("text, field, why", [
    ("{nope", "line 1", "not JSON"),
    (json.dumps({"fileType": "Mission"}), "fileType", "Plan"),
    (plan_with(type="x"), "fileType", None),
    (plan_with({"type": "ComplexItem"}), "mission.items[1].type", "only SimpleItem"),
    (plan_with({"params": [1, 2, 3]}), "mission.items[1].params", "7 numbers"),
    (plan_with({"params": [20, 10, 0, 0, "a", 1, -3]}), "mission.items[1].params[4]", "finite number"),
    (plan_with({"command": "16"}), "mission.items[1].command", "integer"),
    (plan_with(drop="frame"), "mission.items[1].frame", "integer"),
    (plan_with({"autoContinue": 1}), "mission.items[1].autoContinue", "true or false"),
    (plan_with({"params": [20, 10, 0, 0, None, 1, -3]}), "mission.items[1].params[4]", "null"),
    (plan_with({"params": [-1, 10, 0, 0, 2.5, 1, -3]}), "item[1].param1", None),     # check_item: duration
    (plan_with({"command": 31099}), "item[1]", None),                                 # unsupported command
])
def test_bad_plans_are_refused_naming_the_item_and_field(text, field, why):
    if field == "fileType" and why is None:
        text = json.dumps({**json.loads(text), "fileType": "Other"})
        why = "Plan"
    with pytest.raises(MissionFileError) as e:
        plan_to_items(text, "bad.plan")
    msg = str(e.value)
    assert "bad.plan" in msg and field in msg, msg
    if why:
        assert why in msg, msg


def test_helix_axis_must_stay_an_integer():
    doc = json.loads(items_to_plan(paper_items()))
    doc["mission"]["items"][0]["params"][4] = 1.5
    with pytest.raises(MissionFileError, match=r"mission.items\[0\].params\[4\].*integer"):
        plan_to_items(json.dumps(doc), "x.plan")


def test_cli_exports_and_converts_plans(tmp_path, capsys):
    from gcs_tools import cli
    plan, wpl = tmp_path / "paper.plan", tmp_path / "paper.txt"
    assert cli.main(["mission", "export", "paper", "-o", str(plan)]) == 0      # format from the extension
    assert "(3 items)" in capsys.readouterr().out
    assert cli.main(["mission", "export", str(plan), "-o", str(wpl)]) == 0     # conversion
    assert all(same(a, b) for a, b in zip(read_mission_file(wpl), paper_items()))
    bad = tmp_path / "bad.plan"
    bad.write_text(plan_with({"type": "ComplexItem"}))
    assert cli.main(["mission", "export", str(bad), "--format", "wpl"]) == 2
    assert "mission.items[1].type" in capsys.readouterr().err
