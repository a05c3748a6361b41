"""Scores against the truth: the plant's true position minus the autopilot's reference, and the wrench
estimator's f_hat / tau_hat minus the true disturbance, from the two processes' logs.

Only the plant knows the truth and only the autopilot knows its reference and its estimates, so each
keeps a record of what it alone knows and this module aligns them after the flight:

* position, at the full rate: the plant's /plant/truth_position (every physics step) against the
  autopilot's /autopilot/reference_position (every control step), both packed float64 rows written
  whatever the logs' rate. When a log lacks them (an older or cut log), the logs' rate channels
  /plant/truth and /autopilot/setpoint stand in, and the block says so (``source``, ``fallback``).
* the estimator, at the logs' rate: /autopilot/estimator (f_e, tau_e) interpolated onto /plant/wrench's
  rows; a fault's window ends at the last estimate taken while it acted (none taken after its end is
  interpolated into it).

Time: the autopilot's stamps minus its clock-sync offset are the plant's (lockstep: one clock, offset 0;
free-running: the offset its STATS line reports). Each truth sample is compared with the reference
interpolated linearly between the two around it, if they are at most 1.5 reference periods apart, or with
the reference sample at its very time (none while disarmed or idle: nothing is judged then).

Frames of the estimator comparison: force in world NED on both sides; torque in the estimator's
generalised (ZYX Euler) coordinates, tau_gen = Q(eta)^T tau_body, the plant's body torque turned with
the true attitude. The true disturbance is what the estimator's nominal model leaves out: the plant's
f_ext (world) and tau_ext (body); the rotors' wrench the model computes from the commanded speeds minus the
one the plant delivers (its logged thrust and rotor torque: every rotor fault, a speed limit and the motor
lag: /plant/wrench's `commanded` speeds against its `thrust` and `torque`; the thrust shortfall acts along
body +z, down, since thrust acts along -z; an older log without `commanded`: the plant's deficit_thrust /
deficit_torque, effectiveness faults only); and a mass the
model lacks (mismatch or payload: (m - m_nominal)(g e3 - a), a from the true velocity).

The numeric cores (`align`, `position_scores`, `true_disturbance`, `estimator_scores`) take arrays and
do no I/O; `truth_block` and `fault_blocks` read the logs of a run directory.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from quav_telemetry import read_log

TRUTH_FULL, REF_FULL = "/plant/truth_position", "/autopilot/reference_position"
TRUTH_LOG, REF_LOG = "/plant/truth", "/autopilot/setpoint"
SETTLE_FRACTION = 0.05          # "within 5 %": of the largest true disturbance over the window
SETTLE_FLOOR = (1e-2, 1e-3)     # N, N m: the tolerance never goes below these (a fault that adds no
                                # disturbance is judged against the estimator's noise level)


# ---------------------------------------------------------------------------------------- numeric cores

def align(t_truth, p_truth, t_ref, p_ref, offset_s: float = 0.0, gap_periods: float = 1.5):
    """The reference on the truth's time grid: (ref (N, 3), ok (N,)), ok where two reference samples at
    most gap_periods median periods apart bracket the truth sample. t_ref is on the autopilot's clock,
    t_truth on the plant's: t_plant = t_autopilot - offset_s."""
    t = np.asarray(t_truth, dtype=float)
    tr = np.asarray(t_ref, dtype=float) - offset_s
    pr = np.asarray(p_ref, dtype=float).reshape(len(tr), -1)
    if len(tr) < 2 or len(t) == 0:
        raise ValueError("no reference or no truth to align")
    order = np.argsort(tr, kind="stable")
    tr, pr = tr[order], pr[order]
    gap = gap_periods * float(np.median(np.diff(tr)))
    lo = np.clip(np.searchsorted(tr, t, side="right") - 1, 0, len(tr) - 2)
    t0, t1 = tr[lo], tr[lo + 1]
    ok = ((t0 <= t) & (t <= t1) & (t1 - t0 <= gap)) | (t == t0) | (t == t1)   # on a sample: exact
    w = np.clip((t - t0) / np.where(t1 > t0, t1 - t0, 1.0), 0.0, 1.0)[:, None]
    return pr[lo] * (1.0 - w) + pr[lo + 1] * w, ok


