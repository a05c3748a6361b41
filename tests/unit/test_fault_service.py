"""Live fault requests (quav_sitl_plant/faults/service.py): the protocol without I/O, then over Zenoh."""
import json
import threading

import pytest

from quav_sitl_plant.faults import FaultSchedule
from quav_sitl_plant.faults.service import MAX_REQUEST, FaultService, ZenohFaultServer, request
from quav_wire.transport import free_port


def ask(svc, req, t=1.0):
    return svc.handle(req if isinstance(req, bytes) else json.dumps(req).encode(), t)


def test_inject_list_clear_and_the_catalogue():
    svc = FaultService(FaultSchedule())
    a = ask(svc, {"op": "inject", "fault": {"kind": "rotor_loss", "target": "rotor3", "params": {"loss": 0.4}}}, 2.5)
    assert a["ok"] and a["fault"]["id"] == "rotor_loss.rotor3.1" and a["arrived_s"] == 2.5
    assert [f["state"] for f in ask(svc, {"op": "list"})["faults"]] == ["pending"]
    svc.schedule.advance(2.501, 0.0)
    assert svc.schedule.rotor.effectiveness[2] == pytest.approx(0.6)       # from the next step
    assert ask(svc, {"op": "list"})["faults"][0]["state"] == "active"
    assert ask(svc, {"op": "clear", "id": "rotor_loss.rotor3.1"})["ok"]
    assert svc.schedule.rotor.effectiveness[2] == 1.0
    kinds = ask(svc, {"op": "kinds"})["kinds"]
    assert kinds["wind"]["params"] == ["altitude_m", "gust_sigma", "mean_ned"]
    assert (svc.accepted, svc.refused) == (5, 0)


@pytest.mark.parametrize("payload,words", [
    (b"\xff\xfe", "not a JSON request"),
    (b"{not json", "not a JSON request"),
    (b"[1, 2]", "JSON object"),
    (b'{"op": "explode"}', "unknown op 'explode'"),
    (b'{"op": "inject"}', "a fault is a table"),
    (b'{"op": "inject", "fault": {"kind": "rotor_loss", "target": "rotor7", "params": {"loss": 0.1}}}', "rotor7"),
    (b'{"op": "inject", "fault": {"kind": "rotor_loss", "target": "rotor1", "params": {"loss": NaN}}}', "NaN"),
    (b'{"op": "inject", "fault": {"kind": "rotor_loss", "target": "rotor1", "params": {"loss": 2}}}', "above the maximum"),
    (b'{"op": "inject", "fault": {}, "force": true}', "unknown field 'force'"),
    (b'{"op": "clear", "id": 3}', "needs the fault's 'id'"),
    (b'{"op": "clear", "id": "nope"}', "no pending or active fault named 'nope'"),
    (b"{" + b" " * MAX_REQUEST + b"}", "at most"),
])
def test_a_bad_request_is_refused_naming_what_is_wrong_and_changes_nothing(payload, words):
    svc = FaultService(FaultSchedule())
    a = svc.handle(payload, 0.0)
    assert not a["ok"] and words in a["error"]
    assert svc.schedule.describe() == [] and svc.refused == 1


def test_over_zenoh_a_request_is_answered_and_takes_effect_at_the_next_poll():
    ep = f"tcp/127.0.0.1:{free_port('tcp')}"
    schedule = FaultSchedule()
    server = ZenohFaultServer(FaultService(schedule), ep, sysid=1)
    answers, stop = [], threading.Event()

    def plant_loop():                       # the plant polls once per step
        t = 0.0
        while not stop.is_set():
            server.poll(t)
            t += 0.001
            stop.wait(0.001)
    th = threading.Thread(target=plant_loop)
    th.start()
    try:
        answers.append(request(ep, 1, {"op": "inject", "fault": {"kind": "sensor_off", "target": "gps"}}))
        answers.append(request(ep, 1, {"op": "inject", "fault": {"kind": "sensor_off", "target": "radar"}}))
        answers.append(request(ep, 2, {"op": "list"}, timeout_s=0.5))      # another vehicle: nobody answers
    finally:
        stop.set()
        th.join(5)
        server.close()
    assert answers[0]["ok"] and answers[0]["fault"]["kind"] == "sensor_off"
    assert not answers[1]["ok"] and "radar" in answers[1]["error"]
    assert not answers[2]["ok"] and "no answer" in answers[2]["error"]
    assert [f.kind for f, _ in schedule.pending] == ["sensor_off"]


def test_a_clear_says_when_it_arrived_as_an_inject_does():
    from quav_sitl_plant.faults import FaultSchedule
    from quav_sitl_plant.faults.service import FaultService
    svc = FaultService(FaultSchedule())
    a = svc.handle(b'{"op": "inject", "fault": {"kind": "sensor_off", "target": "gyro"}}', 1.0)
    c = svc.handle(json.dumps({"op": "clear", "id": a["fault"]["id"]}).encode(), 1.25)
    assert c["ok"] and c["arrived_s"] == 1.25
    assert svc.handle(b'{"op": "clear_all"}', 2.0) == {"ok": True, "cleared": [], "arrived_s": 2.0}
