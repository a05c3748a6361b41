"""Vehicle side of the MAVLink mission microservice, as a sans-IO state machine.

`MissionServer.handle(msg, now, sender)` and `tick(now)` return the messages to send (pymavlink
message objects, already addressed to the peer; the link just packs/sends them). `now` is
simulated time in seconds; nothing here reads a clock.

One transfer (upload or download) runs at a time. A transfer-starting message (COUNT,
REQUEST_LIST, CLEAR_ALL) from the transfer's own peer supersedes it; from another peer it is
answered MAV_MISSION_DENIED. Plans (MISSION, FENCE, RALLY) are stored separately and replaced
atomically, only once the last item of an upload has been validated. Partial-list messages
are answered MAV_MISSION_UNSUPPORTED.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

from . import mission_items as mi
from .mavlink_ids import MAV_SEVERITY_WARNING
from .mission_items import MissionItem, MissionItemError
from .mission_validation import ItemValidator

Peer = tuple[int, int]


@dataclass(frozen=True, slots=True)
class Plan:
    """A stored plan; `id` is opaque and changes on every replacement (0 = initial empty)."""

    id: int
    items: tuple[MissionItem, ...] = ()


@dataclass(slots=True)
class _Transfer:
    kind: str  # "upload" | "download"
    peer: Peer
    mission_type: int
    count: int
    deadline: float
    retries: int = 0
    received: list[MissionItem] = field(default_factory=list)
    items: tuple[MissionItem, ...] = ()  # download snapshot
    served_last: bool = False  # download: last item sent (MAVProxy never sends the final ACK)


class MissionServer:
    """Mission upload/download/clear/set-current server for one vehicle component.

    validate(item) -> MAV_MISSION_RESULT checks each uploaded item (default ItemValidator());
    validate_plan(mission_type, items) -> MAV_MISSION_RESULT optionally checks a complete plan.
    on_plan_replaced(mission_type, items) is called after each atomic replacement (clear too).
    on_set_current(seq) -> bool is offered MISSION_SET_CURRENT requests that are in range.
    current_seq() -> int | None sets the `current` flag of downloaded MISSION items.
    """

    MESSAGE_TYPES = frozenset({
        "MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_LIST",
        "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK", "MISSION_CLEAR_ALL",
        "MISSION_SET_CURRENT", "MISSION_WRITE_PARTIAL_LIST", "MISSION_REQUEST_PARTIAL_LIST",
    })

    def __init__(self, sysid: int = 1, compid: int = 1, *,
                 validate: Callable[[MissionItem], int] | None = None,
                 validate_plan: Callable[[int, tuple[MissionItem, ...]], int] | None = None,
                 capacity: int | Mapping[int, int] = 500,
                 on_plan_replaced: Callable[[int, tuple[MissionItem, ...]], None] | None = None,
                 on_set_current: Callable[[int], bool] | None = None,
                 current_seq: Callable[[], int | None] | None = None,
                 retry_interval: float = 0.25, max_retries: int = 5,
                 transfer_timeout: float = 5.0, mav=None) -> None:
        self.sysid, self.compid = sysid, compid
        self.validate = validate or ItemValidator()
        self.validate_plan = validate_plan
        self._capacity = capacity
        self.on_plan_replaced = on_plan_replaced
        self.on_set_current = on_set_current
        self.current_seq = current_seq
        self.retry_interval = retry_interval
        self.max_retries = max_retries
        self.transfer_timeout = transfer_timeout
        self._mav = mav if mav is not None else mi.default_encoder()
        self._plans: dict[int, Plan] = {t: Plan(0) for t in mi.PLAN_TYPES}
        self._next_id = 0
        self._t: _Transfer | None = None
        # (peer, mission_type, seq, result) of the item that ended the last upload: a repeat of
        # that item means our final ACK was lost, so the ACK is sent again.
        self._last_end: tuple[Peer, int, int, int] | None = None
        self._dispatch = {
            "MISSION_COUNT": self._on_count,
            "MISSION_ITEM_INT": self._on_item,
            "MISSION_ITEM": self._on_item,
            "MISSION_REQUEST_LIST": self._on_request_list,
            "MISSION_REQUEST_INT": self._on_request,
            "MISSION_REQUEST": self._on_request,
            "MISSION_ACK": self._on_ack,
            "MISSION_CLEAR_ALL": self._on_clear_all,
            "MISSION_SET_CURRENT": self._on_set_current,
            "MISSION_WRITE_PARTIAL_LIST": self._on_partial,
            "MISSION_REQUEST_PARTIAL_LIST": self._on_partial,
        }

    # --- public API -------------------------------------------------------------------------
    @property
    def busy(self) -> bool:
        return self._t is not None

    def plan(self, mission_type: int = mi.MAV_MISSION_TYPE_MISSION) -> tuple[MissionItem, ...]:
        return self._plans[mission_type].items

    def plan_id(self, mission_type: int = mi.MAV_MISSION_TYPE_MISSION) -> int:
        return self._plans[mission_type].id

    def capacity(self, mission_type: int) -> int:
        c = self._capacity
        return c if isinstance(c, int) else c.get(mission_type, 0)

    def valid_current(self, seq: int) -> bool:
        """Whether `seq` may become the current MISSION item (for DO_SET_MISSION_CURRENT too)."""
        return 0 <= seq < len(self._plans[mi.MAV_MISSION_TYPE_MISSION].items)

    def replace_plan(self, items: Sequence[MissionItem],
                     mission_type: int = mi.MAV_MISSION_TYPE_MISSION) -> int:
        """Validate and store a plan without the protocol (e.g. loaded from a file at start-up).

        Items are renumbered 0..n-1 with `mission_type`. Returns a MAV_MISSION_RESULT; the
        stored plan changes only on MAV_MISSION_ACCEPTED.
        """
        if mission_type not in mi.PLAN_TYPES:
            return mi.MAV_MISSION_UNSUPPORTED
        if len(items) > self.capacity(mission_type):
            return mi.MAV_MISSION_NO_SPACE
        plan = tuple(it.renumbered(i, mission_type) for i, it in enumerate(items))
        for it in plan:
            res = self.validate(it)
            if res != mi.MAV_MISSION_ACCEPTED:
                return res
        return self._commit_checked(mission_type, plan)

    def handle(self, msg, now: float, sender: Peer | None = None) -> list:
        """Process one decoded message; `sender` defaults to the message header's ids."""
        fn = self._dispatch.get(msg.get_type())
        if fn is None or not self._addressed_to_me(msg):
            return []
        peer = sender if sender is not None else (msg.get_srcSystem(), msg.get_srcComponent())
        return fn(msg, tuple(peer), now)

    def tick(self, now: float) -> list:
        """Drive retries and timeouts; call regularly with the current simulated time."""
        t = self._t
        if t is None or now < t.deadline:
            return []
        if t.kind == "upload" and t.retries < self.max_retries:
            t.retries += 1
            t.deadline = now + self.retry_interval
            return [self._request(t.peer, len(t.received), t.mission_type)]
        self._t = None  # give up: both sides go idle, the stored plan is untouched
        if t.served_last:
            return []
        return [self._ack(t.peer, mi.MAV_MISSION_OPERATION_CANCELLED, t.mission_type)]

    # --- message handlers -------------------------------------------------------------------
    def _on_count(self, msg, peer: Peer, now: float) -> list:
        mt = msg.mission_type
        if self._busy_with_other(peer):
            return [self._ack(peer, mi.MAV_MISSION_DENIED, mt)]
        self._t = None
        self._last_end = None
        if mt not in mi.PLAN_TYPES:
            return [self._ack(peer, mi.MAV_MISSION_UNSUPPORTED, mt)]
        if msg.count == 0:
            return [self._ack(peer, self._commit_checked(mt, ()), mt)]
        if msg.count > self.capacity(mt):
            return [self._ack(peer, mi.MAV_MISSION_NO_SPACE, mt)]
        self._t = _Transfer("upload", peer, mt, msg.count, now + self.retry_interval)
        return [self._request(peer, 0, mt)]

    def _on_item(self, msg, peer: Peer, now: float) -> list:
        t = self._t
        if t is None or t.kind != "upload" or t.peer != peer:
            if t is None and self._last_end is not None \
                    and self._last_end[:3] == (peer, msg.mission_type, msg.seq):
                return [self._ack(peer, self._last_end[3], msg.mission_type)]
            return []
        expected = len(t.received)
        if msg.mission_type != t.mission_type or msg.seq != expected:
            # Out of order or duplicate: drop it and ask again for the one we need.
            t.deadline = now + self.retry_interval
            return [self._request(peer, expected, t.mission_type)]
        try:
            item = MissionItem.from_message(msg)
            res = self.validate(item)
        except MissionItemError as e:
            res = e.result
        if res == mi.MAV_MISSION_ACCEPTED:
            t.received.append(item)
            if len(t.received) < t.count:
                t.retries = 0
                t.deadline = now + self.retry_interval
                return [self._request(peer, expected + 1, t.mission_type)]
            res = self._commit_checked(t.mission_type, tuple(t.received))
        self._t = None
        self._last_end = (peer, t.mission_type, msg.seq, res)
        return [self._ack(peer, res, t.mission_type)]

    def _on_request_list(self, msg, peer: Peer, now: float) -> list:
        mt = msg.mission_type
        if self._busy_with_other(peer):
            return [self._ack(peer, mi.MAV_MISSION_DENIED, mt)]
        self._t = None
        if mt not in mi.PLAN_TYPES:
            return [self._ack(peer, mi.MAV_MISSION_UNSUPPORTED, mt)]
        items = self._plans[mt].items
        if items:  # an empty plan needs no transfer: the GCS's ACK (if any) is ignored
            self._t = _Transfer("download", peer, mt, len(items), now + self.transfer_timeout,
                                items=items)
        return [self._mav.mission_count_encode(peer[0], peer[1], len(items), mt)]

    def _on_request(self, msg, peer: Peer, now: float) -> list:
        t, mt, seq = self._t, msg.mission_type, msg.seq
        if t is not None:
            if t.kind != "download" or t.peer != peer or t.mission_type != mt:
                return []
            t.deadline = now + self.transfer_timeout
            if 0 <= seq < len(t.items):
                t.served_last |= seq == len(t.items) - 1
                return [self._item_msg(peer, t.items[seq])]
            self._t = None
            return [self._ack(peer, mi.MAV_MISSION_INVALID_SEQUENCE, mt)]
        # Idle: serve late re-requests statelessly (MAVProxy re-requests after 2 s of silence).
        items = self._plans[mt].items if mt in mi.PLAN_TYPES else ()
        return [self._item_msg(peer, items[seq])] if 0 <= seq < len(items) else []

    def _on_ack(self, msg, peer: Peer, now: float) -> list:
        # From the transfer's peer: the final ACK of a download, or a cancel of an upload.
        if self._t is not None and self._t.peer == peer:
            self._t = None
        return []

    def _on_clear_all(self, msg, peer: Peer, now: float) -> list:
        mt = msg.mission_type
        if self._busy_with_other(peer):
            return [self._ack(peer, mi.MAV_MISSION_DENIED, mt)]
        self._t = None
        if mt == mi.MAV_MISSION_TYPE_ALL:
            for pt in mi.PLAN_TYPES:
                self._commit(pt, ())
        elif mt in mi.PLAN_TYPES:
            self._commit(mt, ())
        else:
            return [self._ack(peer, mi.MAV_MISSION_UNSUPPORTED, mt)]
        return [self._ack(peer, mi.MAV_MISSION_ACCEPTED, mt)]

    def _on_partial(self, msg, peer: Peer, now: float) -> list:
        return [self._ack(peer, mi.MAV_MISSION_UNSUPPORTED, msg.mission_type)]

    def _on_set_current(self, msg, peer: Peer, now: float) -> list:
        seq = msg.seq
        if not self.valid_current(seq):
            return [self._statustext(f"Mission: no item {seq} to set current")]
        if self.on_set_current is not None and not self.on_set_current(seq):
            return [self._statustext(f"Mission: set current {seq} rejected")]
        return []  # success: the mission executor broadcasts MISSION_CURRENT

    # --- helpers ----------------------------------------------------------------------------
    def _addressed_to_me(self, msg) -> bool:
        return (getattr(msg, "target_system", 0) in (0, self.sysid)
                and getattr(msg, "target_component", 0) in (0, self.compid))

    def _busy_with_other(self, peer: Peer) -> bool:
        t = self._t  # a download whose last item went out may be pre-empted
        return t is not None and t.peer != peer and not t.served_last

    def _commit_checked(self, mission_type: int, items: tuple[MissionItem, ...]) -> int:
        if items and self.validate_plan is not None:
            res = self.validate_plan(mission_type, items)
            if res != mi.MAV_MISSION_ACCEPTED:
                return res
        self._commit(mission_type, items)
        return mi.MAV_MISSION_ACCEPTED

    def _commit(self, mission_type: int, items: tuple[MissionItem, ...]) -> None:
        self._next_id += 1
        self._plans[mission_type] = Plan(self._next_id, items)
        if self.on_plan_replaced is not None:
            self.on_plan_replaced(mission_type, items)

    def _item_msg(self, peer: Peer, item: MissionItem):
        current = None
        if self.current_seq is not None and item.mission_type == mi.MAV_MISSION_TYPE_MISSION:
            current = int(item.seq == self.current_seq())
        return item.to_message(self._mav, peer[0], peer[1], current=current)

    def _request(self, peer: Peer, seq: int, mission_type: int):
        return self._mav.mission_request_int_encode(peer[0], peer[1], seq, mission_type)

    def _ack(self, peer: Peer, result: int, mission_type: int):
        return self._mav.mission_ack_encode(peer[0], peer[1], result, mission_type)

    def _statustext(self, text: str):
        return self._mav.statustext_encode(MAV_SEVERITY_WARNING, text.encode()[:50])
