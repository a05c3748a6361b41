"""The MAVLink parameter protocol over a ParamStore, sans-IO (GcsLink's parameter seam).

- PARAM_REQUEST_LIST: every parameter as PARAM_VALUE, streamed `per_tick` per `tick` (GcsLink ticks at
  250 Hz: a whole list in a few tens of ms, without flooding the link); a new request restarts it.
- PARAM_REQUEST_READ: by index (>= 0) or by name; an unknown one gets a STATUSTEXT, no PARAM_VALUE.
- PARAM_SET: checked (name, type, range, armed state, the configuration schema), applied through
  `on_change` (the autopilot: next control step), then PARAM_VALUE is broadcast with the value in force -
  the old one when refused, with a STATUSTEXT saying why.
- _HASH_CHECK (PX4's parameter-cache check, which QGroundControl uses): a PARAM_REQUEST_READ of that name
  is answered with PARAM_VALUE "_HASH_CHECK" (UINT32, index -1) carrying the CRC32 (no pre- or
  post-inversion) over every parameter sorted by name: its name's bytes, then its value's 4 bytes
  (the float, or the int32), as PX4 computes it and as QGC computes it over its cache. A GCS whose cache
  matches sends PARAM_SET "_HASH_CHECK" and loads the cache: that stops a list in progress, silently.
  It is not one of the parameters (not listed, not counted).
- MAV_CMD_PREFLIGHT_STORAGE (through GcsLink, `storage`): 0 reads `storage_path` (all or nothing),
  1 writes it, 2 resets every parameter to the value the vehicle started with (disarmed only).

Values travel byte-wise (PX4's encoding, declared in AUTOPILOT_VERSION): a REAL32 is the float, an INT32
its bits in the float field. A GCS that C-casts an integer (sends 2.0 for 2) is understood too: when the
bits of an INT32 PARAM_SET give a value out of the parameter's range but the float itself is an
in-range integer, the float is taken.
"""
from __future__ import annotations

import math
import struct
import zlib
from typing import Any, Callable

from .definitions import ParamDef
from .store import ParamStore
from .wire import bits_int, float_bits, int_bits, param_value_message, value_bits

__all__ = ["ParamService", "MAV_PARAM_TYPE_INT32", "MAV_PARAM_TYPE_REAL32", "HASH_PARAM", "crc32_raw"]

MAV_PARAM_TYPE_UINT32 = 5
MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9
HASH_PARAM = "_HASH_CHECK"
_TYPES = frozenset({"PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"})


def crc32_raw(data: bytes, state: int = 0) -> int:
    """CRC-32 (reflected, 0xEDB88320) continuing from `state` with no pre- or post-inversion, as PX4's
    crc32part and QGC's QGC::crc32: zlib's CRC with its inversions undone."""
    return zlib.crc32(data, state ^ 0xFFFFFFFF) ^ 0xFFFFFFFF


def _name(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0]