def position_scores(t, err, ok, window: tuple[float | None, float | None] = (None, None)) -> dict:
    """Peak and RMS of err (N, 3) where ok and t is in [window) (as the autopilot's mission statistics,
    which end before the step that closes them; an open end includes the last sample): per axis (``peak.pos``, ``rms.pos``), of
    the norm (``peak_m``, ``rms_m``), when the peak was (``peak_time_s``), ``samples``."""
    t = np.asarray(t, dtype=float)
    err = np.asarray(err, dtype=float)
    sel = np.asarray(ok, dtype=bool).copy()
    if window[0] is not None:
        sel &= t >= window[0] - 1e-9
    if window[1] is not None:
        sel &= t < window[1] - 1e-9
    n = int(sel.sum())
    if n == 0:
        return {"samples": 0}
    e, ts = err[sel], t[sel]
    norm = np.linalg.norm(e, axis=1)
    k = int(np.argmax(norm))
    return {"samples": n, "peak": {"pos": np.abs(e).max(axis=0).tolist()},
            "rms": {"pos": np.sqrt((e * e).mean(axis=0)).tolist()},
            "peak_m": float(norm[k]), "rms_m": float(np.sqrt((norm * norm).mean())), "peak_time_s": float(ts[k])}


def q_transpose_times(eta, tau_body):
    """Q(eta)^T tau for rows of (roll, pitch, yaw) and body torques: the generalised (Euler) torque."""
    eta, tau = np.asarray(eta, dtype=float), np.asarray(tau_body, dtype=float)
    sf, cf = np.sin(eta[:, 0]), np.cos(eta[:, 0])
    st, ct = np.sin(eta[:, 1]), np.cos(eta[:, 1])
    x, y, z = tau[:, 0], tau[:, 1], tau[:, 2]
    return np.stack([x, cf * y - sf * z, -st * x + ct * sf * y + ct * cf * z], axis=1)


