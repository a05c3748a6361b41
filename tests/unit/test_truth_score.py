"""gcs_tools.truth_score: aligning the plant's truth with the autopilot's reference (rates, clock offsets,
gaps), exact peaks and RMS, the fallback when the full-rate records are missing, the estimator's error
against the true disturbance in its own frames, and the lost check at the full rate."""
from __future__ import annotations

import math

import numpy as np
import pytest

from gcs_tools import truth_score as ts
from gcs_tools.truth_check import judge_truth
from quav_autopilot.control.euler_model import qt_times, quaternion_from_euler
from quav_config.outcomes import OutcomeLimits, RunOutcome
from quav_sitl_plant.rotation import to_world
from quav_telemetry import LogWriter

DELTA = np.array([0.01, -0.02, 0.005])


def ref_at(t):
    """A reference linear in time: interpolation between its samples is exact."""
    t = np.asarray(t, dtype=float)
    return np.stack([0.5 * t, -0.25 * t + 1.0, np.full_like(t, -2.0)], axis=1)


def test_truth_and_reference_at_different_rates_and_clocks_align_exactly():
    offset = 0.0123                              # the autopilot's clock minus the plant's
    t = np.arange(0, 2001) * 1e-3                # plant: 1 kHz
    t_ref = np.arange(0, 501) * 4e-3 + offset    # autopilot: 250 Hz, on its own clock
    p = ref_at(t) + DELTA
    p[1000] += np.array([0.3, 0.0, 0.0])         # one known spike, at t = 1 s
    ref, ok = ts.align(t, p, t_ref, ref_at(t_ref - offset), offset)
    # bracketed from the reference's first sample (plant time 0) to its last (2.0): every sample
    assert ok.sum() == 2001
    err = p - ref
    s = ts.position_scores(t, err, ok)
    assert s["peak"]["pos"] == pytest.approx([0.31, 0.02, 0.005], abs=1e-12)
    assert s["peak_time_s"] == pytest.approx(1.0)
    n = 2001
    rms_x = math.sqrt(((n - 1) * 0.01 ** 2 + 0.31 ** 2) / n)
    assert s["rms"]["pos"] == pytest.approx([rms_x, 0.02, 0.005], abs=1e-12)
    assert s["peak_m"] == pytest.approx(math.sqrt(0.31 ** 2 + 0.02 ** 2 + 0.005 ** 2), abs=1e-12)
    # a wrong offset is seen: a reference moving at 0.5 m/s shifted by 12.3 ms is off by 6 mm in x
    ref0, ok0 = ts.align(t, p, t_ref, ref_at(t_ref - offset), 0.0)
    assert np.abs((p - ref0)[ok0][:, 0] - DELTA[0]).max() > 6e-3


def test_a_gap_in_the_reference_and_a_window_leave_samples_out():
    t = np.arange(0, 1001) * 1e-3
    t_ref = np.concatenate([np.arange(0, 201), np.arange(400, 1001)]) * 1e-3   # nothing in (0.2, 0.4)
    ref, ok = ts.align(t, ref_at(t) + DELTA, t_ref, ref_at(t_ref))
    assert not ok[201:400].any() and ok[:201].all() and ok[400:].all()
    s = ts.position_scores(t, ref_at(t) + DELTA - ref, ok, (0.5, 0.6))
    assert s["samples"] == 100 and s["peak"]["pos"] == pytest.approx(np.abs(DELTA).tolist(), abs=1e-12)
    assert ts.position_scores(t, np.zeros((1001, 3)), ok, (0.25, 0.35)) == {"samples": 0}
    with pytest.raises(ValueError):
        ts.align(t, ref_at(t), t_ref[:1], ref_at(t_ref[:1]))


