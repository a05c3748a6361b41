"""Lateness statistics of a periodic loop (real-time mode): mean, p99 and max, in seconds."""
from __future__ import annotations


class Jitter:
    """Keeps a histogram of lateness in 10 us bins up to 100 ms (larger values go in the last bin)."""

    __slots__ = ("n", "total", "worst", "bins")
    BIN_S = 1e-5
    NBINS = 10000

    def __init__(self):
        self.n = 0
        self.total = 0.0
        self.worst = 0.0
        self.bins = [0] * self.NBINS

    def add(self, late_s: float) -> None:
        self.n += 1
        self.total += late_s
        if late_s > self.worst:
            self.worst = late_s
        i = int(late_s / self.BIN_S)
        self.bins[i if i < self.NBINS else self.NBINS - 1] += 1

    def quantile(self, q: float) -> float:
        if not self.n:
            return 0.0
        target = q * self.n
        acc = 0
        for i, c in enumerate(self.bins):
            acc += c
            if acc >= target:
                return (i + 1) * self.BIN_S
        return self.worst

    def as_dict(self) -> dict:
        return {"samples": self.n, "mean_s": self.total / self.n if self.n else 0.0,
                "p99_s": self.quantile(0.99), "max_s": self.worst}


class HoldStretches:
    """How stale the state grew while the loop kept running without a new one (each stretch of held
    periods, its oldest age: the period's time minus the time of the state the cascade last ran on). A
    plant stall shows as one long stretch; a paused autopilot (its periods skipped, not held) as none.
    Counts of stretches over 10 and 30 ms, and the longest."""

    __slots__ = ("over_10ms", "over_30ms", "longest_s", "_age")

    def __init__(self):
        self.over_10ms = 0
        self.over_30ms = 0
        self.longest_s = 0.0
        self._age: float | None = None

    def held(self, age_s: float) -> None:
        if self._age is None or age_s > self._age:
            self._age = age_s

    def stepped(self) -> None:
        d, self._age = self._age, None
        if d is None:
            return
        self.over_10ms += d >= 0.010
        self.over_30ms += d >= 0.030
        if d > self.longest_s:
            self.longest_s = d

    def as_dict(self) -> dict:
        return {"over_10ms": self.over_10ms, "over_30ms": self.over_30ms, "longest_s": round(self.longest_s, 6)}


class Backlog:
    """States the real-time loop passed over: each arrived while an older one was still waiting in the
    socket, so the control step ran once, on the newest (quav_autopilot/runner.py). Counts the states
    passed over, the bursts that had any, and the most in one burst."""

    __slots__ = ("passed", "bursts", "deepest", "_run")

    def __init__(self):
        self.passed = 0
        self.bursts = 0
        self.deepest = 0
        self._run = 0

    def passed_over(self) -> None:
        self._run += 1

    def drained(self) -> None:
        n, self._run = self._run, 0
        if n:
            self.passed += n
            self.bursts += 1
            if n > self.deepest:
                self.deepest = n

    def as_dict(self) -> dict:
        return {"passed_over": self.passed, "bursts": self.bursts, "deepest": self.deepest}
