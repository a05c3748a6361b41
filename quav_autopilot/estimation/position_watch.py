"""A frozen ODOMETRY position: the source still sends, its velocity says the vehicle moves, but the
position it reports does not change (the plant's `sensor_stuck` on odometry freezes the position alone;
a mocap or VIO system that lost track can do the same).

The position is compared bit for bit with the previous sample's (ODOMETRY carries float32, so a live
source changes it as soon as the vehicle moves by one float32 step: under 1e-6 m within 8 m of the
origin, under 8 mm within 100 km). While it stays the same, the source's own velocity is integrated.
The position counts as frozen once it has stayed the same for longer than `timeout` (FS_ODOM_STALE_T)
and the velocity has meanwhile moved the vehicle more than MOVED_M: a hovering vehicle with noise-free
sensors may report the same float32 position for seconds, but then its velocity moved it by about as
little. A frozen source's samples are refused until the position changes again, so the state estimate
ages and the state-loss failsafe (FS_STATE_TO, FS_STATE_ACT: runtime/failsafe.py) takes over.

Not covered: a source frozen whole, velocity included, at a velocity near zero (nothing in the sample
then says the vehicle moves), and a frozen position with noise added after the freeze.
"""
from __future__ import annotations

from math import sqrt

MOVED_M = 0.01      # m the velocity must have moved the vehicle while the position stayed the same


class FrozenPosition:
    """See the module doc. timeout [s] > 0."""

    __slots__ = ("timeout", "refusing", "since", "moved", "_p", "_t", "_dx", "_dy", "_dz")

    def __init__(self, timeout: float):
        if not timeout > 0.0:
            raise ValueError(f"frozen-position timeout must be > 0 s, got {timeout!r}")
        self.timeout = timeout
        self.refusing = False       # the last sample was refused: the position is frozen
        self.since = 0.0            # time of the first sample with the current position
        self.moved = 0.0            # m the velocity moved the vehicle since then (updated when judged)
        self._p = None
        self._t = 0.0
        self._dx = self._dy = self._dz = 0.0

    @property
    def frozen(self) -> bool:
        """The position is judged frozen: the source's samples are refused (`refusing`)."""
        return self.refusing

    def update(self, t: float, p: tuple, v: tuple) -> bool:
        """A sample at t [s] with position p [m] and velocity v [m/s]: True when it may be used."""
        if p != self._p:                    # a new position: the source is alive
            self._p, self._t, self.since = p, t, t
            self._dx = self._dy = self._dz = 0.0
            self.refusing = False
            return True
        dt = t - self._t
        self._t = t
        self._dx += v[0] * dt
        self._dy += v[1] * dt
        self._dz += v[2] * dt
        if self.refusing:
            return False
        if t - self.since > self.timeout:
            self.moved = sqrt(self._dx * self._dx + self._dy * self._dy + self._dz * self._dz)
            if self.moved > MOVED_M:
                self.refusing = True
                return False
        return True
