"""Mission microservice: MissionServer against a scripted GCS, and MissionClient <-> server."""
import heapq
import math
import os
import random
from dataclasses import replace

os.environ.setdefault("MAVLINK20", "1")

import pytest
from pymavlink.dialects.v20 import common as mavlink

from gcs_tools.mission_client import MissionClient
from quav_autopilot.link import mission_items as mi
from quav_autopilot.link.mission_items import MissionItem
from quav_autopilot.link.mission_protocol import MissionServer

GCS = (255, 230)      # MAVProxy's ids
OTHER = (254, 190)
VEH = (1, 1)
MISSION, FENCE, RALLY = mi.PLAN_TYPES
g = mavlink.MAVLink(None, *GCS)  # scripted-GCS message factory


def wp(seq, k=0, **kw):
    return MissionItem.from_float(seq, mi.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mi.MAV_CMD_NAV_WAYPOINT,
                                  47.3977419 + k * 1e-4, 8.5455938 - k * 1e-4, 10.0 + k,
                                  param1=0.5 * k, **kw)


def make_plan(n, offset=0):
    return [wp(i, i + offset) for i in range(n)]


def names(out):
    return [m.get_type() for m in out]


def only(out, name):
    assert names(out) == [name], names(out)
    return out[0]


def ack_of(out):
    return only(out, "MISSION_ACK").type


class Recorder:
    def __init__(self):
        self.calls = []

    def __call__(self, mission_type, items):
        self.calls.append((mission_type, items))


def new_server(**kw):
    rec = Recorder()
    return MissionServer(*VEH, on_plan_replaced=rec, **kw), rec


def send_item(server, item, now=0.0, sender=GCS):
    return server.handle(item.to_message(g, *VEH), now, sender)


def upload(server, items, mission_type=MISSION, sender=GCS, now=0.0):
    """Scripted well-behaved uploader; returns the server's last output."""
    out = server.handle(g.mission_count_encode(*VEH, len(items), mission_type), now, sender)
    while names(out) == ["MISSION_REQUEST_INT"]:
        req = out[0]
        assert (req.target_system, req.target_component) == sender
        out = send_item(server, items[req.seq].renumbered(req.seq, mission_type), now, sender)
    return out


def download(server, mission_type=MISSION, sender=GCS, legacy=False):
    count = only(server.handle(g.mission_request_list_encode(*VEH, mission_type), 0.0, sender),
                 "MISSION_COUNT")
    assert count.mission_type == mission_type
    got = []
    enc = g.mission_request_encode if legacy else g.mission_request_int_encode
    for i in range(count.count):
        msg = only(server.handle(enc(*VEH, i, mission_type), 0.0, sender), "MISSION_ITEM_INT")
        assert (msg.target_system, msg.target_component) == sender
        got.append(MissionItem.from_message(msg))
    assert server.handle(g.mission_ack_encode(*VEH, 0, mission_type), 0.0, sender) == []
    assert not server.busy
    return got


# --- server against a scripted GCS ----------------------------------------------------------
def test_upload_then_download_returns_same_items():
    server, rec = new_server()
    items = make_plan(5)
    out = upload(server, items)
    assert ack_of(out) == mi.MAV_MISSION_ACCEPTED
    assert out[0].mission_type == MISSION and (out[0].target_system, out[0].target_component) == GCS
    assert server.plan() == tuple(items) and server.plan_id() != 0 and not server.busy
    assert rec.calls == [(MISSION, tuple(items))]
    assert download(server) == items
    lat, lon, alt = server.plan()[2].position()
    assert lat == pytest.approx(47.3979419) and lon == pytest.approx(8.5453938) and alt == 12.0