def _logs(tmp_path, full: bool, offset: float = 0.0, slow: bool = True):
    """A plant.mcap and an autopilot.mcap like a run's: the full-rate blocks (when full) and the logs'
    100 Hz channels, the truth DELTA off the reference, the 100 Hz truth 10x DELTA off (to tell them apart)."""
    t = np.arange(0, 3001) * 1e-3
    with LogWriter(tmp_path / "plant.mcap") as log:
        if full:
            b = log.block_channel(ts.TRUTH_FULL, {"t": "float", "p": 3})
            for tk, pk in zip(t, ref_at(t) + DELTA):
                b.add(float(tk), *pk.tolist())
        if slow:
            ch = log.channel(ts.TRUTH_LOG, {"t": "float", "p": 3})
            for tk, pk in zip(t[::10], ref_at(t[::10]) + 10 * DELTA):
                ch.write(float(tk), (float(tk), pk.tolist()))
    with LogWriter(tmp_path / "autopilot.mcap") as log:
        t_ap = t[5:] + offset                     # the reference starts a little later
        if full:
            b = log.block_channel(ts.REF_FULL, {"t": "float", "p": 3})
            for tk, pk in zip(t_ap, ref_at(t_ap - offset)):
                b.add(float(tk), *pk.tolist())
        if slow:
            ch = log.channel(ts.REF_LOG, {"t": "float", "p": 3})
            for tk, pk in zip(t_ap[::10], ref_at(t_ap[::10] - offset)):
                ch.write(float(tk), (float(tk), pk.tolist()))


def test_the_truth_block_is_at_the_full_rate_when_both_logs_have_the_records(tmp_path):
    _logs(tmp_path, full=True, offset=0.5)
    b = ts.truth_block(tmp_path, 0.5, (1.0, 2.0))
    assert b["judged"] and b["source"] == "full rate" and "fallback" not in b
    assert b["rate_hz"] == pytest.approx(1000.0) and b["samples"] == 1000
    assert b["peak"]["pos"] == pytest.approx(np.abs(DELTA).tolist(), abs=1e-9)
    assert b["rms"]["pos"] == pytest.approx(np.abs(DELTA).tolist(), abs=1e-9)


def test_without_the_full_rate_records_the_block_falls_back_to_the_logs_rate_and_says_so(tmp_path):
    _logs(tmp_path, full=False)
    b = ts.truth_block(tmp_path)
    assert b["judged"] and b["source"] == "log rate" and b["rate_hz"] == pytest.approx(100.0)
    assert ts.TRUTH_FULL in b["fallback"] and ts.REF_FULL in b["fallback"]
    assert b["peak"]["pos"] == pytest.approx(np.abs(10 * DELTA).tolist(), abs=1e-9)
    # neither kind: not judged, and why
    (tmp_path / "plant.mcap").unlink()
    _logs(tmp_path, full=False, slow=False)
    b = ts.truth_block(tmp_path)
    assert b == {"judged": False, "why": b["why"]} and ts.TRUTH_LOG in b["why"]


def test_the_lost_check_at_the_full_rate_trips_after_lost_s_and_a_reset_restarts_it(tmp_path):
    lim = OutcomeLimits()                        # 1 m for 0.5 s
    t = np.arange(0, 3001) * 1e-3
    err = np.zeros((3001, 3))
    err[(t > 0.5) & (t < 0.95), 0] = 2.0         # 0.45 s over: not lost
    err[(t >= 1.2) & (t < 1.9), 1] = 2.0         # 0.7 s over: lost once 0.5 s have passed
    ok = np.ones(3001, dtype=bool)
    ref = ref_at(t)
    out, check = judge_truth(tmp_path, lim, errors=(t, ref + err, ref, err, ok, {"source": "full rate"}))
    assert out is not None and out.kind is RunOutcome.LOST and out.t == pytest.approx(1.701, abs=1e-9)
    assert check["samples"] == 3001 and check["max_position_error_m"] == pytest.approx(2.0)
    ok[1500] = False                             # a sample without a reference resets the timer
    out, _ = judge_truth(tmp_path, lim, errors=(t, ref + err, ref, err, ok, {"source": "full rate"}))
    assert out is None


def test_torques_are_compared_in_the_estimators_generalised_coordinates():
    rng = np.random.default_rng(1)
    eta = rng.uniform(-0.6, 0.6, (20, 3))
    tau = rng.normal(size=(20, 3))
    got = ts.q_transpose_times(eta, tau)
    want = [qt_times(e[0], e[1], *x) for e, x in zip(eta, tau)]
    assert got == pytest.approx(np.array(want), abs=1e-12)
    q = np.array([quaternion_from_euler(*e) for e in eta])
    assert ts.body_z_world(q) == pytest.approx(np.array([to_world(*qq, 0.0, 0.0, 1.0) for qq in q]), abs=1e-12)


