"""What active faults do to a stream: a sensor unit's samples, or the HIL link's frames.

Both are pure and deterministic: their randomness comes from a ``random.Random`` the schedule seeds from
the run's seed and the fault's id, so a run is reproduced from its logged seed.
"""
from __future__ import annotations

import random
from collections import deque
from typing import Sequence

from .catalogue import Fault
from .wind import gauss_stream

NAN = float("nan")
_TRIPLES = frozenset({"accel", "gyro", "mag", "odometry"})        # units whose samples are 3 values
_OFFSET_KINDS = frozenset({"sensor_bias", "sensor_drift", "sensor_noise", "gps_jump", "gps_degrade", "gps_fix_loss"})


class SensorChannel:
    """The faults of one sensor unit, applied to each sample it produces, in this order: delay (the
    sample from N samples ago), stuck (the first sample after the onset, held), bias step and drift, extra
    noise, garbage, off (no sample at all). GPS-only kinds are kept as fields the GPS sensor reads. A GPS
    sample is its position and velocity (N, E, D, vN, vE, vD): bias and drift act on the position, the
    others on both."""

    def __init__(self, unit: str):
        self.unit = unit
        self.faults: list[tuple[Fault, float, random.Random]] = []    # (fault, onset plant time, rng)
        self.off = False
        self._stuck: tuple | None = None
        self._stuck_on = False
        self._delay: deque | None = None
        self.fix_lost = False
        self.jump = (0.0, 0.0, 0.0)
        self.degrade: tuple[int, int] | None = None       # (fix_type, satellites)
        self._normal: dict[str, object] = {}              # fault id -> its rng's gauss draws (gauss_stream)
        self._pre: dict[str, list] = {}                   # fault id -> [its next sample's noise, drawn ahead]
        self._offsets = None
        self.noise_ahead: tuple = ()

    def add(self, fault: Fault, t: float, rng: random.Random) -> None:
        self.faults.append((fault, t, rng))
        if fault.kind == "sensor_noise":
            self._normal[fault.id] = gauss_stream(rng).__next__
            self._pre[fault.id] = [None]
        self._refresh()

    def remove(self, fault_id: str) -> None:
        self.faults = [f for f in self.faults if f[0].id != fault_id]
        self._normal.pop(fault_id, None)
        self._pre.pop(fault_id, None)
        self._refresh()

    def _refresh(self) -> None:
        kinds = {f.kind for f, _, _ in self.faults}
        self.off = "sensor_off" in kinds
        if "sensor_stuck" not in kinds:
            self._stuck, self._stuck_on = None, False
        else:
            self._stuck_on = True
        delays = [f.params["samples"] for f, _, _ in self.faults if f.kind == "sensor_delay"]
        if not delays:
            self._delay = None
        elif self._delay is None or self._delay.maxlen != max(delays) + 1:
            self._delay = deque(maxlen=max(delays) + 1)
        self.fix_lost = "gps_fix_loss" in kinds
        jx = jy = jz = 0.0
        for f, _, _ in self.faults:
            if f.kind == "gps_jump":
                jx, jy, jz = jx + f.params["offset_ned"][0], jy + f.params["offset_ned"][1], jz + f.params["offset_ned"][2]
        self.jump = (jx, jy, jz)
        deg = [(f.params["fix_type"], f.params["satellites"]) for f, _, _ in self.faults if f.kind == "gps_degrade"]
        self.degrade = (min(d[0] for d in deg), min(d[1] for d in deg)) if deg else None
        # only offsets (bias, drift, noise; the GPS kinds act in the GPS sensor): a 3-value sample takes
        # the short path, the same additions in the same order
        self._offsets = None
        if kinds <= _OFFSET_KINDS:
            self._offsets = tuple(
                (0, f.params["bias"], None, None) if f.kind == "sensor_bias" else
                (1, f.params["rate"], t0, None) if f.kind == "sensor_drift" else
                (2, self._normal[f.id], f.params["sigma"], self._pre[f.id])
                for f, t0, _ in self.faults if f.kind in ("sensor_bias", "sensor_drift", "sensor_noise"))

        # noise drawn ahead (prefetch): the units of three values
        self.noise_ahead = tuple((self._pre[f.id], self._normal[f.id], f.params["sigma"])
                                 for f, _, _ in self.faults if f.kind == "sensor_noise") if self.unit in _TRIPLES else ()

    def prefetch(self) -> None:
        """Draw the noise of the unit's next sample now (off the sample's path): the same draws of the
        same stream in the same order, kept until a sample takes them (noise_ahead: none to draw)."""
        for slot, a, s in self.noise_ahead:
            if slot[0] is None:
                slot[0] = (0.0 + a() * s, 0.0 + a() * s, 0.0 + a() * s)

    @property
    def active(self) -> bool:
        return bool(self.faults)

    def apply(self, t: float, values: Sequence[float]) -> tuple | None:
        """The sample the unit reports at plant time t for the true-plus-noise `values`; None when off."""
        plan = self._offsets
        if plan is not None and len(values) == 3:
            x, y, z = values
            for code, a, b, drawn in plan:
                if code == 0:
                    x, y, z = x + a[0], y + a[1], z + a[2]
                elif code == 1:
                    dt = t - b
                    x, y, z = x + a[0] * dt, y + a[1] * dt, z + a[2] * dt
                elif drawn[0] is not None:
                    (dx, dy, dz), drawn[0] = drawn[0], None
                    x, y, z = x + dx, y + dy, z + dz
                else:
                    x += 0.0 + a() * b
                    y += 0.0 + a() * b
                    z += 0.0 + a() * b
            return (x, y, z)
        v = tuple(values)
        if self._delay is not None:
            self._delay.append(v)
            v = self._delay[0]
        if self._stuck_on:
            if self._stuck is None:
                self._stuck = v
            v = self._stuck
        n = len(v)
        out = list(v)
        garbage = None
        for f, t0, rng in self.faults:
            k = f.kind
            if k == "sensor_bias":                  # on the first three values (a GPS: its position)
                b = f.params["bias"]
                for i in range(n if n < 3 else 3):
                    out[i] += b[i]
            elif k == "sensor_drift":
                r, dt = f.params["rate"], t - t0
                for i in range(n if n < 3 else 3):
                    out[i] += r[i] * dt
            elif k == "sensor_noise":
                s = f.params["sigma"]
                normal = self._normal[f.id]          # rng.gauss(0.0, s)'s numbers, drawn cheaper
                drawn = self._pre[f.id]
                if drawn[0] is not None:             # drawn ahead (prefetch): those first
                    for i in range(3):
                        out[i] += drawn[0][i]
                    drawn[0] = None
                    continue
                for i in range(n):
                    out[i] += 0.0 + normal() * s
            elif k == "sensor_garbage":
                garbage = (f, rng)
        if garbage is not None:
            f, rng = garbage
            if f.params["values"] == "nan":
                out = [NAN] * n
            else:
                s = f.params["scale"]
                out = [rng.uniform(-s, s) for _ in range(n)]
        return None if self.off else tuple(out)