def test_out_of_order_and_duplicate_items_are_dropped_and_rerequested():
    server, _ = new_server()
    items = make_plan(3)
    assert only(server.handle(g.mission_count_encode(*VEH, 3, 0), 0.0, GCS),
                "MISSION_REQUEST_INT").seq == 0
    assert only(send_item(server, items[1]), "MISSION_REQUEST_INT").seq == 0   # ahead
    assert only(send_item(server, items[0]), "MISSION_REQUEST_INT").seq == 1
    assert only(send_item(server, items[0]), "MISSION_REQUEST_INT").seq == 1   # duplicate
    fenced = items[1].renumbered(1, FENCE)
    assert only(send_item(server, fenced), "MISSION_REQUEST_INT").seq == 1     # wrong type
    assert only(send_item(server, items[1]), "MISSION_REQUEST_INT").seq == 2
    assert ack_of(send_item(server, items[2])) == mi.MAV_MISSION_ACCEPTED
    assert server.plan() == tuple(items)


def test_lost_request_is_retried_after_250ms_of_sim_time():
    server, _ = new_server()
    items = make_plan(2)
    server.handle(g.mission_count_encode(*VEH, 2, 0), 10.0, GCS)   # this request is "lost"
    assert server.tick(10.1) == [] and server.tick(10.249) == []
    assert only(server.tick(10.25), "MISSION_REQUEST_INT").seq == 0
    assert server.tick(10.3) == []
    assert only(send_item(server, items[0], 10.4), "MISSION_REQUEST_INT").seq == 1
    assert server.tick(10.6) == []                      # timer restarted by the item
    assert only(server.tick(10.65), "MISSION_REQUEST_INT").seq == 1
    assert ack_of(send_item(server, items[1], 10.7)) == mi.MAV_MISSION_ACCEPTED
    assert server.tick(100.0) == []


def test_timeout_mid_upload_keeps_old_plan_and_sends_error_ack():
    server, rec = new_server()
    old = make_plan(2)
    upload(server, old)
    old_id = server.plan_id()
    new = make_plan(3, offset=10)
    server.handle(g.mission_count_encode(*VEH, 3, 0), 0.0, GCS)
    send_item(server, new[0], 0.0)
    send_item(server, new[1], 0.0)
    t, retries = 0.0, []
    while True:
        t = round(t + 0.05, 2)
        out = server.tick(t)
        if names(out) == ["MISSION_ACK"]:
            break
        if out:
            retries.append((t, only(out, "MISSION_REQUEST_INT").seq))
    assert retries == [(0.25, 2), (0.5, 2), (0.75, 2), (1.0, 2), (1.25, 2)]
    assert t == 1.5 and out[0].type == mi.MAV_MISSION_OPERATION_CANCELLED
    assert (out[0].target_system, out[0].target_component) == GCS
    assert not server.busy and server.plan() == tuple(old) and server.plan_id() == old_id
    assert len(rec.calls) == 1
    assert send_item(server, new[2], 2.0) == []           # late item: ignored while idle


def test_count_zero_clears_plan():
    server, rec = new_server()
    upload(server, make_plan(3))
    assert ack_of(upload(server, [])) == mi.MAV_MISSION_ACCEPTED
    assert server.plan() == () and rec.calls[-1] == (MISSION, ()) and not server.busy


def test_too_many_items_is_no_space():
    server, _ = new_server(capacity=4)
    upload(server, make_plan(2))
    assert ack_of(server.handle(g.mission_count_encode(*VEH, 5, 0), 0.0, GCS)) \
        == mi.MAV_MISSION_NO_SPACE
    assert not server.busy and len(server.plan()) == 2
    assert ack_of(upload(server, make_plan(4))) == mi.MAV_MISSION_ACCEPTED


