"""A frozen ODOMETRY position (estimation/position_watch.py, FS_ODOM_STALE_T) as a lost state source: the
watch as pure numbers, then the autopilot fed ODOMETRY frames whose position stops while the velocity
does not. Times are simulated; nothing reads a clock."""
import numpy as np
import pytest

from quav_autopilot.estimation.position_watch import MOVED_M, FrozenPosition
from quav_autopilot.runtime.supervisor import Mode

from odometry_flight import DT, odometry_flight


def f32(*xs):
    """The position as ODOMETRY carries it (float32) and the autopilot reads it back."""
    return tuple(float(np.float32(x)) for x in xs)


def test_a_moving_position_and_a_noise_free_hover_are_never_frozen():
    w = FrozenPosition(0.1)
    for k in range(5000):                       # 5 s along x at 0.3 m/s: the float32 position moves each sample
        t = k * DT
        assert w.update(t, f32(1.0 + 0.3 * t, 2.0, -2.0), (0.3, 0.0, 0.0))
    for k in range(5000, 15000):                # 10 s of hover: the same float32 position, velocity ~1e-7 m/s
        assert w.update(k * DT, f32(2.5, 2.0, -2.0), (1e-7, -1e-7, 0.0))
    assert not w.frozen


def test_a_position_that_stays_while_the_velocity_moves_is_frozen_after_the_timeout_until_it_changes():
    w = FrozenPosition(0.1)
    p = f32(1.0, 2.0, -2.0)
    assert w.update(0.0, p, (0.5, 0.0, 0.0))
    k = 1
    while w.update(k * DT, p, (0.5, 0.0, 0.0)):
        k += 1
    # the timeout passed (0.1 s) and the velocity moved the vehicle 0.05 m > 1 cm by then
    assert k == 101 and w.frozen and w.since == 0.0 and w.moved == pytest.approx(0.0505, abs=1e-9)
    assert not w.update((k + 1) * DT, p, (0.5, 0.0, 0.0))        # refused while it stays
    assert w.update((k + 2) * DT, f32(1.06, 2.0, -2.0), (0.5, 0.0, 0.0)) and not w.frozen   # moving again


def test_a_slow_vehicle_is_judged_when_the_velocity_has_moved_it_more_than_moved_m():
    w = FrozenPosition(0.1)
    p = f32(1.0, 2.0, -2.0)
    v = (0.0, 0.02, -0.01)                      # 2.2 cm/s: 1 cm after 0.447 s
    k = 0
    while w.update(k * DT, p, v):
        k += 1
    assert w.moved > MOVED_M and (k - 1) * DT * 0.02236 <= MOVED_M
    with pytest.raises(ValueError):
        FrozenPosition(0.0)


# ---------------------------------------------------------------------------------------- in the autopilot

def flight(stale_t, stuck_from=None, seconds=1.5):
    """Hovering 2 m up, armed in HOLD at 0.2 s (odometry_flight.py), the vehicle moving at 0.5 m/s along x
    from 0.5 s on; from `stuck_from` the position stays where it was (the plant's sensor_stuck on
    odometry), the velocity goes on. The failsafe events and the autopilot."""
    stuck = []

    def sample(t):
        x = 0.5 * max(0.0, t - 0.5)
        if stuck_from is not None and t >= stuck_from:
            stuck[:] = stuck or [x]
            x = stuck[0]
        return (x, 0.0, -2.0), (0.5 if t >= 0.5 else 0.0, 0.0, 0.0)
    return odometry_flight({"odom_stale_t": stale_t}, sample, seconds)


def test_a_frozen_odometry_position_in_flight_is_a_lost_state_source_and_the_descent_follows():
    events, ap = flight(0.1, stuck_from=0.8)
    frozen, lost = events[:2]
    assert frozen["name"] == "odometry_frozen" and frozen["phase"] == "entry"
    assert frozen["since"] == pytest.approx(0.8) and 0.1 < frozen["t"] - 0.8 <= 0.1 + DT + 1e-9
    assert frozen["moved_m"] > MOVED_M
    assert "odometry position frozen for 0.101 s" in frozen["text"]
    # the refused samples age the state: FS_STATE_TO (0.1 s) after the last one used, the descent
    assert lost["name"] == "state_loss" and lost["action"] == "descend"
    assert lost["since"] == pytest.approx(frozen["t"] - DT)
    assert lost["t"] - lost["since"] == pytest.approx(0.1, abs=DT + 1e-9)
    assert ap.failsafe.descending and ap.supervisor.mode == Mode.LAND
    assert ap.source_stats.frozen == round((1.5 - frozen["t"]) / DT) + 1     # every sample from the verdict on


def test_without_fs_odom_stale_t_or_without_a_freeze_nothing_happens():
    events, ap = flight(0.0, stuck_from=0.8)       # off: the frozen position is flown on (the old behaviour)
    assert events == [] and ap.supervisor.mode == Mode.HOLD and ap.source_stats.frozen == 0
    events, ap = flight(0.1)                       # a live source
    assert events == [] and ap.supervisor.mode == Mode.HOLD and ap.source_stats.frozen == 0
