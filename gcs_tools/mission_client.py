"""GCS side of the MAVLink mission microservice (upload, download, clear), sans-IO.

Same shape as the vehicle's MissionServer: `start_*()`, `handle(msg, now, sender)` and
`tick(now)` return the messages to send; `now` is any monotonic clock in seconds supplied by
the caller (simulated or wall). Messages are read by attribute and built through a pymavlink
``MAVLink`` object (imported lazily when none is given).

After a transfer: `done` is True, `ok` tells success, `code` holds the MAV_MISSION_RESULT the
vehicle (or this client) reported, `error` a short reason on failure, `items` the items
downloaded (or being uploaded).
"""
from __future__ import annotations

from collections.abc import Sequence

from quav_autopilot.api import MissionItem, MissionItemError
from quav_autopilot.api import mission_items as mi

Peer = tuple[int, int]


class MissionClient:
    """One mission transfer at a time towards a target (sysid, compid); compid 0 = any."""

    def __init__(self, sysid: int = 255, compid: int = 190, *, timeout: float = 1.5,
                 item_timeout: float = 0.25, max_retries: int = 5, mav=None) -> None:
        self.sysid, self.compid = sysid, compid
        self.timeout = timeout            # waiting for COUNT, a request or an ACK
        self.item_timeout = item_timeout  # waiting for a requested item (download)
        self.max_retries = max_retries
        self._mav = mav if mav is not None else mi.default_encoder()
        self.op: str | None = None        # "upload" | "download" | "clear"
        self.target: Peer = (1, 1)
        self.mission_type = mi.MAV_MISSION_TYPE_MISSION
        self.done = False
        self.ok = False
        self.code: int | None = None
        self.error: str | None = None
        self.items: tuple[MissionItem, ...] = ()
        self._phase = "idle"
        self._last = None  # message resent on timeout
        self._deadline = 0.0
        self._retries = 0
        self._max_sent = -1
        self._rx: list[MissionItem] = []
        self._count = 0

    @property
    def busy(self) -> bool:
        return self._phase != "idle"

    # --- starting transfers -----------------------------------------------------------------
    def start_upload(self, items: Sequence[MissionItem], target: Peer, now: float,
                     mission_type: int = mi.MAV_MISSION_TYPE_MISSION) -> list:
        """Upload `items` (renumbered 0..n-1 with `mission_type`); n = 0 clears the plan."""
        self._begin("upload", target, mission_type)
        self.items = tuple(it.renumbered(i, mission_type) for i, it in enumerate(items))
        self._max_sent = -1
        return self._send(self._mav.mission_count_encode(*self.target, len(self.items),
                                                         mission_type), now, self.timeout)

    def start_download(self, target: Peer, now: float,
                       mission_type: int = mi.MAV_MISSION_TYPE_MISSION) -> list:
        self._begin("download", target, mission_type)
        self._phase = "list"
        return self._send(self._mav.mission_request_list_encode(*self.target, mission_type),
                          now, self.timeout)

    def start_clear(self, target: Peer, now: float,
                    mission_type: int = mi.MAV_MISSION_TYPE_MISSION) -> list:
        self._begin("clear", target, mission_type)
        return self._send(self._mav.mission_clear_all_encode(*self.target, mission_type),
                          now, self.timeout)

    def cancel(self) -> list:
        """Abort the transfer in progress and tell the vehicle."""
        if not self.busy:
            return []
        return self._fail(None, "cancelled", mi.MAV_MISSION_OPERATION_CANCELLED)

    # --- inputs -----------------------------------------------------------------------------
    def handle(self, msg, now: float, sender: Peer | None = None) -> list:
        if not self.busy:
            return []
        peer = sender if sender is not None else (msg.get_srcSystem(), msg.get_srcComponent())
        if peer[0] != self.target[0] or self.target[1] not in (0, peer[1]):
            return []
        if getattr(msg, "target_system", 0) not in (0, self.sysid) \
                or getattr(msg, "target_component", 0) not in (0, self.compid):
            return []
        if getattr(msg, "mission_type", mi.MAV_MISSION_TYPE_MISSION) != self.mission_type:
            return []
        name = msg.get_type()
        if name == "MISSION_ACK":
            return self._on_ack(msg.type)
        if self.op == "upload" and name in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            return self._on_request(msg.seq, now)
        if self.op == "download":
            if name == "MISSION_COUNT" and self._phase == "list":
                return self._on_count(msg.count, now)
            if name in ("MISSION_ITEM_INT", "MISSION_ITEM") and self._phase == "items":
                return self._on_item(msg, now)
        return []

    def tick(self, now: float) -> list:
        if not self.busy or now < self._deadline:
            return []
        if self._retries < self.max_retries:
            self._retries += 1
            timeout = self.item_timeout if self._phase == "items" else self.timeout
            self._deadline = now + timeout
            return [self._last]
        if self.op == "clear":
            self._finish(False, None, "timeout")
            return []
        return self._fail(None, "timeout", mi.MAV_MISSION_OPERATION_CANCELLED)

    # --- handlers ---------------------------------------------------------------------------
    def _on_ack(self, result: int) -> list:
        if result != mi.MAV_MISSION_ACCEPTED:
            self._finish(False, result, f"vehicle answered MAV_MISSION_RESULT {result}")
        elif self.op == "clear" or (self.op == "upload" and self._max_sent == len(self.items) - 1):
            # (an ACCEPTED before our last item was sent is stale, from an earlier transfer)
            self._finish(True, result, None)
        return []

    def _on_request(self, seq: int, now: float) -> list:
        if not 0 <= seq < len(self.items):
            return self._fail(mi.MAV_MISSION_INVALID_SEQUENCE, f"request for item {seq}",
                              mi.MAV_MISSION_INVALID_SEQUENCE)
        self._max_sent = max(self._max_sent, seq)
        self._retries = 0
        return self._send(self.items[seq].to_message(self._mav, *self.target), now, self.timeout)

    def _on_count(self, count: int, now: float) -> list:
        if count == 0:
            self._finish(True, mi.MAV_MISSION_ACCEPTED, None)
            return [self._ack_msg(mi.MAV_MISSION_ACCEPTED)]
        self._count, self._rx, self._phase, self._retries = count, [], "items", 0
        return self._send(self._request_msg(0), now, self.item_timeout)

    def _on_item(self, msg, now: float) -> list:
        expected = len(self._rx)
        if msg.seq != expected:  # out of order or duplicate: drop, ask for the one we need
            return self._send(self._request_msg(expected), now, self.item_timeout)
        try:
            item = MissionItem.from_message(msg)
        except MissionItemError as e:
            return self._fail(e.result, str(e), e.result)
        self._rx.append(item)
        self._retries = 0
        if len(self._rx) < self._count:
            return self._send(self._request_msg(expected + 1), now, self.item_timeout)
        self.items = tuple(self._rx)
        self._finish(True, mi.MAV_MISSION_ACCEPTED, None)
        return [self._ack_msg(mi.MAV_MISSION_ACCEPTED)]

    # --- helpers ----------------------------------------------------------------------------
    def _begin(self, op: str, target: Peer, mission_type: int) -> None:
        if self.busy:
            raise RuntimeError(f"mission {self.op} already in progress")
        self.op, self.target, self.mission_type = op, (int(target[0]), int(target[1])), mission_type
        self.done = self.ok = False
        self.code = self.error = None
        self.items = ()
        self._phase = op
        self._retries = 0

    def _send(self, msg, now: float, timeout: float) -> list:
        self._last, self._deadline = msg, now + timeout
        return [msg]

    def _finish(self, ok: bool, code: int | None, error: str | None) -> None:
        self.done, self.ok, self.code, self.error = True, ok, code, error
        self._phase = "idle"

    def _fail(self, code: int | None, error: str, ack_result: int) -> list:
        self._finish(False, code, error)
        return [self._ack_msg(ack_result)]

    def _ack_msg(self, result: int):
        return self._mav.mission_ack_encode(*self.target, result, self.mission_type)

    def _request_msg(self, seq: int):
        return self._mav.mission_request_int_encode(*self.target, seq, self.mission_type)
