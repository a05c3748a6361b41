"""The run's clock. In lockstep it is the plant's HIL_SENSOR.time_usec and nothing else; in real time it
is the host's monotonic clock (read here, in the runtime, never in control code)."""
from __future__ import annotations

import time


class SimClock:
    """Simulated time set from HIL samples; must not go backwards (a reset of the plant is reported)."""

    __slots__ = ("now_us", "backwards")

    def __init__(self):
        self.now_us = 0
        self.backwards = 0

    def set(self, time_usec: int) -> bool:
        """Advance to a sample's time; False (and counted) if it would go backwards."""
        if time_usec < self.now_us:
            self.backwards += 1
            return False
        self.now_us = time_usec
        return True

    @property
    def now(self) -> float:
        return self.now_us * 1e-6


class MonotonicClock:
    """Host time since the clock was made, in the same shape as SimClock."""

    __slots__ = ("_t0", "backwards")

    def __init__(self):
        self._t0 = time.monotonic_ns()
        self.backwards = 0

    @property
    def now_us(self) -> int:
        return (time.monotonic_ns() - self._t0) // 1000

    @property
    def now(self) -> float:
        return self.now_us * 1e-6


class SampleClockSync:
    """Maps a remote sample's own timestamp onto the local clock (real-time mode).

    local = remote + offset, with offset the smallest (local receipt - remote stamp) seen: the sample
    that travelled fastest bounds the true offset from above. The bound relaxes by `drift_us` per
    sample so that a remote clock running slightly slow is followed. Sample spacing then comes out
    exact (the remote's), free of the receipt jitter, which matters to anything that integrates over
    samples.

    A remote that stalled and slipped behind (a simulator re-basing its clock after the host paused
    it) is deliberately not followed by a jump: the mapped time stays continuous with the remote's, so
    a mission's reference does not leap ahead of the vehicle; ``lag_us`` says how far behind the remote
    now runs. Only a remote clock that goes backwards (the plant restarted) starts the mapping again."""

    __slots__ = ("offset_us", "drift_us", "resets", "lag_us", "max_lag_us", "_last_remote")

    def __init__(self, drift_us: float = 0.05):
        self.offset_us: float | None = None
        self.drift_us = drift_us
        self.resets = 0
        self.lag_us = 0.0           # receipt - mapped time of the latest sample
        self.max_lag_us = 0.0
        self._last_remote: int | None = None

    def local_us(self, remote_us: int, receipt_us: int) -> float:
        seen = receipt_us - remote_us
        off = self.offset_us
        last = self._last_remote
        if off is None or (last is not None and remote_us < last):
            if off is not None:
                self.resets += 1        # the remote clock went back (plant restarted): start again
            off = seen
        else:
            off = min(off + self.drift_us, seen)
        self.offset_us = off
        self._last_remote = remote_us
        lag = seen - off
        self.lag_us = lag
        if lag > self.max_lag_us:
            self.max_lag_us = lag
        return remote_us + off
