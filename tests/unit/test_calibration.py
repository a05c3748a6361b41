"""IMU calibration: the averaging core (estimation/calibration.py) and the long-command state machine
(runtime/calibration.py), without a link or a plant."""
import math
import random

import pytest

from quav_autopilot.estimation.calibration import ImuCalibration, still_specific_force
from quav_autopilot.runtime.calibration import CalibrationService, kind_of

G = 9.81
DT = 0.001
IN_PROGRESS, ACCEPTED, TEMP_REJECTED, DENIED, FAILED, CANCELLED = 5, 0, 1, 2, 4, 6


def still_samples(n, gyro_bias=(0.0, 0.0, 0.0), accel_bias=(0.0, 0.0, 0.0), noise=0.0, t0=0.0, seed=1, q=None):
    rng = random.Random(seed)
    f = still_specific_force(q or (1.0, 0.0, 0.0, 0.0), G)
    for k in range(n):
        yield (t0 + k * DT, tuple(f[i] + accel_bias[i] + rng.gauss(0, 10 * noise) for i in range(3)),
               tuple(gyro_bias[i] + rng.gauss(0, noise) for i in range(3)))


def tilted(roll, pitch):
    cr, sr, cp, sp = math.cos(roll / 2), math.sin(roll / 2), math.cos(pitch / 2), math.sin(pitch / 2)
    return (cr * cp, sr * cp, cr * sp, -sr * sp)


# --- the averaging core ---------------------------------------------------------------------------------

def test_still_specific_force_level_and_tilted():
    assert still_specific_force((1.0, 0.0, 0.0, 0.0), G) == pytest.approx((0.0, 0.0, -G))
    # pitched nose-up by 0.1 rad: gravity shows along body x (FRD: +x forward gets -g sin(-pitch)...)
    fx, fy, fz = still_specific_force(tilted(0.0, 0.1), G)
    assert fx == pytest.approx(G * math.sin(0.1)) and fy == pytest.approx(0.0, abs=1e-12)
    assert fz == pytest.approx(-G * math.cos(0.1))
    assert math.dist((0, 0, 0), still_specific_force(tilted(0.3, -0.2), G)) == pytest.approx(G)


def test_gyro_offsets_are_the_mean_rate_within_the_noise():
    bias = (0.02, -0.015, 0.03)
    cal = ImuCalibration("gyro", 2.0)
    for t, a, w in still_samples(2001, gyro_bias=bias, noise=0.005):
        cal.add(t, a, w)
    assert cal.done and cal.progress == 1.0 and cal.failure is None
    # 2000 samples of 0.005 rad/s noise: the mean is good to ~1e-4
    assert cal.offsets() == pytest.approx(bias, abs=5e-4)
    assert cal.std == pytest.approx((0.005,) * 3, rel=0.1)


def test_accel_offsets_use_the_attitude_the_vehicle_sits_at():
    bias = (0.3, -0.2, 0.15)
    q = tilted(0.05, -0.08)
    for attitude, expect_ok in ((q, True), ((1.0, 0.0, 0.0, 0.0), False)):
        cal = ImuCalibration("accel", 1.0, g=G, attitude=attitude)
        for t, a, w in still_samples(1001, accel_bias=bias, noise=0.002, q=q):
            cal.add(t, a, w)
        if expect_ok:
            assert cal.offsets() == pytest.approx(bias, abs=2e-3)
        else:       # assuming level on a 5 / 8 degree slope puts the slope into the offsets
            assert cal.offsets()[0] == pytest.approx(bias[0] + G * math.sin(-0.08), abs=0.05)


def test_motion_fails_the_run_and_says_so():
    cal = ImuCalibration("gyro", 2.0)
    for k, (t, a, w) in enumerate(still_samples(2001, noise=0.002)):
        if 800 <= k < 1000:
            w = (0.5, 0.0, 0.0)           # someone bumps the vehicle
        cal.add(t, a, w)
    assert cal.failure is not None and "moved" in cal.failure
    with pytest.raises(ValueError, match="moved"):
        cal.offsets()


