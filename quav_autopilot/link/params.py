"""The default parameter responder: read-only PARAM_* over a name -> value table."""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from . import mission_items as mi
from .mavlink_ids import MAV_PARAM_TYPE_REAL32

Peer = tuple[int, int]
MESSAGE_TYPES = frozenset({"PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"})


class ParamTable:
    """Read-only PARAM_* responder over a name -> value table (REAL32 values, index = table order).

    The seam for the parameter service: GcsLink only calls `handle(msg, now, sender)` and `tick(now)`, so
    the full protocol (quav_autopilot/params: PARAM_SET, typed values, paced streaming, _HASH_CHECK)
    replaces this class without touching the link. `source` is a Mapping, or any object whose `values()`
    returns one (read on every request, so values may change; the set of names must not once a GCS has
    synchronised). An empty table answers nothing (a PARAM_VALUE cannot say "0 parameters" without a fake
    one). PARAM_SET is refused by re-sending the current value (the protocol's answer to a failed set);
    unknown names get no answer.
    """

    MESSAGE_TYPES = MESSAGE_TYPES

    def __init__(self, source: Any = None, mav=None) -> None:
        self._source = {} if source is None else source
        self._mav = mav if mav is not None else mi.default_encoder()

    def table(self) -> Mapping[str, float]:
        src = self._source
        return src if isinstance(src, Mapping) else src.values()

    def handle(self, msg, now: float, sender: Peer | None = None) -> list:
        name = msg.get_type()
        table = self.table()
        names = list(table)
        if name == "PARAM_REQUEST_LIST":
            return [self._value(n, table[n], i, len(names)) for i, n in enumerate(names)]
        if name == "PARAM_REQUEST_READ":
            if msg.param_index >= 0:
                i = msg.param_index
                if i >= len(names):
                    return []
            else:
                pid = msg.param_id
                if pid not in table:
                    return []
                i = names.index(pid)
            return [self._value(names[i], table[names[i]], i, len(names))]
        if name == "PARAM_SET":
            if msg.param_id not in table:
                return []
            i = names.index(msg.param_id)
            return [self._value(names[i], table[names[i]], i, len(names))]
        return []

    def tick(self, now: float) -> list:
        return []

    def _value(self, name: str, value: float, index: int, count: int):
        return self._mav.param_value_encode(name.encode()[:16], float(value), MAV_PARAM_TYPE_REAL32,
                                            count, index)
