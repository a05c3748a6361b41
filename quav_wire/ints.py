"""Integer message fields, clamped: whatever a value is (out of range, NaN, inf), what reaches
struct.pack fits its field, so no struct.error or OverflowError can escape an encoder.

Times: the vehicle's clock can show anything a uint64 time_usec can (2^64-1 us, 5.8e5 years); an int64
nanosecond field (TIMESYNC) ends at 9.2e15 us, so times saturate at the field's end.
"""
from __future__ import annotations

INT8 = (-(2 ** 7), 2 ** 7 - 1)
INT16 = (-(2 ** 15), 2 ** 15 - 1)
UINT16 = (0, 2 ** 16 - 1)
INT32 = (-(2 ** 31), 2 ** 31 - 1)
UINT32 = (0, 2 ** 32 - 1)
INT64 = (-(2 ** 63), 2 ** 63 - 1)
UINT64 = (0, 2 ** 64 - 1)


def clamp_int(value: float, lo: int, hi: int) -> int:
    """round(value) limited to [lo, hi]; NaN gives 0 (or the bound nearest to it)."""
    if value != value:
        value = 0
    if value <= lo:
        return lo
    if value >= hi:
        return hi
    return int(round(value))


def time_us(now_s: float) -> int:
    """A uint64 microsecond stamp of `now_s` [s]."""
    return clamp_int(now_s * 1e6, *UINT64)


def time_ns(now_s: float) -> int:
    """An int64 nanosecond stamp of `now_s` [s] (TIMESYNC), >= 0."""
    return clamp_int(now_s * 1e9, 0, INT64[1])


def boot_ms(now_s: float) -> int:
    """A uint32 time_boot_ms: milliseconds, wrapping as on a real autopilot (after 49.7 days)."""
    ms = now_s * 1e3
    return (int(ms) if 0.0 <= ms < 1.8e19 else clamp_int(ms, *UINT64)) & 0xFFFFFFFF