def test_offsets_beyond_the_parameter_range_are_refused():
    cal = ImuCalibration("accel", 0.5)
    for t, a, w in still_samples(501, accel_bias=(0.0, 4.0, 0.0)):
        cal.add(t, a, w)
    with pytest.raises(ValueError, match="beyond"):
        cal.offsets()


def test_missing_repeated_and_non_finite_samples_do_not_count():
    cal = ImuCalibration("gyro", 0.1)
    cal.add(0.0, (0.0, 0.0, -G), None)              # no gyro in this message
    assert cal.n == 0 and cal.skipped == 0 and cal.progress == 0.0
    cal.add(0.0, (0.0, 0.0, -G), (0.01, 0.0, 0.0))
    cal.add(0.0, (0.0, 0.0, -G), (9.0, 9.0, 9.0))   # same time again: a repeat
    cal.add(0.001, (0.0, 0.0, -G), (math.nan, 0.0, 0.0))
    assert cal.n == 1 and cal.skipped == 2
    with pytest.raises(ValueError, match="sampled"):
        cal.offsets()                               # not done yet
    with pytest.raises(ValueError):
        ImuCalibration("mag", 1.0)


# --- which calibration a command asks for ----------------------------------------------------------------

@pytest.mark.parametrize("params, kind, words", [
    ((1, 0, 0, 0, 0, 0, 0), "gyro", ""),
    ((0, 0, 0, 0, 4, 0, 0), "accel", ""),
    ((0, 0, 0, 0, 0, 0, 0), "cancel", ""),
    ((math.nan,) * 7, "cancel", ""),
    ((0, 0, 0, 0, 1, 0, 0), None, "turned by hand"),
    ((0, 1, 0, 0, 0, 0, 0), None, "magnetometer"),
    ((0, 0, 1, 0, 0, 0, 0), None, "barometer"),
    ((1, 0, 0, 0, 4, 0, 0), None, "one sensor at a time"),
    ((0, 0, 0, 0, 0, 0, 1), None, "param7=1"),
])
def test_kind_of_the_command_parameters(params, kind, words):
    got, why = kind_of(params)
    assert got == kind
    assert words in why


# --- the service --------------------------------------------------------------------------------------------

class Harness:
    def __init__(self, gyro_s=1.0, accel_s=1.0):
        self.params: dict[str, float] = {}
        self.texts: list[tuple[str, int]] = []
        self.is_armed = False
        self.q = (1.0, 0.0, 0.0, 0.0)
        self.refuse: str | None = None
        self.svc = CalibrationService(set_params=self.set_params, say=lambda t, s: self.texts.append((t, s)),
                                      armed=lambda: self.is_armed, attitude=lambda: self.q,
                                      config={"gyro_cal_s": gyro_s, "accel_cal_s": accel_s})
        self.t = 0.0

    def set_params(self, values, now):
        if self.refuse:
            return self.refuse
        self.params.update(values)
        return None

    def feed(self, seconds, **kw):
        """Samples at 1 kHz, polling every 4 ms as the link does; the polls' answers."""
        polls = []
        for t, a, w in still_samples(int(round(seconds / DT)), t0=self.t, **kw):
            self.t = t + DT
            if self.svc.active:
                self.svc.sample(t, a, w)
            if round(t / DT) % 4 == 0:
                polls.append(self.svc.poll(t))
        return polls

    def said(self):
        return [t for t, _ in self.texts]