class LinkChannel:
    """The faults of one direction of the HIL link. `push(frame)` takes the frame the sender would send
    now and returns the frames that go out now (none, it, a duplicate, or an earlier one): drop with p,
    delay by N frames (the queue fills first: nothing goes out for the first N), duplicate with p, and swap
    with the next frame with p. `frames` counts, per fault, the frames it acted on."""

    def __init__(self, direction: str):
        self.direction = direction
        self.faults: list[tuple[Fault, random.Random]] = []
        self._queue: deque = deque()
        self._held = None
        self.dropped = self.duplicated = self.reordered = 0
        self.frames: dict[str, int] = {}        # fault id -> frames it dropped, delayed, duplicated or swapped
        self._simple = None                     # drops and duplicates only: (drops, duplicates) as draws

    def add(self, fault: Fault, rng: random.Random) -> None:
        self.faults.append((fault, rng))
        self._replan()

    def _replan(self) -> None:
        """Drops and duplicates only (the usual case): push takes a short path, the same draws in the same
        order."""
        self._simple = None
        if all(f.kind in ("link_drop", "link_duplicate") for f, _ in self.faults):
            self._simple = tuple(tuple((f.id, rng.random, f.params["p"]) for f, rng in self.faults if f.kind == kind)
                                 for kind in ("link_drop", "link_duplicate"))

    def remove(self, fault_id: str) -> list:
        """Clear one fault; what its delay or reordering still holds is released in order."""
        self.faults = [f for f in self.faults if f[0].id != fault_id]
        self._replan()
        if any(f.kind in ("link_delay", "link_reorder") for f, _ in self.faults):
            return []
        out = list(self._queue)
        self._queue.clear()
        if self._held is not None:
            out.append(self._held)
            self._held = None
        return out

    def remove_all(self) -> list:
        self.faults = []
        return self.remove("")

    @property
    def active(self) -> bool:
        return bool(self.faults)

    def push(self, frame) -> list:
        simple = self._simple
        if simple is not None and not self._queue and self._held is None:
            drops, duplicates = simple
            for fid, draw, p in drops:
                if draw() < p:
                    self.dropped += 1
                    self.frames[fid] = self.frames.get(fid, 0) + 1
                    return []
            out = [frame]
            for fid, draw, p in duplicates:
                if draw() < p:
                    self.duplicated += 1
                    self.frames[fid] = self.frames.get(fid, 0) + 1
                    out = out + [frame]
            return out
        delay = 0
        delayer = None
        touched = self.frames
        for f, rng in self.faults:
            k = f.kind
            if k == "link_drop" and rng.random() < f.params["p"]:
                self.dropped += 1
                touched[f.id] = touched.get(f.id, 0) + 1
                return []
            if k == "link_delay" and f.params["samples"] > delay:
                delay, delayer = f.params["samples"], f.id
        out = [frame]
        if delay:
            self._queue.append(frame)
            touched[delayer] = touched.get(delayer, 0) + 1
            out = []
            while len(self._queue) > delay:
                out.append(self._queue.popleft())
        for f, rng in self.faults:
            k = f.kind
            if k == "link_duplicate" and out and rng.random() < f.params["p"]:
                self.duplicated += 1
                touched[f.id] = touched.get(f.id, 0) + 1
                out = out + [out[-1]]
            elif k == "link_reorder":
                if self._held is not None:
                    out, self._held = out[:1] + [self._held] + out[1:], None
                elif out and rng.random() < f.params["p"]:
                    self.reordered += 1
                    touched[f.id] = touched.get(f.id, 0) + 1
                    self._held, out = out[0], out[1:]
        return out
