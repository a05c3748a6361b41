"""IMU offset calibration on a still vehicle. Pure numbers, no I/O.

One `ImuCalibration` averages raw HIL_SENSOR samples over a span of sample time:
- "gyro": the offset is the mean body rate (a still vehicle turns at 0 rad/s);
- "accel": the offset is the mean specific force minus the one a still vehicle feels, R(q)^T (0, 0, -g)
  in body FRD for the attitude q it sits at (ArduPilot's "simple" calibration, which assumes level; here
  the attitude estimate is used, so a sloped pad does not bias it).
Motion spoils an average, so the spread of the samples is watched as they come: a standard deviation of
any gyro axis above `gyro_std_max` (or accel axis above `accel_std_max`) fails the run ("moved"), as does
an offset beyond the parameter's range. Non-finite samples are skipped and counted.
"""
from __future__ import annotations

import math

Vec3 = tuple[float, float, float]

KINDS = ("gyro", "accel")
MIN_SAMPLES = 50          # below this a spread says nothing; motion is judged from here on


def still_specific_force(q, g: float) -> Vec3:
    """Specific force [m/s^2, body FRD] of a vehicle at rest with attitude q = (w, x, y, z) (body -> NED)."""
    w, x, y, z = q
    # third row of R(q) (NED z in body axes) times -g
    return (-g * 2.0 * (x * z - w * y), -g * 2.0 * (y * z + w * x), -g * (1.0 - 2.0 * (x * x + y * y)))


class ImuCalibration:
    """Running average of one sensor over `duration_s` of sample time (see the module doc)."""

    __slots__ = ("kind", "duration_s", "expected", "std_max", "limit", "n", "skipped", "t0", "t_last",
                 "_mean", "_m2", "failure")

    def __init__(self, kind: str, duration_s: float, *, g: float = 9.81, attitude=(1.0, 0.0, 0.0, 0.0),
                 gyro_std_max: float = 0.05, accel_std_max: float = 0.5, gyro_limit: float = 1.0,
                 accel_limit: float = 3.0) -> None:
        if kind not in KINDS:
            raise ValueError(f"calibration kind must be one of {KINDS}, got {kind!r}")
        if not duration_s > 0.0:
            raise ValueError(f"calibration duration must be > 0 s, got {duration_s}")
        self.kind, self.duration_s = kind, float(duration_s)
        gyro = kind == "gyro"
        self.expected = (0.0, 0.0, 0.0) if gyro else still_specific_force(attitude, g)
        self.std_max = gyro_std_max if gyro else accel_std_max
        self.limit = gyro_limit if gyro else accel_limit
        self.n = 0
        self.skipped = 0
        self.t0: float | None = None
        self.t_last: float | None = None
        self._mean = [0.0, 0.0, 0.0]
        self._m2 = [0.0, 0.0, 0.0]
        self.failure: str | None = None

    def add(self, t: float, accel: Vec3, gyro: Vec3) -> None:
        """One raw sample at sample time t [s]: specific force [m/s^2] and body rates [rad/s], FRD (None:
        that sensor has no new sample in this message)."""
        if self.failure is not None or self.done:
            return
        v = gyro if self.kind == "gyro" else accel
        if v is None:                       # no new sample of this sensor in the message
            return
        if not (math.isfinite(t) and all(math.isfinite(c) for c in v)):
            self.skipped += 1
            return
        if self.t0 is None:
            self.t0 = t
        elif t <= self.t_last:
            self.skipped += 1               # a repeated or reordered sample adds nothing
            return
        self.t_last = t
        self.n += 1
        n, mean, m2 = self.n, self._mean, self._m2
        for i in range(3):                  # Welford: mean and spread in one pass
            d = v[i] - mean[i]
            mean[i] += d / n
            m2[i] += d * (v[i] - mean[i])
        if n >= MIN_SAMPLES:
            spread = max(self.std)
            if spread > self.std_max:
                unit = "rad/s" if self.kind == "gyro" else "m/s^2"
                self.failure = f"vehicle moved (spread {spread:.3f} {unit} > {self.std_max:g})"

    @property
    def std(self) -> Vec3:
        n = self.n
        return tuple(math.sqrt(m / (n - 1)) for m in self._m2) if n > 1 else (0.0, 0.0, 0.0)

    @property
    def progress(self) -> float:
        """Fraction of the span covered, 0..1."""
        if self.t0 is None:
            return 0.0
        return min(1.0, (self.t_last - self.t0) / self.duration_s)

    @property
    def done(self) -> bool:
        return self.t0 is not None and self.t_last - self.t0 >= self.duration_s

    def offsets(self) -> Vec3:
        """The measured offsets, once done; ValueError saying why when there are none."""
        if self.failure is not None:
            raise ValueError(self.failure)
        if not self.done:
            raise ValueError(f"only {self.progress:.0%} of {self.duration_s:g} s sampled")
        off = tuple(m - e for m, e in zip(self._mean, self.expected))
        worst = max(abs(c) for c in off)
        if worst > self.limit:
            hint = "" if self.kind == "gyro" else " (not level, or not still?)"
            raise ValueError(f"{self.kind} offset {worst:.3f} beyond +-{self.limit:g}{hint}")
        return off
