"""An ODOMETRY position jump (estimation/position_gate.py, FS_ODOM_GATE): the gate as pure numbers, then
the autopilot fed ODOMETRY frames whose position jumps or turns to random values while it hovers. Times
are simulated; nothing reads a clock."""
import math
import random

import pytest

from quav_autopilot.estimation.position_gate import A_MAX, PositionGate
from quav_autopilot.runtime.supervisor import Mode

from odometry_flight import DT, odometry_flight


def test_fast_and_hard_manoeuvres_pass():
    g = PositionGate(1.0)
    x = v = 0.0
    for k in range(4000):                  # from rest to 40 m/s at 10 m/s^2, then reversing at 2 g
        a = 10.0 if k < 2000 else -2 * 9.81
        v += a * DT
        x += v * DT
        assert g.update(k * DT, (x, 0.0, -2.0), (v, 0.0, 0.0)), k
    assert not g.refusing


def test_a_jump_is_refused_and_the_source_is_taken_again_once_consistent():
    g = PositionGate(1.0)
    for k in range(100):
        assert g.update(k * DT, (0.0, 0.0, -2.0), (0.0, 0.0, 0.0))
    # a 1.5 m step: refused while the radius (1 m + 15 m/s^2 dt^2) stays under it
    k = 100
    while not g.update(k * DT, (1.5, 0.0, -2.0), (0.0, 0.0, 0.0)):
        k += 1
    dt = (k - 99) * DT
    assert 1.0 + 0.5 * A_MAX * (dt - DT) ** 2 < 1.5 <= 1.0 + 0.5 * A_MAX * dt ** 2
    assert not g.refusing
    # back where it was: a jump again; then a position consistent with neither the prediction
    assert not g.update((k + 1) * DT, (-1.0, 0.0, -2.0), (0.0, 0.0, 0.0)) and g.refusing
    # within the radius but 2.5 m from the sample just before: still refused (not consistent yet)
    assert not g.update((k + 2) * DT, (1.5, 0.0, -2.0), (0.0, 0.0, 0.0))
    assert g.update((k + 3) * DT, (1.5, 0.0, -2.0), (0.0, 0.0, 0.0)) and not g.refusing
    with pytest.raises(ValueError):
        PositionGate(0.0)


def test_random_positions_are_never_taken_however_long_they_last():
    g = PositionGate(1.0)
    assert g.update(0.0, (0.0, 0.0, -2.0), (0.0, 0.0, 0.0))
    rng = random.Random(7)
    for k in range(1, 20001):                # 20 s of +-100 m garbage: the radius stops at 4.75 m
        p = tuple(rng.uniform(-100.0, 100.0) for _ in range(3))
        assert not g.update(k * DT, p, (0.0, 0.0, 0.0)), k


# ---------------------------------------------------------------------------------------- in the autopilot

def flight(gate_m, bad=None, seconds=1.0):
    """Hovering 2 m up, armed in HOLD at 0.2 s (odometry_flight.py); bad(t) -> a position replacing the
    true one (None: the true one). The failsafe events and the autopilot."""
    def sample(t):
        return (bad(t) if bad is not None else None) or (0.0, 0.0, -2.0), (0.0, 0.0, 0.0)
    return odometry_flight({"odom_gate_m": gate_m}, sample, seconds)


def _garbage(t0):
    rng = random.Random(3)
    return lambda t: tuple(rng.uniform(-100.0, 100.0) for _ in range(3)) if t >= t0 else None


def test_garbage_odometry_in_flight_is_refused_and_the_state_loss_descent_follows():
    events, ap = flight(1.0, _garbage(0.5))
    jump, lost = events[:2]
    assert jump["name"] == "odometry_jump" and jump["phase"] == "entry" and jump["t"] == pytest.approx(0.5)
    assert "jumped beyond 1.00 m" in jump["text"]
    # nothing of it reached the state: the last one used is the true hover, FS_STATE_TO before the descent
    assert ap.state.p == pytest.approx((0.0, 0.0, -2.0)) and ap.state.t == pytest.approx(0.499)
    assert lost["name"] == "state_loss" and lost["action"] == "descend"
    assert lost["t"] - lost["since"] == pytest.approx(0.1, abs=DT + 1e-9)
    assert ap.failsafe.descending and ap.supervisor.mode == Mode.LAND
    assert ap.source_stats.jumped == 501


def test_a_short_jump_is_ridden_out_and_off_or_clean_nothing_happens():
    events, ap = flight(1.0, lambda t: (3.0, 0.0, -2.0) if 0.5 <= t < 0.55 else None)
    assert [(e["name"], e["phase"]) for e in events] == [("odometry_jump", "entry"), ("odometry_jump", "exit")]
    # the 50 jumped samples, and the first true one after them (3 m from the one before: not consistent yet)
    assert ap.source_stats.jumped == 51 and events[1]["t"] == pytest.approx(0.551)
    assert ap.supervisor.mode == Mode.HOLD
    events, ap = flight(0.0, _garbage(0.5))        # off: the garbage is flown (the old behaviour)
    assert ap.source_stats.jumped == 0 and not math.isclose(ap.state.p[0], 0.0)
    events, ap = flight(1.0)
    assert events == [] and ap.source_stats.jumped == 0 and ap.supervisor.mode == Mode.HOLD