@pytest.mark.parametrize("bad, result", [
    (dict(frame=mi.MAV_FRAME_BODY_FRD), mi.MAV_MISSION_UNSUPPORTED_FRAME),
    (dict(frame=mi.MAV_FRAME_LOCAL_ENU), mi.MAV_MISSION_UNSUPPORTED_FRAME),
    (dict(command=999), mi.MAV_MISSION_UNSUPPORTED),
    (dict(command=mi.MAV_CMD_NAV_RALLY_POINT), mi.MAV_MISSION_UNSUPPORTED),  # not a MISSION cmd
    (dict(param1=math.nan), mi.MAV_MISSION_INVALID_PARAM1),
    (dict(param2=math.inf), mi.MAV_MISSION_INVALID_PARAM2),
    (dict(param3=-math.inf), mi.MAV_MISSION_INVALID_PARAM3),
    (dict(param4=math.inf), mi.MAV_MISSION_INVALID_PARAM4),
    (dict(z=math.nan), mi.MAV_MISSION_INVALID_PARAM7),
    (dict(autocontinue=7), mi.MAV_MISSION_INVALID),
])
def test_invalid_item_rejects_upload_and_keeps_old_plan(bad, result):
    server, rec = new_server()
    old = make_plan(2)
    upload(server, old)
    items = make_plan(3, offset=5)
    items[1] = replace(items[1], **bad)
    out = upload(server, items)
    assert ack_of(out) == result
    assert (out[0].target_system, out[0].target_component) == GCS
    assert server.plan() == tuple(old) and len(rec.calls) == 1 and not server.busy


def test_nan_yaw_of_waypoint_is_accepted():
    server, _ = new_server()
    items = [wp(0, param4=math.nan), wp(1)]
    assert ack_of(upload(server, items)) == mi.MAV_MISSION_ACCEPTED
    assert math.isnan(server.plan()[0].param4)


def test_legacy_mission_item_is_accepted_and_converted():
    server, _ = new_server()
    legacy = [
        (mi.MAV_FRAME_GLOBAL_RELATIVE_ALT, mi.MAV_CMD_NAV_WAYPOINT, 47.25, -8.5, 20.0),
        (mi.MAV_FRAME_LOCAL_NED, mi.MAV_CMD_NAV_WAYPOINT, 1.25, -3.5, -2.0),      # metres
        (mi.MAV_FRAME_MISSION, mi.MAV_CMD_USER_1, 3.0, -4.0, 0.75),              # raw ints
    ]
    out = server.handle(g.mission_count_encode(*VEH, 3, 0), 0.0, GCS)
    for seq, (frame, cmd, x, y, z) in enumerate(legacy):
        assert only(out, "MISSION_REQUEST_INT").seq == seq
        out = server.handle(g.mission_item_encode(*VEH, seq, frame, cmd, 0, 1, 1.5, 0, 0, 0,
                                                  x, y, z, 0), 0.0, GCS)
    assert ack_of(out) == mi.MAV_MISSION_ACCEPTED
    p = server.plan()
    assert (p[0].x, p[0].y, p[0].z) == (472500000, -85000000, 20.0)
    assert (p[1].x, p[1].y, p[1].position()) == (12500, -35000, (1.25, -3.5, -2.0))
    assert (p[2].x, p[2].y, p[2].z, p[2].command) == (3, -4, 0.75, mi.MAV_CMD_USER_1)
    assert all(it.param1 == 1.5 for it in p)


def test_legacy_mission_item_with_nan_x_is_invalid():
    server, _ = new_server()
    server.handle(g.mission_count_encode(*VEH, 1, 0), 0.0, GCS)
    out = server.handle(g.mission_item_encode(*VEH, 0, mi.MAV_FRAME_GLOBAL, 16, 0, 1, 0, 0, 0, 0,
                                              math.nan, 8.0, 10.0, 0), 0.0, GCS)
    assert ack_of(out) == mi.MAV_MISSION_INVALID_PARAM5_X and server.plan() == ()


def test_legacy_mission_request_is_answered_with_item_int():
    server, _ = new_server()
    items = make_plan(3)
    upload(server, items)
    assert download(server, legacy=True) == items


