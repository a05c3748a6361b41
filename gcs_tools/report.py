"""Run reports from an autopilot log: per mission segment, tracking errors, control effort, rotor
speeds and estimator statistics; text, Markdown or JSON; and two runs side by side.

`load_run` is the only I/O; everything else works on the arrays it returns. The mission's window is
the one the autopilot's own full-rate summary covers (its ``mission_start_s`` and ``duration_s``), so
with a full-rate log (``--log-rate`` equal to the control rate) the report's peaks are the summary's
exactly; at a lower log rate they are the peaks of the logged samples (at most the summary's).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["RunLog", "ReportError", "load_run", "build_report", "format_report", "compare", "format_compare"]

_AXES = {"pos": ("x", "y", "z"), "att": ("roll", "pitch", "yaw")}


class ReportError(ValueError):
    """A log that cannot be reported on (the message names the file and why)."""


@dataclass
class RunLog:
    path: str
    errors: dict[str, Any]
    setpoint: dict[str, Any]
    estimate: dict[str, Any]
    control: dict[str, Any]
    estimator: dict[str, Any]
    summary: dict[str, Any] | None
    events: list[tuple[float, dict]] = field(default_factory=list)
    metadata: dict[str, Any] = field(default_factory=dict)


def _resolve(path: str | Path) -> Path:
    p = Path(path)
    if p.is_dir():
        p = p / "autopilot.mcap"
    if not p.exists():
        raise ReportError(f"{path}: no such log (give an autopilot.mcap or a run folder holding one)")
    return p


def load_run(path: str | Path) -> RunLog:
    """Read the autopilot log of a run (a file, or a `quav-sitl run --out` folder)."""
    from quav_telemetry import read_log
    from quav_telemetry.reader import LogReadError

    p = _resolve(path)
    try:
        log = read_log(p, allow_truncated=True)
    except LogReadError as exc:
        raise ReportError(str(exc)) from None
    need = ("/autopilot/errors", "/autopilot/setpoint", "/autopilot/estimate", "/autopilot/control",
            "/autopilot/estimator")
    missing = [t for t in need if t not in log.topics]
    if missing:
        raise ReportError(f"{p}: not an autopilot log with control channels (missing {', '.join(missing)})")
    meta = log.metadata
    summary = None
    raw = meta.get("summary")
    if raw:
        summary = {k: json.loads(v) for k, v in raw.items()}
    events = list(log.messages("/autopilot/events")) if "/autopilot/events" in log.topics else []
    if summary is None:                  # an older or interrupted log: the mission_summary event, if any
        for _, m in events:
            if m.get("kind") == "mission_summary":
                summary = {k: v for k, v in m.items() if k != "kind"}
    run = RunLog(str(p), log.series("/autopilot/errors"), log.series("/autopilot/setpoint"),
                 log.series("/autopilot/estimate"), log.series("/autopilot/control"),
                 log.series("/autopilot/estimator"), summary, events, dict(meta))
    if len(run.errors["t"]) == 0:
        raise ReportError(f"{p}: the log holds no control samples (did the vehicle fly?)")
    return run


# ---------------------------------------------------------------------------------------- numbers

def mission_window(run: RunLog) -> tuple[float, float]:
    """[t0, t1) of the mission in the log's time: the summary's, else the whole log."""
    t = run.errors["t"]
    s = run.summary
    if s and s.get("mission_start_s") is not None and s.get("duration_s") is not None:
        t0 = float(s["mission_start_s"])
        return t0, t0 + float(s["duration_s"])
    return float(t[0]), float(t[-1]) + 1e-9


def _peak(a: np.ndarray) -> list[float]:
    return np.abs(a).max(axis=0).tolist() if len(a) else [math.nan] * a.shape[1]


def _rms(a: np.ndarray) -> list[float]:
    return np.sqrt((a * a).mean(axis=0)).tolist() if len(a) else [math.nan] * a.shape[1]


def stats(run: RunLog, mask: np.ndarray) -> dict[str, Any]:
    """Numbers of the samples selected by `mask` (all channels are logged on the same steps)."""
    e, c, est = run.errors, run.control, run.estimator
    t = e["t"][mask]
    out: dict[str, Any] = {"samples": int(mask.sum()),
                           "t_start_s": float(t[0]) if len(t) else math.nan,
                           "duration_s": float(t[-1] - t[0]) if len(t) else 0.0}
    for key in ("pos", "vel", "att"):
        a = e[key][mask]
        out[f"peak_{key}"] = _peak(a)
        out[f"rms_{key}"] = _rms(a)
    thrust, tau, omega = c["thrust"][mask], c["tau"][mask], c["omega"][mask]
    out["thrust_n"] = {"min": float(thrust.min()), "max": float(thrust.max()), "mean": float(thrust.mean())} \
        if len(thrust) else {}
    out["tau_rms_nm"] = _rms(tau)
    out["rotor_rad_s"] = {"min": float(omega.min()), "max": float(omega.max())} if len(omega) else {}
    out["saturated_fraction"] = float(np.mean(c["saturated"][mask])) if len(t) else 0.0
    f, te, m = est["f_e"][mask], est["tau_e"][mask], est["mass"][mask]
    out["estimator"] = {
        "f_e_mean": f.mean(axis=0).tolist() if len(f) else [], "f_e_std": f.std(axis=0).tolist() if len(f) else [],
        "f_e_final": f[-1].tolist() if len(f) else [],
        "tau_e_mean": te.mean(axis=0).tolist() if len(te) else [],
        "tau_e_final": te[-1].tolist() if len(te) else [],
        "mass_final": float(m[-1]) if len(m) else math.nan,
        "mass_mean": float(m.mean()) if len(m) else math.nan}
    return out


def build_report(run: RunLog) -> dict[str, Any]:
    t = run.errors["t"]
    t0, t1 = mission_window(run)
    window = (t >= t0 - 1e-9) & (t < t1 - 1e-9)
    if not window.any():
        raise ReportError(f"{run.path}: no logged samples inside the mission ({t0:.3f} .. {t1:.3f} s)")
    items = run.setpoint["item"]
    segments = []
    for item in sorted(set(items[window].tolist())):
        mask = window & (items == item)
        seg = stats(run, mask)
        seg["item"] = int(item)
        segments.append(seg)
    segments.sort(key=lambda s: s["t_start_s"])
    log_hz = None
    if len(t) > 1:
        log_hz = round(1.0 / float(np.median(np.diff(t))), 1)
    return {"log": run.path, "mission_window_s": [t0, t1], "log_rate_hz": log_hz,
            "mission": stats(run, window), "segments": segments,
            "summary": None if run.summary is None else
            {k: run.summary.get(k) for k in ("peak", "rms", "after_2s_peak", "samples", "duration_s")}}


# ---------------------------------------------------------------------------------------- formats

def _v(xs) -> str:
    return " ".join(f"{x:.3g}" for x in xs)


def _rows(block: dict) -> list[tuple[str, str]]:
    est = block["estimator"]
    th, rot = block["thrust_n"], block["rotor_rad_s"]
    return [
        ("samples / duration", f"{block['samples']} / {block['duration_s']:.3f} s"),
        ("peak e_pos x y z [m]", _v(block["peak_pos"])),
        ("RMS e_pos x y z [m]", _v(block["rms_pos"])),
        ("peak e_att r p y [rad]", _v(block["peak_att"])),
        ("RMS e_att r p y [rad]", _v(block["rms_att"])),
        ("thrust min mean max [N]", _v((th.get("min", math.nan), th.get("mean", math.nan), th.get("max", math.nan)))),
        ("RMS tau r p y [N m]", _v(block["tau_rms_nm"])),
        ("rotor speed min max [rad/s]", _v((rot.get("min", math.nan), rot.get("max", math.nan)))),
        ("saturated steps", f"{100 * block['saturated_fraction']:.2f} %"),
        ("f_e final x y z [N]", _v(est["f_e_final"])),
        ("tau_e final [N m]", _v(est["tau_e_final"])),
        ("mass estimate final [kg]", f"{est['mass_final']:.4g}"),
    ]


def format_report(report: dict, fmt: str = "text") -> str:
    if fmt == "json":
        return json.dumps(report, indent=1) + "\n"
    blocks = [("whole mission", report["mission"])] + \
        [(f"item {s['item']} (from {s['t_start_s']:.2f} s)", s) for s in report["segments"]]
    head = f"{report['log']}: mission {report['mission_window_s'][0]:.3f} .. {report['mission_window_s'][1]:.3f} s" \
        f", log at {report['log_rate_hz']} Hz"
    if fmt == "markdown":
        names = [n for n, _ in blocks]
        lines = [f"**{head}**", "", "| | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
        rows = [_rows(b) for _, b in blocks]
        for i, (label, _) in enumerate(rows[0]):
            lines.append(f"| {label} | " + " | ".join(r[i][1] for r in rows) + " |")
        return "\n".join(lines) + "\n"
    if fmt != "text":
        raise ValueError(f"unknown format {fmt!r}")
    out = [head]
    for name, b in blocks:
        out.append(f"\n{name}")
        out += [f"  {label:<30} {value}" for label, value in _rows(b)]
    return "\n".join(out) + "\n"


def compare(a: dict, b: dict) -> dict:
    """Two reports' whole-mission numbers side by side, with b / a."""
    rows = []
    for key in ("peak_pos", "rms_pos", "peak_att", "rms_att"):
        axes = _AXES["pos" if "pos" in key else "att"]
        for i, axis in enumerate(axes):
            x, y = a["mission"][key][i], b["mission"][key][i]
            rows.append({"quantity": f"{key} {axis}", "a": x, "b": y, "b_over_a": y / x if x else math.inf})
    for key, sub in (("rotor_rad_s", "max"), ("thrust_n", "max")):
        x, y = a["mission"][key].get(sub, math.nan), b["mission"][key].get(sub, math.nan)
        rows.append({"quantity": f"{key} {sub}", "a": x, "b": y, "b_over_a": y / x if x else math.inf})
    return {"a": a["log"], "b": b["log"], "rows": rows}


def format_compare(c: dict, fmt: str = "text") -> str:
    if fmt == "json":
        return json.dumps(c, indent=1) + "\n"
    if fmt == "markdown":
        lines = [f"a = `{c['a']}`, b = `{c['b']}`", "", "| quantity | a | b | b/a |", "|---|---|---|---|"]
        lines += [f"| {r['quantity']} | {r['a']:.3g} | {r['b']:.3g} | {r['b_over_a']:.3f} |" for r in c["rows"]]
        return "\n".join(lines) + "\n"
    lines = [f"a: {c['a']}", f"b: {c['b']}", f"  {'quantity':<22} {'a':>11} {'b':>11} {'b/a':>8}"]
    lines += [f"  {r['quantity']:<22} {r['a']:11.3g} {r['b']:11.3g} {r['b_over_a']:8.3f}" for r in c["rows"]]
    return "\n".join(lines) + "\n"