def test_a_gyro_run_reports_progress_then_sets_the_parameters_and_speaks_px4s_protocol():
    h = Harness(gyro_s=1.0)
    assert h.svc.request((1, 0, 0, 0, 0, 0, 0), 0.0) == (IN_PROGRESS, "")
    assert h.svc.running == "gyro" and h.svc.active
    polls = h.feed(1.2, gyro_bias=(0.01, 0.02, -0.03), noise=0.001)
    finals = [(k, r, p) for k, (r, p) in enumerate(polls) if r is not None]
    assert [f[1:] for f in finals] == [(ACCEPTED, 100)]
    progress = [p for r, p in polls[:finals[0][0]]]
    assert progress == sorted(progress) and 0 <= progress[0] < 5 and progress[-1] >= 95
    assert all(r is None and p == 0 for r, p in polls[finals[0][0] + 1:])     # and then nothing
    assert h.svc.running is None and not h.svc.active
    assert h.params == pytest.approx({"CAL_GYRO0_XOFF": 0.01, "CAL_GYRO0_YOFF": 0.02, "CAL_GYRO0_ZOFF": -0.03},
                                     abs=2e-4)
    said = h.said()
    assert said[0] == "[cal] calibration started: 2 gyro"
    assert [t for t in said if t.startswith("[cal] progress")] == [f"[cal] progress <{p}>" for p in range(10, 100, 10)]
    assert said[-1] == "[cal] calibration done: gyro"
    assert h.svc.results == {"gyro:done": 1}
    assert h.svc.poll(h.t) == (None, 0)              # nothing running any more


def test_busy_armed_unsupported_and_no_attitude_are_refused_with_reasons():
    h = Harness()
    h.is_armed = True
    assert h.svc.request((1, 0, 0, 0, 0, 0, 0), 0.0) == (DENIED, "calibration: disarm first")
    h.is_armed = False
    h.q = None
    r, why = h.svc.request((0, 0, 0, 0, 4, 0, 0), 0.0)
    assert r == DENIED and "attitude" in why
    assert h.svc.request((1, 0, 0, 0, 0, 0, 0), 0.0)[0] == IN_PROGRESS      # gyro needs no attitude
    r, why = h.svc.request((0, 0, 0, 0, 4, 0, 0), 0.0)
    assert r == TEMP_REJECTED and "gyro calibration in progress" in why
    assert h.svc.request((0, 1, 0, 0, 0, 0, 0), 0.0)[0] == DENIED
    assert h.svc.running == "gyro"                                         # still the first one


def test_cancel_ends_the_run_with_cancelled_and_changes_nothing():
    h = Harness(gyro_s=1.0)
    assert h.svc.request((0,) * 7, 0.0) == (ACCEPTED, "calibration: none running")
    h.svc.request((1, 0, 0, 0, 0, 0, 0), 0.0)
    h.feed(0.3)
    assert h.svc.request((0,) * 7, h.t) == (ACCEPTED, "calibration: cancelling")
    assert not h.svc.active                     # no more samples wanted
    r, p = h.svc.poll(h.t)
    assert r == CANCELLED and 25 <= p <= 35
    assert h.params == {} and h.said()[-1] == "[cal] calibration cancelled"
    assert h.svc.request((1, 0, 0, 0, 0, 0, 0), h.t)[0] == IN_PROGRESS     # free for the next one


def test_failures_moved_no_samples_and_a_refused_parameter():
    h = Harness(gyro_s=1.0)
    h.svc.request((1, 0, 0, 0, 0, 0, 0), 0.0)
    polls = h.feed(0.5, noise=0.2)                                         # shaking
    assert [r for r, _ in polls if r is not None] == [FAILED] and h.svc.running is None
    assert "moved" in h.said()[-1] and h.params == {}
    # no samples: the run times out in vehicle time (1 s without a new one)
    h.svc.request((1, 0, 0, 0, 0, 0, 0), 10.0)
    assert h.svc.poll(10.5) == (None, 0)
    assert h.svc.poll(11.1)[0] == FAILED and h.said()[-1] == "[cal] calibration failed: no IMU samples"
    # the store refuses the result: failed, saying why
    h.refuse = "CAL_GYRO0_XOFF out of range"
    h.svc.request((1, 0, 0, 0, 0, 0, 0), h.t)
    finals = [r for r, _ in h.feed(1.2) if r is not None]
    assert finals == [FAILED] and "out of range" in h.said()[-1]
    assert h.svc.results == {"gyro:failed": 3}
