"""The truth check of a two-process run: the plant's true position against the autopilot's reference.

Only the autopilot knows the reference and only the plant knows the truth, and neither may import the
other, so the orchestrator judges the position error after the flight from the two logs, aligned by
gcs_tools/truth_score.py: at the full rate from the plant's /plant/truth_position and the autopilot's
/autopilot/reference_position (every step, whatever the logs' rate), or from /plant/truth and
/autopilot/setpoint at the logs' rate when a log lacks those (``source`` says which). Each truth
sample is judged with the same OutcomeMonitor and thresholds the offline loop uses.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from quav_config.outcomes import Outcome, OutcomeLimits, OutcomeMonitor

from .truth_score import truth_errors as _errors


def truth_errors(out: str | Path, offset_s: float = 0.0):
    """The truth against the reference on the plant's clock: (t, p, ref, |err|, ok) arrays, ok where a
    reference brackets the truth sample; raises ValueError when the logs lack either side."""
    t, p, ref, err, ok, _ = _errors(out, offset_s)
    return t, p, ref, np.linalg.norm(err, axis=1), ok


def judge_truth(out: str | Path, limits: OutcomeLimits, offset_s: float = 0.0,
                errors=None) -> tuple[Outcome | None, dict]:
    """(the lost outcome if the truth left the reference, else None; what was judged). Missing or
    empty logs give (None, {"judged": False, "why": ...}). errors: truth_score.truth_errors' result,
    when the caller has it already."""
    try:
        t, p, ref, err, ok, src = errors if errors is not None else _errors(out, offset_s)
    except (OSError, ValueError, KeyError) as exc:
        return None, {"judged": False, "why": str(exc)}
    norm = np.linalg.norm(err, axis=1)
    mon = OutcomeMonitor(limits)
    judge = mon.position
    lim2 = limits.position_error_m
    # only the samples that can change the monitor's state: past the threshold, the first one back
    # under it, and a sample without a reference (it resets the timer); the rest are no-ops
    over = ok & (norm > lim2)
    keep = over | np.roll(over, 1) | (~ok & np.roll(ok, 1))
    for k in np.flatnonzero(keep):
        if ok[k]:
            if judge(float(t[k]), p[k], ref[k]) is not None:
                break
        else:
            judge(float(t[k]), p[k], p[k])
    judged = norm[ok]
    return mon.outcome, {"judged": True, "samples": int(ok.sum()), "source": src["source"],
                         "max_position_error_m": float(judged.max()) if len(judged) else 0.0}