class ParamService:
    MESSAGE_TYPES = _TYPES

    def __init__(self, store: ParamStore, *, armed: Callable[[], bool],
                 on_change: Callable[[ParamDef, float, float, float], None] | None = None,
                 say: Callable[[str, int], None] | None = None, per_tick: int = 10) -> None:
        self.store = store
        self.armed = armed
        self.on_change = on_change
        self.say = say or (lambda text, severity: None)
        self.per_tick = per_tick
        self.storage_path: str | None = None
        self._pending: list[int] = []
        self._outbox: list[int] = []    # PARAM_VALUEs owed for on-board sets
        self.sets_accepted = 0
        self.sets_refused = 0
        self.unknown = 0
        self.hash_requests = 0
        self.cache_hits = 0

    # ------------------------------------------------------------------ encoding

    def value_message(self, index: int):
        d = self.store.defs[index]
        ptype = MAV_PARAM_TYPE_INT32 if d.type == "int" else MAV_PARAM_TYPE_REAL32
        return param_value_message(d.name, self.value_bytes(d.name), ptype, len(self.store), index)

    def value_bytes(self, name: str) -> bytes:
        """A parameter's value as its 4 wire bytes (little-endian int32 or float32)."""
        d = self.store.by_name[name]
        v = self.store.values[name]
        return int_bits(v) if d.type == "int" else float_bits(float(v))

    def param_hash(self) -> int:
        """The _HASH_CHECK value: see the module doc."""
        h = 0
        for name in sorted(self.store.by_name):
            h = crc32_raw(self.value_bytes(name), crc32_raw(name.encode("ascii"), h))
        return h

    def _hash_message(self):
        return param_value_message(HASH_PARAM, int_bits(self.param_hash()), MAV_PARAM_TYPE_UINT32,
                                   len(self.store), 0xFFFF)     # index -1 as the uint16 field carries it

    def _decode_set(self, d: ParamDef, raw: bytes, ptype: int) -> float:
        """The value a PARAM_SET means, from its 4 value bytes (wire.py says why not from the float)."""
        value = struct.unpack("<f", raw)[0]
        if d.type != "int" or ptype == MAV_PARAM_TYPE_REAL32:
            return value
        bits = bits_int(raw)
        in_range = (d.lo is None or bits >= d.lo) and (d.hi is None or bits <= d.hi)
        if not in_range and math.isfinite(value) and value == int(value):
            return value                # a C-casting GCS
        return float(bits)

    # ------------------------------------------------------------------ protocol

    def handle(self, msg, now: float, sender=None) -> list:
        kind = msg.get_type()
        store = self.store
        if kind == "PARAM_REQUEST_LIST":
            self._pending = list(range(len(store)))
            return self.tick(now)
        if kind == "PARAM_REQUEST_READ":
            if msg.param_index >= 0:
                if msg.param_index >= len(store):
                    self.unknown += 1
                    self.say(f"param: no index {msg.param_index} (count {len(store)})", 4)
                    return []
                return [self.value_message(msg.param_index)]
            name = _name(msg.param_id)
            if name == HASH_PARAM:
                self.hash_requests += 1
                return [self._hash_message()]
            if name not in store.by_name:
                self.unknown += 1
                self.say(f"param: unknown {name!r}", 4)
                return []
            return [self.value_message(store.index(name))]
        if kind == "PARAM_SET":
            name = _name(msg.param_id)
            if name == HASH_PARAM:          # the GCS loads its cache: no more of the list
                self.cache_hits += 1
                self._pending = []
                return []
            return self._set(name, value_bits(msg), msg.param_type, now)
        return []

    def _set(self, name: str, raw: bytes, ptype: int, now: float) -> list:
        store = self.store
        d = store.by_name.get(name)
        if d is None:
            self.unknown += 1
            self.sets_refused += 1
            self.say(f"param set refused: unknown parameter {name!r}", 4)
            return []
        refused = self._apply(d, self._decode_set(d, raw, ptype), now)
        if refused is not None:
            self.say(f"param set refused: {refused[0]}", refused[1])
        return [self.value_message(store.index(name))]

    def _apply(self, d: ParamDef, value: float, now: float) -> tuple[str, int] | None:
        """Check and fly one value; None, or (why it was refused, STATUSTEXT severity): the old value stays."""
        store = self.store
        old = store.values[d.name]
        r = store.set(d.name, value, armed=self.armed())
        if not r.ok:
            self.sets_refused += 1
            return r.reason, 4
        self.sets_accepted += 1
        if r.value != old and self.on_change is not None:
            try:
                self.on_change(d, old, r.value, now)
            except Exception as exc:   # never leave a value in the store the vehicle does not fly
                store.values[d.name] = old
                self.sets_accepted -= 1
                self.sets_refused += 1
                return f"{d.name}: {exc}", 3
        return None

    def set_local(self, values: dict[str, float], now: float, persist: bool = False) -> str | None:
        """Sets made on board (a calibration's result), all or none: checked and flown as PARAM_SETs
        would be, their PARAM_VALUEs broadcast at the next tick so every GCS's copy follows. None, or why
        they were refused (then nothing changed). persist: also write the parameter file, when the
        vehicle has one (as PX4 keeps a calibration without being asked); a failed write is said, not
        raised (the values are flying already)."""
        armed = self.armed()
        for name, value in values.items():
            r = self.store.check(name, value, armed)
            if not r.ok:
                return r.reason
        for name, value in values.items():
            refused = self._apply(self.store.by_name[name], value, now)
            if refused is not None:          # the flight code refused it: only this one is rolled back
                return refused[0]
            self._outbox.append(self.store.index(name))
        if persist and self.storage_path:
            result, text = self.storage(1, now)
            self.say(text, 6 if result == 0 else 4)
        return None

    # ------------------------------------------------------------------ files

    def _changed(self, before: dict, now: float) -> list[str]:
        changed = [n for n, v in self.store.values.items() if v != before[n]]
        if self.on_change is not None:
            for name in changed:
                self.on_change(self.store.by_name[name], before[name], self.store.values[name], now)
        return changed

    def load_file(self, path: str, now: float) -> list[str]:
        """Set the parameters a file names (ParamFileError, nothing changed, if any is refused)."""
        before = dict(self.store.values)
        self.store.load(path, armed=self.armed())
        return self._changed(before, now)

    def storage(self, op: int, now: float) -> tuple[int, str]:
        """MAV_CMD_PREFLIGHT_STORAGE: (MAV_RESULT, text)."""
        from .store import ParamFileError

        if op == 2:
            if self.armed():
                return 2, "param reset: only while disarmed"
            before = dict(self.store.values)
            self.store.values = dict(self.store.initial)
            self.store.changes += sum(1 for n in before if before[n] != self.store.values[n])
            changed = self._changed(before, now)
            return 0, f"params reset to the start values ({len(changed)} changed)"
        if not self.storage_path:
            return 4, "param storage: no parameter file (start the autopilot with --params FILE)"
        try:
            if op == 1:
                n = self.store.save(self.storage_path)
                return 0, f"params: {n} written to {self.storage_path}"
            changed = self.load_file(self.storage_path, now)
            return 0, f"params: {len(changed)} changed from {self.storage_path}"
        except (OSError, ParamFileError) as exc:
            return 4, f"param storage: {exc}"

    def tick(self, now: float) -> list:
        out = [self.value_message(i) for i in self._outbox]
        self._outbox.clear()
        if self._pending:
            batch, self._pending = self._pending[:self.per_tick], self._pending[self.per_tick:]
            out.extend(self.value_message(i) for i in batch)
        return out

    def stats(self) -> dict:
        return {"count": len(self.store), "sets_accepted": self.sets_accepted,
                "sets_refused": self.sets_refused, "unknown": self.unknown, "changes": self.store.changes,
                "hash_requests": self.hash_requests, "cache_hits": self.cache_hits}
