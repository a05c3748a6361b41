"""The paper's five scenarios flown in one process, against its published results (paper_notes §5).

Every published peak must be matched or beaten (ours <= 1.1 x the paper's); with the estimator fed
back (S3, S5) the errors after 2 s must stay <= 1e-4 m and 1e-4 rad; the estimates must converge.
"""
import math

import pytest

from gcs_tools.offline import build_run, fly
from gcs_tools.paper_results import compare, paper_results

_cache: dict = {}


class EstimatorWatch:
    """Worst estimate deviations after given times."""

    def __init__(self):
        self.f_dev = 0.0
        self.tau_dev = 0.0
        self.mass_dev = 0.0

    def __call__(self, t, s, ref, ctrl, plant):
        est = ctrl.estimator
        if t >= 0.1:
            f = est.f_hat
            self.f_dev = max(self.f_dev, math.dist(f, (0.0, 0.0, 2.0)))
            self.tau_dev = max(self.tau_dev, max(abs(x - 0.05) for x in est.tau_hat))
        if t >= 0.2:
            self.mass_dev = max(self.mass_dev, abs(est.mass_hat - 0.975))


def flown(scenario):
    if scenario not in _cache:
        watch = EstimatorWatch()
        summary = fly(build_run(scenario, "as-simulated"), on_step=watch)
        _cache[scenario] = (summary, watch)
    return _cache[scenario]


@pytest.mark.parametrize("scenario", ["S1", "S2", "S3", "S4", "S5"])
def test_matches_or_beats_every_published_peak(scenario):
    summary, _ = flown(scenario)
    rows = compare(summary)
    assert len(rows) >= 12
    worse = [(name, ours, paper) for name, ours, paper, ratio in rows if ratio > 1.1]
    assert not worse, f"{scenario}: worse than the paper: {worse}"


@pytest.mark.parametrize("scenario", ["S3", "S5"])
def test_estimator_feedback_brings_errors_back_within_two_seconds(scenario):
    summary, _ = flown(scenario)
    assert max(summary["after_2s_peak"]["pos"]) <= 1e-4
    assert max(summary["after_2s_peak"]["att"]) <= 1e-4


def test_s5_wrench_estimate_within_one_percent_from_0_1_s():
    _, watch = flown("S5")
    assert watch.f_dev <= 0.01 * 2.0
    assert watch.tau_dev <= 0.01 * 0.05


def test_s3_mass_estimate_within_half_a_percent_from_0_2_s():
    _, watch = flown("S3")
    assert watch.mass_dev <= 0.005 * 0.975


def test_without_feedback_the_disturbance_lingers():
    """S4 (no feedback) keeps errors near 1e-3 long after the step; S5 removes them (the paper's point)."""
    s4, _ = flown("S4")
    s5, _ = flown("S5")
    assert s4["after_2s_peak"]["pos"][2] > 5.0 * s5["after_2s_peak"]["pos"][2]
    assert s4["after_2s_peak"]["att"][0] > 10.0 * s5["after_2s_peak"]["att"][0]


def test_table_inertia_gives_ten_times_the_published_pitch_error():
    """Why the published results used Iy = 7.5e-2, not Table IV's 7.5e-3 (docs/paper_notes.md §1): under
    S4's torque the as-simulated set gives the published pitch peak, Table IV's about ten times it."""
    published = paper_results()["S4"]["att"][1]
    as_simulated = fly(build_run("S4", "as-simulated"), duration=2.0)["peak"]["att"][1]
    table = fly(build_run("S4", "table"), duration=2.0)["peak"]["att"][1]
    assert as_simulated == pytest.approx(published, rel=0.05)
    assert 8.0 < table / published < 12.0


def test_summary_shape():
    s, _ = flown("S1")
    for key in ("peak", "rms"):
        assert set(s[key]) == {"pos", "vel", "att"} and all(len(v) == 3 for v in s[key].values())
    assert set(s["after_2s_peak"]) == {"pos", "att"}
    assert s["duration_s"] == pytest.approx(150.0)
    assert 6.0 < s["thrust_n"][0] <= s["thrust_n"][1] < 7.0
    assert 200.0 < s["rotor_rad_s"][0] <= s["rotor_rad_s"][1] < 320.0
    assert s["final"]["mass_kg"] == pytest.approx(0.65, rel=1e-6)