def test_second_uploader_is_denied_while_first_continues():
    server, _ = new_server()
    items = make_plan(2)
    server.handle(g.mission_count_encode(*VEH, 2, 0), 0.0, GCS)
    for msg in (g.mission_count_encode(*VEH, 1, 0), g.mission_request_list_encode(*VEH, 0),
                g.mission_clear_all_encode(*VEH, 0)):
        out = server.handle(msg, 0.0, OTHER)
        assert ack_of(out) == mi.MAV_MISSION_DENIED
        assert (out[0].target_system, out[0].target_component) == OTHER
    assert send_item(server, items[0], sender=OTHER) == []          # not its transfer
    assert only(send_item(server, items[0]), "MISSION_REQUEST_INT").seq == 1
    assert ack_of(send_item(server, items[1])) == mi.MAV_MISSION_ACCEPTED
    assert ack_of(upload(server, make_plan(1), sender=OTHER)) == mi.MAV_MISSION_ACCEPTED


def test_fence_and_rally_are_separate_and_empty_by_default():
    server, rec = new_server()
    for mt in (FENCE, RALLY):
        count = only(server.handle(g.mission_request_list_encode(*VEH, mt), 0.0, GCS),
                     "MISSION_COUNT")
        assert (count.count, count.mission_type) == (0, mt) and not server.busy
        assert server.handle(g.mission_ack_encode(*VEH, 0, mt), 0.0, GCS) == []
    mission = make_plan(3)
    upload(server, mission)
    vertex = [MissionItem.from_float(i, mi.MAV_FRAME_GLOBAL_INT,
                                     mi.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                                     47.0 + i * 1e-3, 8.0 + (i % 2) * 1e-3, param1=3,
                                     mission_type=FENCE) for i in range(3)]
    rally = [MissionItem.from_float(0, mi.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                    mi.MAV_CMD_NAV_RALLY_POINT, 47.1, 8.1, 15.0,
                                    mission_type=RALLY)]
    assert ack_of(upload(server, vertex, FENCE)) == mi.MAV_MISSION_ACCEPTED
    assert ack_of(upload(server, rally, RALLY)) == mi.MAV_MISSION_ACCEPTED
    assert ack_of(upload(server, make_plan(1), FENCE)) == mi.MAV_MISSION_UNSUPPORTED  # waypoint
    assert server.plan(MISSION) == tuple(mission) and server.plan(FENCE) == tuple(vertex)
    assert download(server, FENCE) == vertex and download(server, RALLY) == rally
    assert download(server, MISSION) == mission
    assert ack_of(server.handle(g.mission_clear_all_encode(*VEH, FENCE), 0.0, GCS)) == 0
    assert server.plan(FENCE) == () and server.plan(MISSION) == tuple(mission)
    out = server.handle(g.mission_clear_all_encode(*VEH, mi.MAV_MISSION_TYPE_ALL), 0.0, GCS)
    assert ack_of(out) == 0 and out[0].mission_type == mi.MAV_MISSION_TYPE_ALL
    assert all(server.plan(mt) == () for mt in mi.PLAN_TYPES)
    assert [c[0] for c in rec.calls[-4:]] == [FENCE, MISSION, FENCE, RALLY]
    assert ack_of(server.handle(g.mission_count_encode(*VEH, 1, 255), 0.0, GCS)) \
        == mi.MAV_MISSION_UNSUPPORTED


def test_messages_not_addressed_to_vehicle_are_ignored():
    server, _ = new_server()
    assert server.handle(g.mission_count_encode(2, 1, 3, 0), 0.0, GCS) == []
    assert server.handle(g.mission_count_encode(1, 190, 3, 0), 0.0, GCS) == []
    assert not server.busy
    out = server.handle(g.mission_count_encode(0, 0, 1, 0), 0.0, GCS)  # broadcast is fine
    assert only(out, "MISSION_REQUEST_INT").seq == 0


