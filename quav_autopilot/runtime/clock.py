"""The run's clock. In lockstep it is the plant's HIL_SENSOR.time_usec and nothing else; in real time it
is the host's monotonic clock (read here, in the runtime, never in control code).

Sample stamps are untrusted: one that goes back is refused (a plant restart is reported, not followed);
one more than MAX_FORWARD_JUMP_US ahead of the last accepted stamp is dropped and counted (`jumps`),
never taken as the new time. The limit: consecutive samples are one plant step apart (1 ms here, 4 ms
for PX4's simulators); a lockstep plant cannot move on without our reply, and a free-running one that
stalls re-bases its own clock (quav_sitl_plant) or is mapped continuously (SampleClockSync). 1 s of
simulated time is 10x the state timeout and 250-1000 steps: no sample of the flight in progress is that
far ahead. A remote whose clock really did leap is followed once REBASE_SAMPLES consecutive dropped
stamps agree with each other (each within the limit of the one before, none going back), with no
accepted sample in between (counted `rebases`): one stray sample, or a few, never move the clock.
The first sample sets the time base wherever it is.
"""
from __future__ import annotations

import time

MAX_FORWARD_JUMP_US = 1_000_000     # a stamp further ahead of the last accepted one is dropped
REBASE_SAMPLES = 50                 # consecutive, mutually consistent dropped stamps that re-base the clock


class _JumpFilter:
    """The forward-jump rule shared by SimClock and SampleClockSync (see the module doc)."""

    __slots__ = ("jumps", "rebases", "_cand_us", "_cand_n")

    def __init__(self):
        self.jumps = self.rebases = 0
        self._cand_us: int | None = None
        self._cand_n = 0

    def refused(self, stamp_us: int) -> bool:
        """A stamp too far ahead: True (dropped, counted) unless it completes a re-base."""
        c = self._cand_us
        n = self._cand_n + 1 if c is not None and c <= stamp_us <= c + MAX_FORWARD_JUMP_US else 1
        if n >= REBASE_SAMPLES:
            self.rebases += 1
            self._cand_us, self._cand_n = None, 0
            return False
        self.jumps += 1
        self._cand_us, self._cand_n = stamp_us, n
        return True


class SimClock:
    """Simulated time set from HIL samples; must not go backwards (a reset of the plant is reported)."""

    __slots__ = ("now_us", "backwards", "_started", "_jump")

    def __init__(self):
        self.now_us = 0
        self.backwards = 0
        self._started = False
        self._jump = _JumpFilter()

    def set(self, time_usec: int) -> bool:
        """Advance to a sample's time; False (and counted) if it would go backwards or jump too far ahead."""
        now = self.now_us
        if time_usec < now:
            self.backwards += 1
            return False
        if time_usec - now > MAX_FORWARD_JUMP_US and self._started and self._jump.refused(time_usec):
            return False
        self.now_us = time_usec
        self._started = True
        self._jump._cand_n = 0          # an accepted sample breaks any run towards a re-base
        return True

    @property
    def jumps(self) -> int:
        return self._jump.jumps

    @property
    def rebases(self) -> int:
        return self._jump.rebases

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
    now runs. Only a remote clock that goes backwards (the plant restarted) starts the mapping again.
    A stamp more than MAX_FORWARD_JUMP_US ahead of the last one is dropped (None, counted `jumps`):
    taken, it would pull the offset down by the jump for good (see the module doc for re-basing)."""

    __slots__ = ("offset_us", "drift_us", "resets", "lag_us", "max_lag_us", "_last_remote", "_jump")

    def __init__(self, drift_us: float = 0.05):
        self.offset_us: float | None = None
        self.drift_us = drift_us
        self.resets = 0
        self.lag_us = 0.0           # receipt - mapped time of the latest sample
        self.max_lag_us = 0.0
        self._last_remote: int | None = None
        self._jump = _JumpFilter()

    @property
    def jumps(self) -> int:
        return self._jump.jumps

    @property
    def rebases(self) -> int:
        return self._jump.rebases

    def local_us(self, remote_us: int, receipt_us: int) -> float | None:
        """The remote stamp on our clock; None for a stamp dropped as a forward jump."""
        seen = receipt_us - remote_us
        off = self.offset_us
        last = self._last_remote
        rebase = False
        if last is not None and remote_us - last > MAX_FORWARD_JUMP_US:
            if self._jump.refused(remote_us):
                return None
            rebase = True               # the remote's new time base held: map it afresh
        else:
            self._jump._cand_n = 0
        if off is None or rebase or (last is not None and remote_us < last):
            if off is not None:
                self.resets += 1        # the remote clock went back (plant restarted) or re-based: start again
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
