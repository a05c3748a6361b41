"""Fixed-rate work driven by the run's clock (simulated time in lockstep, monotonic time otherwise).

Time is kept in integer microseconds so that rates never drift; a group that falls behind (a late
sample in real time) runs once and re-aligns to its grid instead of bursting to catch up.
"""
from __future__ import annotations


class RateGroup:
    __slots__ = ("name", "period_us", "next_us", "runs", "skipped")

    def __init__(self, name: str, hz: float):
        if not hz > 0.0:
            raise ValueError(f"rate group {name!r}: rate must be positive, got {hz!r}")
        self.name = name
        self.period_us = max(1, int(round(1e6 / hz)))
        self.next_us: int | None = None
        self.runs = 0
        self.skipped = 0

    def due(self, now_us: int) -> bool:
        """True once per period; the first call is always due."""
        nxt = self.next_us
        if nxt is None:
            self.next_us = now_us + self.period_us
            self.runs += 1
            return True
        if now_us < nxt:
            return False
        late = (now_us - nxt) // self.period_us
        self.skipped += late
        self.next_us = nxt + (late + 1) * self.period_us
        self.runs += 1
        return True

    def reset(self) -> None:
        self.next_us = None