def test_sender_defaults_to_header_ids():
    server, _ = new_server()
    veh_rx = mavlink.MAVLink(None, *VEH)
    (msg,) = veh_rx.parse_buffer(g.mission_count_encode(*VEH, 1, 0).pack(g))
    req = only(server.handle(msg, 0.0), "MISSION_REQUEST_INT")
    assert (req.target_system, req.target_component) == GCS


def test_lost_final_ack_is_repeated_when_last_item_is_resent():
    server, _ = new_server()
    items = make_plan(2)
    assert ack_of(upload(server, items)) == mi.MAV_MISSION_ACCEPTED
    assert ack_of(send_item(server, items[1], 1.5)) == mi.MAV_MISSION_ACCEPTED
    assert send_item(server, items[1], 1.5, sender=OTHER) == []
    assert send_item(server, items[0], 1.5) == []


def test_gcs_cancel_mid_upload_keeps_old_plan():
    server, _ = new_server()
    old = make_plan(1)
    upload(server, old)
    server.handle(g.mission_count_encode(*VEH, 2, 0), 0.0, GCS)
    send_item(server, make_plan(2)[0])
    assert server.handle(g.mission_ack_encode(*VEH, mi.MAV_MISSION_OPERATION_CANCELLED, 0),
                         0.0, GCS) == []
    assert not server.busy and server.plan() == tuple(old) and server.tick(5.0) == []


def test_same_peer_new_count_restarts_upload():
    server, _ = new_server()
    items = make_plan(3)
    server.handle(g.mission_count_encode(*VEH, 3, 0), 0.0, GCS)
    send_item(server, items[0])
    assert only(server.handle(g.mission_count_encode(*VEH, 2, 0), 0.0, GCS),
                "MISSION_REQUEST_INT").seq == 0
    send_item(server, items[0])
    assert ack_of(send_item(server, items[1])) == mi.MAV_MISSION_ACCEPTED
    assert server.plan() == tuple(items[:2])


def test_download_errors_and_timeout():
    server, _ = new_server()
    upload(server, make_plan(2))
    server.handle(g.mission_request_list_encode(*VEH, 0), 0.0, GCS)
    assert server.handle(g.mission_request_int_encode(*VEH, 0, 0), 0.0, OTHER) == []
    assert ack_of(server.handle(g.mission_request_int_encode(*VEH, 7, 0), 0.0, GCS)) \
        == mi.MAV_MISSION_INVALID_SEQUENCE
    assert not server.busy
    server.handle(g.mission_request_list_encode(*VEH, 0), 10.0, GCS)
    assert server.tick(14.9) == []
    assert ack_of(server.tick(15.0)) == mi.MAV_MISSION_OPERATION_CANCELLED and not server.busy
    # idle: a late re-request (MAVProxy waits 2 s) is still served from the stored plan
    assert only(server.handle(g.mission_request_int_encode(*VEH, 1, 0), 16.0, GCS),
                "MISSION_ITEM_INT").seq == 1


def test_mavproxy_style_pipelined_download_without_final_ack():
    server, _ = new_server()
    items = make_plan(7)
    upload(server, items)
    assert only(server.handle(g.mission_request_list_encode(*VEH, 0), 0.0, GCS),
                "MISSION_COUNT").count == 7
    got = {}
    for batch in ((0, 1, 2, 3, 4), (5, 6)):  # MAVProxy keeps up to 5 requests in flight
        for seq in batch:
            msg = only(server.handle(g.mission_request_int_encode(*VEH, seq, 0), 0.1, GCS),
                       "MISSION_ITEM_INT")
            got[msg.seq] = MissionItem.from_message(msg)
    assert [got[i] for i in range(7)] == items
    # no final ACK: the finished download no longer blocks other peers, and ends silently
    assert ack_of(upload(server, make_plan(2), sender=OTHER)) == mi.MAV_MISSION_ACCEPTED
    server.handle(g.mission_request_list_encode(*VEH, 0), 1.0, GCS)
    for seq in (0, 1):
        server.handle(g.mission_request_int_encode(*VEH, seq, 0), 1.0, GCS)
    assert server.tick(6.0) == [] and not server.busy


