"""The truth check of a two-process run: the plant's true position against the autopilot's reference.

Only the autopilot knows the reference and only the plant knows the truth, and neither may import the
other, so the orchestrator judges the position error after the flight from the two logs: the plant's
/plant/truth and the autopilot's /autopilot/setpoint, both stamped in simulated time (in lockstep the
same clock; free-running, the autopilot's time is the plant's plus its clock-sync offset, which its
STATS line reports). Each truth sample is compared with the setpoint interpolated linearly between the
two around it, if they are at most 1.5 setpoint periods apart (there are none while disarmed or idle:
nothing is judged then), with the same OutcomeMonitor and thresholds the offline loop uses.
Resolution: the logs' rate (100 Hz by default).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from quav_config.outcomes import Outcome, OutcomeLimits, OutcomeMonitor
from quav_telemetry import read_log


def truth_errors(out: str | Path, offset_s: float = 0.0):
    """The truth against the reference on the plant's clock: (t, p, ref, err, ok) arrays, ok where a
    reference brackets the truth sample; raises ValueError when the logs lack either side."""
    out = Path(out)
    truth = read_log(out / "plant.mcap", topics="/plant/truth", allow_truncated=True).series("/plant/truth")
    sp = read_log(out / "autopilot.mcap", topics="/autopilot/setpoint",
                  allow_truncated=True).series("/autopilot/setpoint")
    t_ref = np.asarray(sp["t"], dtype=float) - offset_s
    if len(t_ref) < 2 or len(truth["t"]) == 0:
        raise ValueError("no setpoints or no truth in the logs")
    gap = 1.5 * float(np.median(np.diff(t_ref)))
    t, p = np.asarray(truth["t"], dtype=float), np.asarray(truth["p"], dtype=float)
    p_ref = np.asarray(sp["p"], dtype=float)
    lo = np.clip(np.searchsorted(t_ref, t, side="right") - 1, 0, len(t_ref) - 2)
    t0, t1 = t_ref[lo], t_ref[lo + 1]
    ok = (t0 <= t) & (t <= t1) & (t1 - t0 <= gap)
    w = np.clip((t - t0) / np.where(t1 > t0, t1 - t0, 1.0), 0.0, 1.0)[:, None]
    ref = p_ref[lo] * (1.0 - w) + p_ref[lo + 1] * w       # the two logs' grids need not coincide
    return t, p, ref, np.linalg.norm(p - ref, axis=1), ok


def judge_truth(out: str | Path, limits: OutcomeLimits, offset_s: float = 0.0) -> tuple[Outcome | None, dict]:
    """(the lost outcome if the truth left the reference, else None; what was judged). Missing or
    empty logs give (None, {"judged": False, "why": ...})."""
    try:
        t, p, ref, err, ok = truth_errors(out, offset_s)
    except (OSError, ValueError, KeyError) as exc:
        return None, {"judged": False, "why": str(exc)}
    mon = OutcomeMonitor(limits)
    judge = mon.position
    for k in np.flatnonzero(ok | np.roll(ok, 1)):       # a sample without a reference resets the timer
        if ok[k]:
            if judge(float(t[k]), p[k], ref[k]) is not None:
                break
        else:
            judge(float(t[k]), p[k], p[k])
    judged = err[ok]
    return mon.outcome, {"judged": True, "samples": int(ok.sum()),
                         "max_position_error_m": float(judged.max()) if len(judged) else 0.0}