def body_z_world(q):
    """The body z axis (down) in world NED, R(q) e3, for rows of quaternions (w, x, y, z)."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.stack([2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)], axis=1)


def true_disturbance(f_ext, tau_ext, thrust_short, torque_extra, q, eta, extra_mass=None, accel=None,
                     g: float = 9.81):
    """(force (N, 3) world NED, torque (N, 3) generalised) the estimator should find (module doc):
    thrust_short [N] is the thrust the estimator's model counts on minus what the rotors deliver (it acts
    along body +z), torque_extra [N m] body what they deliver minus what the model counts on."""
    f = np.asarray(f_ext, dtype=float) + np.asarray(thrust_short, dtype=float)[:, None] * body_z_world(q)
    if extra_mass is not None:
        a = np.asarray(accel, dtype=float)
        f = f + np.asarray(extra_mass, dtype=float)[:, None] * (np.array([0.0, 0.0, g]) - a)
    tau = q_transpose_times(eta, np.asarray(tau_ext, dtype=float) + np.asarray(torque_extra, dtype=float))
    return f, tau


def rotor_gap(omega_cmd, thrust, torque, c_t: float, c_q: float, arm: float):
    """(thrust_short (N,), torque_extra (N, 3)): the rotors' wrench the model computes from the commanded
    speeds omega_cmd (N, 4) [rad/s] ("+" layout, as quav_sitl_plant/rotors.py) against the delivered one
    (the plant's logged thrust and rotor torque): every rotor fault, a speed limit or a lag included."""
    s = np.asarray(omega_cmd, dtype=float) ** 2
    t_model = c_t * s.sum(axis=1)
    lct = arm * c_t
    tau_model = np.stack([lct * (s[:, 3] - s[:, 1]), lct * (s[:, 0] - s[:, 2]),
                          c_q * (s[:, 1] + s[:, 3] - s[:, 0] - s[:, 2])], axis=1)
    return t_model - np.asarray(thrust, dtype=float), np.asarray(torque, dtype=float) - tau_model


def _settle(t, err_norm, tol, t_on):
    """Time after t_on from which err_norm stays <= tol to the window's end (0 when always; None never)."""
    bad = np.flatnonzero(err_norm > tol)
    if len(bad) == 0:
        return 0.0
    last = int(bad[-1])
    if last + 1 >= len(t):
        return None
    return float(t[last + 1] - t_on)


def estimator_scores(t, f_true, tau_true, f_hat, tau_hat, t_on: float, t_off: float | None = None) -> dict:
    """The estimate's error against the truth over [t_on, t_off] (all arrays on one time grid t): per
    part (force [N], torque [N m]) the peak and RMS of |error|, the tolerance (5 % of the largest true
    value, with a floor) and the time to within it (``settle_s``; None: not within it by the end)."""
    t = np.asarray(t, dtype=float)
    sel = t >= t_on - 1e-9
    if t_off is not None:
        sel &= t <= t_off + 1e-9
    if not sel.any():
        return {"samples": 0}
    out: dict[str, Any] = {"samples": int(sel.sum())}
    for name, true, est, floor in (("force", f_true, f_hat, SETTLE_FLOOR[0]),
                                   ("torque", tau_true, tau_hat, SETTLE_FLOOR[1])):
        tr, es = np.asarray(true, dtype=float)[sel], np.asarray(est, dtype=float)[sel]
        e = np.linalg.norm(es - tr, axis=1)
        tol = max(SETTLE_FRACTION * float(np.linalg.norm(tr, axis=1).max()), floor)
        out[name] = {"peak": float(e.max()), "rms": float(np.sqrt((e * e).mean())), "tolerance": tol,
                     "settle_s": _settle(t[sel], e, tol, t_on), "true_peak": float(np.linalg.norm(tr, axis=1).max())}
    return out


def interp_rows(t_new, t, rows):
    """Rows (N, k) sampled at t, linearly interpolated at t_new (held beyond the ends)."""
    rows = np.asarray(rows, dtype=float)
    return np.stack([np.interp(t_new, t, rows[:, j]) for j in range(rows.shape[1])], axis=1)


# ---------------------------------------------------------------------------------------- from the logs

def _read(path: Path, topics):
    return read_log(path, topics=topics, allow_truncated=True)


def load_positions(out: str | Path) -> tuple[tuple, tuple, dict]:
    """((t, p) truth, (t, p) reference, source) from a run directory: the full-rate records when both logs
    have them, else the logs' rate channels (source says which and why). Raises ValueError / OSError when
    a log or both kinds of channel are missing."""
    out = Path(out)
    plant = _read(out / "plant.mcap", [TRUTH_FULL, TRUTH_LOG])
    ap = _read(out / "autopilot.mcap", [REF_FULL, REF_LOG])
    full = TRUTH_FULL in plant.topics and REF_FULL in ap.topics
    if full:
        tr, rf = plant.series(TRUTH_FULL), ap.series(REF_FULL)
        if len(tr["t"]) and len(rf["t"]) >= 2:
            src = {"source": "full rate", "truth_topic": TRUTH_FULL, "reference_topic": REF_FULL}
            return (tr["t"], tr["p"]), (rf["t"], rf["p"]), src
        why = "the full-rate records are empty"
    else:
        missing = [t for t, log in ((TRUTH_FULL, plant), (REF_FULL, ap)) if t not in log.topics]
        why = f"no {' or '.join(missing)} in the logs"
    if TRUTH_LOG not in plant.topics or REF_LOG not in ap.topics:
        raise ValueError(f"{why}, and no {TRUTH_LOG} / {REF_LOG} either")
    tr, rf = plant.series(TRUTH_LOG), ap.series(REF_LOG)
    src = {"source": "log rate", "fallback": why, "truth_topic": TRUTH_LOG, "reference_topic": REF_LOG}
    return (tr["t"], tr["p"]), (rf["t"], rf["p"]), src


def truth_errors(out: str | Path, offset_s: float = 0.0):
    """(t, p, ref, err (N, 3), ok, source) on the plant's clock, from the best records the logs hold."""
    (t, p), (t_ref, p_ref), src = load_positions(out)
    ref, ok = align(t, p, t_ref, p_ref, offset_s)
    p = np.asarray(p, dtype=float)
    return np.asarray(t, dtype=float), p, ref, p - ref, ok, src


def _rate(t) -> float | None:
    t = np.asarray(t, dtype=float)
    return None if len(t) < 2 else round(1.0 / float(np.median(np.diff(t))), 3)


def truth_block(out: str | Path, offset_s: float = 0.0, window: tuple[float | None, float | None] = (None, None),
                errors=None) -> dict:
    """summary.json's ``truth`` block: peak and RMS of truth - reference over `window` (plant clock; the
    mission's when the caller knows it), with where the numbers come from. Never raises: a run without
    usable logs gives {"judged": False, "why": ...}."""
    try:
        t, _, _, err, ok, src = errors if errors is not None else truth_errors(out, offset_s)
    except (OSError, ValueError, KeyError) as exc:
        return {"judged": False, "why": str(exc)}
    block = {"judged": True, "what": "plant truth position - the autopilot's reference [m]", **src,
             "rate_hz": _rate(t[ok]) if ok.any() else None, "offset_s": offset_s,
             "window_s": [None if w is None else round(w, 6) for w in window]}
    block.update(position_scores(t, err, ok, window))
    return block


def _fault_intervals(events: list[dict], t_end: float) -> list[dict]:
    """Each fault's [on, off] from /plant/faults (off None: still active at the end)."""
    out, open_ = [], {}
    for e in events:
        if e.get("event") == "injected":
            open_[e["id"]] = len(out)
            out.append({"id": e["id"], "kind": e["kind"], "target": e["target"], "params": e.get("params", {}),
                        "on_s": float(e["t"]), "off_s": None})
        elif e.get("event") in ("cleared", "expired") and e.get("id") in open_:
            out[open_.pop(e["id"])]["off_s"] = float(e["t"])
    return out


def _last_estimate(taken, on: float, off: float | None) -> float | None:
    """Where a fault's estimator window ends: at the last estimate taken while it acted (taken: the
    estimates' times). The estimates are interpolated onto the plant's rows, and one taken after the fault
    ended belongs to the next regime: interpolated back into the window it would charge the estimator for
    following the fault's end before it happened (a 40 rad/s channel moves 18 % in the 5 ms between a
    100 Hz log's sample and the end). Unchanged when no estimate was taken inside the window."""
    if off is None:
        return None
    inside = taken[(taken >= on - 1e-9) & (taken <= off + 1e-9)]
    return float(inside[-1]) if len(inside) else off


def _extra_mass(t, intervals, plant_mass: float, nominal_mass: float):
    m = np.full(len(t), plant_mass - nominal_mass)
    for f in intervals:
        if f["kind"] == "payload":
            on = t >= f["on_s"] - 1e-9
            if f["off_s"] is not None:
                on &= t < f["off_s"] - 1e-9
            m = m + np.where(on, float(f["params"].get("mass_kg", 0.0)), 0.0)
    return m


def fault_blocks(out: str | Path, offset_s: float = 0.0, errors=None) -> dict:
    """summary.json's ``faults`` block: per fault of /plant/faults, the truth after its onset (peak, RMS of
    |truth - reference| from the onset to the end of the flight) and the estimator's error against the true
    disturbance while it acts (see estimator_scores). {"faults": []} when none acted."""
    out = Path(out)
    try:
        plant = _read(out / "plant.mcap", ["/plant/faults", "/plant/wrench", TRUTH_LOG])
        events = [m for _, m in plant.messages("/plant/faults")] if "/plant/faults" in plant.topics else []
    except (OSError, ValueError) as exc:
        return {"judged": False, "why": str(exc)}
    if not events:
        return {"judged": True, "faults": []}
    try:
        t, _, _, err, ok, _ = errors if errors is not None else truth_errors(out, offset_s)
    except (OSError, ValueError, KeyError):
        t = err = ok = None
    est = None
    try:
        ap = _read(out / "autopilot.mcap", ["/autopilot/estimator"])
        e = ap.series("/autopilot/estimator")
        w, tr = plant.series("/plant/wrench"), plant.series(TRUTH_LOG)
        tw = np.asarray(w["t"], dtype=float)
        te = np.asarray(e["t"], dtype=float) - offset_s
        if len(tw) >= 2 and len(te) >= 2:
            meta = plant.metadata_json("plant") if "plant" in plant.metadata else {}
            veh = meta.get("vehicle", {}) if isinstance(meta.get("vehicle"), dict) else {}
            g, m_plant = float(veh.get("g") or 9.81), float(veh.get("mass") or 0.0)
            m_nom = _nominal_mass(ap, m_plant)
            m_plant = m_plant or m_nom                   # no vehicle record: no mass term
            ttr = np.asarray(tr["t"], dtype=float)
            q, eta = interp_rows(tw, ttr, tr["q"]), interp_rows(tw, ttr, tr["eta"])
            acc = np.gradient(np.asarray(tr["v"], dtype=float), ttr, axis=0) if len(ttr) > 2 else np.zeros((len(ttr), 3))
            intervals = _fault_intervals(events, float(tw[-1]))
            model = _model(ap) or tuple(float(veh.get(k) or 0.0) for k in ("c_t", "c_q", "arm"))
            if "commanded" in w and all(model):
                # the speeds the autopilot asked for over each step, as the plant received them, against
                # what its rotors delivered: the estimator's model counts on the former
                short, extra = rotor_gap(w["commanded"], w["thrust"], w["torque"], *model)
                gap_source = "commanded rotor speeds against the delivered thrust and torque"
            else:
                short, extra = w["deficit_thrust"], -np.asarray(w["deficit_torque"], dtype=float)
                gap_source = "the plant's rotor deficit (a log without commanded speeds)"
            f_true, tau_true = true_disturbance(w["f_ext"], w["tau_ext"], short, extra,
                                                q, eta, _extra_mass(tw, intervals, m_plant, m_nom),
                                                interp_rows(tw, ttr, acc), g)
            inside = (tw >= te[0]) & (tw <= te[-1])      # only where the autopilot estimated
            est = (tw[inside], f_true[inside], tau_true[inside],
                   interp_rows(tw[inside], te, e["f_e"]), interp_rows(tw[inside], te, e["tau_e"]))
    except (OSError, ValueError, KeyError):
        est = None
    res = []
    for f in _fault_intervals(events, 0.0):
        r = {k: f[k] for k in ("id", "kind", "target", "on_s", "off_s")}
        if t is not None:
            r["truth_after_onset"] = position_scores(t, err, ok, (f["on_s"], None))
        if est is not None:
            r["estimator"] = estimator_scores(*est, f["on_s"], _last_estimate(te, f["on_s"], f["off_s"]))
        res.append(r)
    return {"judged": True, "estimator_rate_hz": None if est is None else _rate(est[0]),
            "rotors": None if est is None else gap_source,
            "frames": "force world NED; torque generalised (Euler) coordinates, Q(eta)^T tau_body", "faults": res}


def _model(ap_log) -> tuple[float, float, float] | None:
    """(c_t, c_q, arm) of the autopilot's model (its controller metadata), or None."""
    try:
        raw = ap_log.metadata.get("controller", {}).get("model")
        m = json.loads(raw) if isinstance(raw, str) else None
        vals = tuple(float(m[k]) for k in ("c_t", "c_q", "arm"))
        return vals if all(math.isfinite(v) for v in vals) else None
    except (ValueError, TypeError, KeyError):
        return None


def _nominal_mass(ap_log, default: float) -> float:
    try:
        raw = ap_log.metadata.get("controller", {}).get("model")
        model = json.loads(raw) if isinstance(raw, str) else None
        m = float(model["mass"]) if isinstance(model, dict) and "mass" in model else default
        return m if math.isfinite(m) else default
    except (ValueError, TypeError, KeyError):
        return default