def test_partial_lists_are_unsupported():
    server, _ = new_server()
    for enc in (g.mission_write_partial_list_encode, g.mission_request_partial_list_encode):
        out = server.handle(enc(*VEH, 0, 1, 0), 0.0, GCS)
        assert ack_of(out) == mi.MAV_MISSION_UNSUPPORTED
        assert (out[0].target_system, out[0].target_component) == GCS


def test_download_current_flag_comes_from_executor():
    server, _ = new_server(current_seq=lambda: 1)
    upload(server, [wp(0, current=1), wp(1), wp(2)])
    assert [it.current for it in download(server)] == [0, 1, 0]


def test_set_current_validation():
    chosen = []
    server, _ = new_server(on_set_current=lambda s: chosen.append(s) or s != 2)
    upload(server, make_plan(3))
    assert server.handle(g.mission_set_current_encode(*VEH, 1), 0.0, GCS) == []
    assert only(server.handle(g.mission_set_current_encode(*VEH, 2), 0.0, GCS), "STATUSTEXT")
    assert only(server.handle(g.mission_set_current_encode(*VEH, 3), 0.0, GCS), "STATUSTEXT")
    assert chosen == [1, 2] and server.valid_current(2) and not server.valid_current(3)


def test_plan_validator_and_replace_plan():
    def no_jump_past_end(mt, items):
        ok = all(it.command != mi.MAV_CMD_DO_JUMP or it.param1 < len(items) for it in items)
        return mi.MAV_MISSION_ACCEPTED if ok else mi.MAV_MISSION_INVALID_PARAM1

    server, rec = new_server(validate_plan=no_jump_past_end)
    jump = MissionItem(0, mi.MAV_FRAME_MISSION, mi.MAV_CMD_DO_JUMP, param1=5, param2=1)
    assert ack_of(upload(server, [wp(0), jump.renumbered(1)])) == mi.MAV_MISSION_INVALID_PARAM1
    assert server.plan() == () and rec.calls == []
    assert server.replace_plan([wp(7), wp(7)]) == mi.MAV_MISSION_ACCEPTED
    assert [it.seq for it in server.plan()] == [0, 1]
    assert server.replace_plan([replace(wp(0), command=999)]) == mi.MAV_MISSION_UNSUPPORTED
    assert len(server.plan()) == 2 and len(rec.calls) == 1


# --- client -------------------------------------------------------------------------------------
def test_client_times_out_with_cancel_ack_after_retries():
    client = MissionClient(*GCS)
    out = client.start_upload(make_plan(2), VEH, 0.0)
    assert only(out, "MISSION_COUNT").count == 2
    sent = [names(client.tick(t / 10)) for t in range(1, 100)]
    flat = [n for s in sent for n in s]
    assert flat == ["MISSION_COUNT"] * 5 + ["MISSION_ACK"]
    assert client.done and not client.ok and client.error == "timeout"
    client.start_download(VEH, 10.0)
    with pytest.raises(RuntimeError):
        client.start_upload([], VEH, 10.0)


def test_client_ignores_stale_accept_and_other_systems():
    client = MissionClient(*GCS)
    client.start_upload(make_plan(2), VEH, 0.0)
    veh = mavlink.MAVLink(None, *VEH)
    assert client.handle(veh.mission_ack_encode(*GCS, 0, 0), 0.1, VEH) == []
    assert client.handle(veh.mission_request_int_encode(*GCS, 0, 0), 0.1, (2, 1)) == []
    assert client.handle(veh.mission_request_int_encode(*OTHER, 0, 0), 0.1, VEH) == []
    assert not client.done
    assert only(client.handle(veh.mission_request_int_encode(*GCS, 0, 0), 0.1, VEH),
                "MISSION_ITEM_INT").seq == 0
    assert client.handle(veh.mission_ack_encode(*GCS, mi.MAV_MISSION_NO_SPACE, 0), 0.2, VEH) == []
    assert client.done and not client.ok and client.code == mi.MAV_MISSION_NO_SPACE


