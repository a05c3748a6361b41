"""The ground side of the MAVLink parameter protocol, sans-IO, on the vehicle's clock.

`ParamClient.start_list` asks for every parameter; `handle` takes each PARAM_VALUE; `tick` re-reads the
missing indices by index once the stream has been quiet for `gap_s` (as QGC does), up to `retries`
rounds. `set_request` encodes a PARAM_SET in the parameter's own type (INT32 byte-wise, as the vehicle
declares), and `set_result` reads the answer: the vehicle always echoes the value in force, so a set
was refused when the echo differs.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from quav_autopilot.api import bits_int, int_bits, param_set_message, value_bits

__all__ = ["ParamClient", "ParamValue", "INT32", "REAL32"]

UINT32, INT32, REAL32 = 5, 6, 9      # MAV_PARAM_TYPE (UINT32: only _HASH_CHECK here)


@dataclass(frozen=True)
class ParamValue:
    name: str
    value: float | int
    type: int
    index: int
    count: int


def decode_value(m) -> ParamValue:
    name = m.param_id if isinstance(m.param_id, str) else m.param_id.decode("ascii", "replace")
    name = name.split("\x00", 1)[0]
    if m.param_type in (INT32, UINT32):     # the bits themselves (params/wire.py says why not the float)
        value: float | int = bits_int(value_bits(m), unsigned=m.param_type == UINT32)
    else:
        value = m.param_value
    return ParamValue(name, value, m.param_type, m.param_index, m.param_count)


def encode_set(mav, target: tuple[int, int], name: str, value: float, ptype: int):
    if ptype == INT32:
        if value != int(value):
            raise ValueError(f"{name} is an integer parameter, got {value!r}")
        return param_set_message(target, name, int_bits(int(value)), ptype)
    return mav.param_set_encode(target[0], target[1], name.encode(), float(value), ptype)


class ParamClient:
    def __init__(self, mav, target: tuple[int, int], gap_s: float = 0.3, retries: int = 5, per_tick: int = 10):
        self.mav = mav
        self.target = target
        self.gap_s = gap_s
        self.retries = retries
        self.per_tick = per_tick
        self.values: dict[int, ParamValue] = {}
        self.count: int | None = None
        self.error = ""
        self._last_rx: float | None = None
        self._rounds = 0
        self.busy = False

    @property
    def done(self) -> bool:
        return not self.busy

    @property
    def ok(self) -> bool:
        return not self.busy and not self.error and self.count is not None

    def by_name(self) -> dict[str, ParamValue]:
        return {p.name: p for p in sorted(self.values.values(), key=lambda p: p.index)}

    def cancel(self) -> list:
        if self.busy:
            self.busy = False
            self.error = self.error or (f"timed out with {len(self.values)} of {self.count} parameters"
                                        if self.count is not None else "timed out: no parameters")
        return []

    def start_list(self, now: float) -> list:
        self.values.clear()
        self.count, self.error, self._rounds, self.busy = None, "", 0, True
        self._last_rx = now
        return [self.mav.param_request_list_encode(*self.target)]

    def handle(self, m, now: float) -> list:
        if m.get_type() != "PARAM_VALUE" or not self.busy:
            return []
        p = decode_value(m)
        if self.count is None:
            self.count = p.count
        if 0 <= p.index < p.count and p.count == self.count:
            self.values[p.index] = p
        self._last_rx = now
        if len(self.values) == self.count:
            self.busy = False
        return []

    def tick(self, now: float) -> list:
        if not self.busy or self._last_rx is None or now - self._last_rx < self.gap_s:
            return []
        self._last_rx = now
        if self._rounds >= self.retries:
            self.busy = False
            got = len(self.values)
            self.error = (f"no parameters from the vehicle" if self.count is None else
                          f"got {got} of {self.count} parameters after {self.retries} re-requests")
            return []
        self._rounds += 1
        if self.count is None:
            return [self.mav.param_request_list_encode(*self.target)]
        missing = [i for i in range(self.count) if i not in self.values][:self.per_tick * 10]
        return [self.mav.param_request_read_encode(*self.target, b"", i) for i in missing]

    @staticmethod
    def set_result(echo: ParamValue, wanted: float) -> bool:
        """Did the vehicle take the set? (the echo is float32 for REAL32 parameters)"""
        if echo.type == INT32:
            return echo.value == int(wanted)
        f32 = struct.unpack("<f", struct.pack("<f", wanted))[0]
        return echo.value == f32 or (math.isnan(echo.value) and math.isnan(f32))
