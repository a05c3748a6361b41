"""Live fault requests: one JSON request, one JSON answer, applied at a step boundary.

`FaultService` is the protocol without I/O: `handle(payload, t_now)` checks a request against the
catalogue and the schedule and answers it. Requests (UTF-8 JSON objects, at most MAX_REQUEST bytes):

    {"op": "inject", "fault": {"kind": "rotor_loss", "target": "rotor1", "params": {"loss": 0.25}}}
    {"op": "clear", "id": "rotor_loss.rotor1.1"}      {"op": "clear_all"}
    {"op": "list"}                                     {"op": "kinds"}

Answers: {"ok": true, ...} (inject: the fault as scheduled, with its id and the plant time it arrived,
``arrived_s``; clear and clear_all: what was cleared, and arrived_s; list: pending and active faults;
kinds: the catalogue), or {"ok": false, "error": "..."} naming what is wrong; a refused request changes nothing. A live fault's onset_s counts
from its arrival: 0 acts from the next step.

`ZenohFaultServer` carries it over Zenoh, only when the plant is asked to (`--fault-endpoint`): a
queryable on `<prefix>/<sysid>/fault/request` (a client `get`s with the request as payload and receives
the answer as the reply) polled once per plant step, so a request takes effect within one step of its
arrival and the plant's lockstep path is untouched when it is off. What took effect is also published
on `<prefix>/<sysid>/fault/events`, at the step it did. The session is the project's one Zenoh config
(peer, no multicast scouting, one loopback endpoint).
"""
from __future__ import annotations

import json
from typing import Any

from .catalogue import KINDS, FaultError, parse_fault
from .schedule import FaultSchedule

MAX_REQUEST = 64 * 1024
OPS = ("inject", "clear", "clear_all", "list", "kinds")


class FaultService:
    def __init__(self, schedule: FaultSchedule):
        self.schedule = schedule
        self.accepted = 0
        self.refused = 0

    def handle(self, payload: bytes, t_now: float) -> dict:
        try:
            answer = self._handle(payload, t_now)
        except FaultError as exc:
            answer = {"ok": False, "error": str(exc)}
        if answer["ok"]:
            self.accepted += 1
        else:
            self.refused += 1
        return answer

    def _handle(self, payload: bytes, t_now: float) -> dict:
        if len(payload) > MAX_REQUEST:
            return {"ok": False, "error": f"request of {len(payload)} bytes; at most {MAX_REQUEST}"}
        try:
            req = json.loads(payload.decode("utf-8"), parse_constant=_no_constant)
        except (UnicodeDecodeError, ValueError) as exc:
            return {"ok": False, "error": f"not a JSON request ({exc})"}
        except RecursionError:          # json nests by recursion: a deep enough payload would end the plant
            return {"ok": False, "error": "not a JSON request (nested too deeply)"}
        if not isinstance(req, dict):
            return {"ok": False, "error": "a request is a JSON object with an 'op'"}
        op = req.get("op")
        if op not in OPS:
            return {"ok": False, "error": f"unknown op {op!r} (known: {', '.join(OPS)})"}
        sch = self.schedule
        if op == "inject":
            extra = set(req) - {"op", "fault"}
            if extra:
                return {"ok": False, "error": f"unknown field {sorted(extra)[0]!r} (known: op, fault)"}
            f = sch.inject(parse_fault(req.get("fault"), "request: fault"), t_now)
            return {"ok": True, "fault": f.as_dict(), "arrived_s": t_now}
        if op == "clear":
            fid = req.get("id")
            if not isinstance(fid, str):
                return {"ok": False, "error": "clear needs the fault's 'id' (a string)"}
            return {"ok": True, "fault": sch.clear(fid, t_now).as_dict(), "arrived_s": t_now}
        if op == "clear_all":
            return {"ok": True, "cleared": [f.id for f in sch.clear_all(t_now)], "arrived_s": t_now}
        if op == "list":
            return {"ok": True, "faults": sch.describe()}
        return {"ok": True, "kinds": {k.name: {"group": k.group, "targets": list(k.targets),
                                               "params": sorted(k.params)} for k in KINDS.values()}}


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a number a fault may carry")


def encode(answer: dict) -> bytes:
    return json.dumps(answer, allow_nan=False, default=_finite).encode()


def _finite(x):
    raise TypeError(f"cannot encode {x!r}")


def keys(prefix: str, sysid: int) -> tuple[str, str]:
    """(request key, events key) of a vehicle's fault service."""
    return f"{prefix}/{sysid}/fault/request", f"{prefix}/{sysid}/fault/events"


class ZenohFaultServer:
    """The service over Zenoh (module doc). `poll(t_now)` once per plant step; `publish(events)`."""

    def __init__(self, service: FaultService, endpoint: str, sysid: int, prefix: str = "quav",
                 listen: bool = True):
        import zenoh

        from quav_wire.transport import zenoh_config
        self.service = service
        self.request_key, self.events_key = keys(prefix, sysid)
        self._session = zenoh.open(zenoh_config(endpoint, listen))
        self._queries = self._session.declare_queryable(self.request_key, zenoh.handlers.FifoChannel(64))
        self._events = self._session.declare_publisher(self.events_key)

    def poll(self, t_now: float) -> int:
        """Answer every request that has arrived; how many there were."""
        n = 0
        while True:
            q = self._queries.try_recv()
            if q is None:
                return n
            n += 1
            try:
                payload = q.payload.to_bytes() if q.payload is not None else b""
                q.reply(self.request_key, encode(self.service.handle(payload, t_now)))
            finally:
                q.drop()

    def publish(self, events: list[dict]) -> None:
        for e in events:
            self._events.put(encode(e))

    def close(self) -> None:
        try:
            self._queries.undeclare()
            self._events.undeclare()
        finally:
            self._session.close()


def request(endpoint: str, sysid: int, req: dict, timeout_s: float = 5.0, prefix: str = "quav") -> dict:
    """A client's one request over Zenoh (connects to the plant's endpoint); the answer, or a refusal
    saying that none came within timeout_s."""
    import zenoh

    from quav_wire.transport import zenoh_config
    key, _ = keys(prefix, sysid)
    with zenoh.open(zenoh_config(endpoint, listen=False)) as session:
        return _answer(session.get(key, payload=json.dumps(req).encode(), timeout=timeout_s), key, timeout_s)


class FaultClient:
    """A client that keeps its Zenoh session: `batch(requests)` sends them all before it reads any answer,
    so requests that arrive together are answered in the same plant step (in order); one answer each."""

    def __init__(self, endpoint: str, sysid: int, prefix: str = "quav"):
        import zenoh

        from quav_wire.transport import zenoh_config
        self.key, _ = keys(prefix, sysid)
        self._session = zenoh.open(zenoh_config(endpoint, listen=False))

    def batch(self, requests: list[dict], timeout_s: float = 5.0) -> list[dict]:
        pending = [self._session.get(self.key, payload=json.dumps(r).encode(), timeout=timeout_s) for r in requests]
        return [_answer(replies, self.key, timeout_s) for replies in pending]

    def close(self) -> None:
        self._session.close()

    def __enter__(self) -> "FaultClient":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _answer(replies, key: str, timeout_s: float) -> dict:
    for reply in replies:
        if reply.ok is not None:
            return json.loads(reply.ok.payload.to_bytes())
        return {"ok": False, "error": f"zenoh error reply: {reply.err.payload.to_string()}"}
    return {"ok": False, "error": f"no answer from {key} within {timeout_s:g} s"}


__all__ = ["FaultService", "ZenohFaultServer", "FaultClient", "request", "keys", "MAX_REQUEST"]