class LossyPipe:
    """Two endpoints exchanging packed MAVLink 2 bytes with seeded drops, duplicates, latency."""

    def __init__(self, seed, drop=0.1, dup=0.05, latency=0.004):
        self.rng = random.Random(seed)
        self.drop, self.dup, self.latency = drop, dup, latency
        self.mav = {"gcs": mavlink.MAVLink(None, *GCS), "veh": mavlink.MAVLink(None, *VEH)}
        self.q, self.n, self.dropped = [], 0, 0
        self.sent = {"gcs": [], "veh": []}

    def send(self, src, msgs, now):
        dst = "veh" if src == "gcs" else "gcs"
        for m in msgs:
            self.sent[src].append(m)
            data = m.pack(self.mav[src])
            if self.rng.random() < self.drop:
                self.dropped += 1
                continue
            for _ in range(2 if self.rng.random() < self.dup else 1):
                self.n += 1
                heapq.heappush(self.q, (now + self.latency * (1 + self.rng.random()), self.n,
                                        dst, data))

    def due(self, now):
        while self.q and self.q[0][0] <= now:
            _, _, dst, data = heapq.heappop(self.q)
            for msg in self.mav[dst].parse_buffer(data) or ():
                yield dst, msg


def run(pipe, server, client, first, t=0.0, dt=0.01, until=60.0):
    pipe.send("gcs", first, t)
    while t < until and (client.busy or server.busy or pipe.q):
        t = round(t + dt, 6)
        for dst, msg in pipe.due(t):
            if dst == "veh":
                pipe.send("veh", server.handle(msg, t), t)
            else:
                pipe.send("gcs", client.handle(msg, t), t)
        pipe.send("veh", server.tick(t), t)
        pipe.send("gcs", client.tick(t), t)
    return t


@pytest.mark.parametrize("seed", range(8))
def test_client_and_server_complete_over_lossy_pipe(seed):
    # 10 % loss each way + 5 % duplicates: with the spec's 5 retries a 12-item transfer fails
    # in about 1 % of seeds at 15 % loss and 10 % at 25 % (measured), so 10 % is kept here.
    pipe = LossyPipe(seed)
    server, rec = new_server()
    client = MissionClient(*GCS)
    items = make_plan(12)  # params and coordinates survive float32 / int32 exactly
    t = run(pipe, server, client, client.start_upload(items, VEH, 0.0))
    assert client.done and client.ok, client.error
    assert server.plan() == tuple(items) and rec.calls == [(MISSION, tuple(items))]
    t = run(pipe, server, client, client.start_download(VEH, t), t)
    assert client.done and client.ok, client.error
    assert client.items == tuple(items)
    assert not server.busy and pipe.dropped >= 3
    for m in pipe.sent["veh"]:  # every vehicle reply is addressed to the uploader
        assert (m.target_system, m.target_component) == GCS
    assert {n for n in names(pipe.sent["veh"])} <= {"MISSION_REQUEST_INT", "MISSION_ACK",
                                                    "MISSION_COUNT", "MISSION_ITEM_INT"}


def test_client_and_server_clear_and_fence_download_over_clean_pipe():
    pipe = LossyPipe(0, drop=0.0, dup=0.0)
    server, _ = new_server()
    client = MissionClient(*GCS)
    server.replace_plan(make_plan(3))
    t = run(pipe, server, client, client.start_download(VEH, 0.0, FENCE))
    assert client.ok and client.items == ()
    t = run(pipe, server, client, client.start_clear(VEH, t))
    assert client.ok and server.plan() == ()
    run(pipe, server, client, client.start_upload([], VEH, t))
    assert client.ok and client.code == mi.MAV_MISSION_ACCEPTED
