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