def test_the_true_disturbance_holds_what_the_rotors_withhold_and_a_missing_mass():
    q = np.array([quaternion_from_euler(0.0, 0.3, 0.0)] * 2)      # pitched up 0.3 rad
    eta = np.array([[0.0, 0.3, 0.0]] * 2)
    f, tau = ts.true_disturbance(f_ext=[[1.0, 0.0, 0.0]] * 2, tau_ext=[[0.0, 0.0, 0.0]] * 2,
                                 thrust_short=[0.5, 0.0], torque_extra=[[-0.1, 0.0, 0.0], [0.0, 0.0, 0.0]],
                                 q=q, eta=eta, extra_mass=[0.0, 0.2], accel=[[0.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
                                 g=9.81)
    # the withheld thrust acts along body +z (down): with nose up, forward-down in the world
    assert f[0] == pytest.approx([1.0 + 0.5 * math.sin(0.3), 0.0, 0.5 * math.cos(0.3)], abs=1e-12)
    assert f[1] == pytest.approx([1.0, 0.0, 0.2 * (9.81 - 1.0)], abs=1e-12)
    assert tau[0] == pytest.approx([-0.1, 0.0, 0.1 * math.sin(0.3)], abs=1e-12)    # Q^T (-deficit)


def test_the_rotors_gap_is_the_commanded_wrench_minus_the_delivered_one():
    from quav_sitl_plant.rotors import rotor_wrench
    c_t, c_q, arm, w = 3.13e-5, 7.5e-7, 0.23, 250.0
    # rotor 1 at half effectiveness (as if at w / sqrt 2), rotor 3 off: what the plant delivers
    delivered = rotor_wrench(w / math.sqrt(2.0), w, 0.0, w, c_t, c_q, arm)
    short, extra = ts.rotor_gap([[w] * 4], [delivered[0]], [delivered[1:]], c_t, c_q, arm)
    assert short[0] == pytest.approx(c_t * w * w * 1.5, rel=1e-12)            # half of one + all of another
    assert extra[0] == pytest.approx([0.0, arm * c_t * w * w * (0.5 - 1.0 + 1.0), c_q * w * w * 1.5], rel=1e-12)


def test_estimator_error_peak_rms_and_time_to_within_5_percent():
    dt, t_on, tc = 0.01, 1.0, 0.1
    t = np.arange(0, 301) * dt
    step = np.where(t >= t_on, 1.0, 0.0)
    f_true = np.stack([2.0 * step, 0 * t, 0 * t], axis=1)
    f_hat = np.stack([2.0 * step * (1.0 - np.exp(-(t - t_on) / tc)), 0 * t, 0 * t], axis=1)
    tau = np.zeros_like(f_true)
    s = ts.estimator_scores(t, f_true, tau, f_hat, tau, t_on)
    e = 2.0 * np.exp(-(t[t >= t_on - 1e-9] - t_on) / tc)
    assert s["force"]["peak"] == pytest.approx(2.0) and s["force"]["true_peak"] == pytest.approx(2.0)
    assert s["force"]["rms"] == pytest.approx(float(np.sqrt((e * e).mean())))
    assert s["force"]["tolerance"] == pytest.approx(0.1)
    # within 5 % from tc ln 20 = 0.2996 s on: the first sample at or after it is 0.30 s
    assert s["force"]["settle_s"] == pytest.approx(0.30, abs=1e-9)
    assert s["torque"] == {"peak": 0.0, "rms": 0.0, "tolerance": ts.SETTLE_FLOOR[1], "settle_s": 0.0,
                           "true_peak": 0.0}
    # never within it: None; a window before any sample: nothing judged
    s = ts.estimator_scores(t, f_true, tau, 0.5 * f_true, tau, t_on)
    assert s["force"]["settle_s"] is None
    assert ts.estimator_scores(t, f_true, tau, f_hat, tau, 5.0) == {"samples": 0}


def _rotor_loss_logs(path, t_plant, on, t_est, f_hat_z) -> None:
    """plant.mcap: rotor 2 withholding 0.4 N on the rows `on` of t_plant (injected at 1 s, expired at 2 s),
    the vehicle still at hover; autopilot.mcap: the estimate f_hat_z(t) [N] at the times t_est."""
    with LogWriter(path / "plant.mcap") as log:
        log.metadata("plant", {"vehicle": {"mass": 0.65, "g": 9.81}})
        ev = {"id": "loss", "kind": "rotor_loss", "target": "rotor2", "params": {"loss": 0.3}}
        log.event("/plant/faults", 1.0, {"t": 1.0, "event": "injected", **ev})
        log.event("/plant/faults", 2.0, {"t": 2.0, "event": "expired", **ev})
        w = log.channel("/plant/wrench", {"t": "float", "f_ext": 3, "tau_ext": 3, "deficit_thrust": "float",
                                          "deficit_torque": 3})
        tr = log.channel(ts.TRUTH_LOG, {"t": "float", "p": 3, "v": 3, "q": 4, "eta": 3})
        for tk, o in zip(t_plant, on):
            w.write(float(tk), (float(tk), (0, 0, 0), (0, 0, 0), 0.4 if o else 0.0, (0, 0, 0)))
            tr.write(float(tk), (float(tk), (0, 0, -2), (0, 0, 0), (1, 0, 0, 0), (0, 0, 0)))
    with LogWriter(path / "autopilot.mcap") as log:
        log.metadata("controller", {"model": {"mass": 0.65}})
        e = log.channel("/autopilot/estimator", {"t": "float", "f_e": 3, "tau_e": 3})
        for tk in t_est:
            e.write(float(tk), (float(tk), (0, 0, f_hat_z(tk)), (0, 0, 0)))


def test_fault_blocks_score_each_fault_from_the_logs(tmp_path):
    """A rotor withholding 0.4 N from t = 1 s to 2 s, the estimate following it with 0.1 s lag."""
    t = np.arange(0, 301) * 0.01
    _rotor_loss_logs(tmp_path, t, (t >= 1.0) & (t < 2.0), t,
                     lambda tk: 0.4 * (1.0 - math.exp(-(tk - 1.0) / 0.1)) if 1.0 <= tk < 2.0 else 0.0)
    b = ts.fault_blocks(tmp_path)
    assert b["judged"] and b["estimator_rate_hz"] == pytest.approx(100.0) and "deficit" in b["rotors"]
    (f,) = b["faults"]
    assert (f["id"], f["on_s"], f["off_s"]) == ("loss", 1.0, 2.0)
    est = f["estimator"]["force"]
    assert est["true_peak"] == pytest.approx(0.4) and est["peak"] == pytest.approx(0.4)
    assert est["settle_s"] == pytest.approx(0.30, abs=1e-9)
    assert "truth_after_onset" not in f          # no reference in these logs: the position is not scored


def test_an_estimate_taken_after_a_fault_ended_is_not_interpolated_into_its_window(tmp_path):
    """The plant's rows every 1 ms, the estimate every 10 ms between them (x.xx5 s): 0.4 N withheld over
    (1, 2] s, followed at 40 rad/s, which falls 18 % in the 5 ms from the fault's end to the next estimate.
    Interpolated back into the window, that estimate made the last rows miss by 0.036 N > 5 % of 0.4 N:
    'never within 5 %' for an estimate that was within 0.1 % of the truth from 0.08 s after the onset."""
    tc = 1.0 / 40.0
    tp = np.round(np.arange(0, 3001) * 1e-3, 6)
    on = (tp > 1.0 + 1e-9) & (tp <= 2.0 + 1e-9)             # row t: the step that ended at t
    te = np.round(0.005 + np.arange(0, 300) * 0.01, 6)
    at_end = 0.4 * (1.0 - math.exp(-1.0 / tc))
    _rotor_loss_logs(tmp_path, tp, on, te,
                     lambda tk: (0.4 * (1.0 - math.exp(-(tk - 1.0) / tc)) if 1.0 < tk <= 2.0 else
                                 at_end * math.exp(-(tk - 2.0) / tc) if tk > 2.0 else 0.0))
    (f,) = ts.fault_blocks(tmp_path)["faults"]
    est = f["estimator"]["force"]
    assert est["true_peak"] == pytest.approx(0.4) and est["tolerance"] == pytest.approx(0.02)
    # tc ln 20 = 0.075 s, on the interpolated 1 ms rows (they lag the 10 ms estimates by up to a few ms)
    assert est["settle_s"] is not None and 0.07 <= est["settle_s"] <= 0.085
    assert f["estimator"]["samples"] == 996         # rows 1.000 .. 1.995: to the last estimate in the window
