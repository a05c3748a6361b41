"""Tracking statistics of one flight, in the summary shape every run prints.

Fed once per control step with the tracking errors; `result()` gives the JSON-ready summary:
{"peak": {"pos", "vel", "att"}, "rms": {...}, "after_2s_peak": {"pos", "att"}, "thrust_n": [min, max],
 "rotor_rad_s": [min, max], "final": {"f_e", "tau_e", "mass_kg"}} (SI units, rad).
"""
from __future__ import annotations

from math import sqrt

Vec3 = tuple[float, float, float]


class TrackingStats:
    __slots__ = ("after", "n", "peak", "sq", "late", "thrust", "rotor", "final", "peak_time")

    def __init__(self, after_s: float = 2.0):
        self.after = after_s
        self.n = 0
        self.peak = [0.0] * 9          # pos xyz, vel xyz, att rpy
        self.peak_time = [0.0] * 9
        self.sq = [0.0] * 9
        self.late = [0.0] * 9
        self.thrust = [float("inf"), float("-inf")]
        self.rotor = [float("inf"), float("-inf")]
        self.final = {"f_e": [0.0, 0.0, 0.0], "tau_e": [0.0, 0.0, 0.0], "mass_kg": None}

    def add(self, t: float, e_pos: Vec3, e_vel: Vec3, e_att: Vec3, thrust: float, rotors) -> None:
        peak, sq, late, pt = self.peak, self.sq, self.late, self.peak_time
        is_late = t >= self.after
        for i, x in enumerate((*e_pos, *e_vel, *e_att)):
            a = x if x >= 0.0 else -x
            sq[i] += x * x
            if a > peak[i]:
                peak[i] = a
                pt[i] = t
            if is_late and a > late[i]:
                late[i] = a
        self.n += 1
        th = self.thrust
        if thrust < th[0]:
            th[0] = thrust
        if thrust > th[1]:
            th[1] = thrust
        lo, hi = min(rotors), max(rotors)
        r = self.rotor
        if lo < r[0]:
            r[0] = lo
        if hi > r[1]:
            r[1] = hi

    def set_final(self, f_e: Vec3, tau_e: Vec3, mass_kg: float) -> None:
        self.final = {"f_e": list(f_e), "tau_e": list(tau_e), "mass_kg": mass_kg}

    def result(self) -> dict:
        n = max(self.n, 1)
        rms = [sqrt(s / n) for s in self.sq]
        return {
            "peak": {"pos": self.peak[0:3], "vel": self.peak[3:6], "att": self.peak[6:9]},
            "peak_time_s": {"pos": self.peak_time[0:3], "vel": self.peak_time[3:6], "att": self.peak_time[6:9]},
            "rms": {"pos": rms[0:3], "vel": rms[3:6], "att": rms[6:9]},
            "after_2s_peak": {"pos": self.late[0:3], "att": self.late[6:9]},
            "thrust_n": list(self.thrust) if self.n else [0.0, 0.0],
            "rotor_rad_s": list(self.rotor) if self.n else [0.0, 0.0],
            "final": self.final,
            "samples": self.n,
        }
