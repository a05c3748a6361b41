"""The fault matrix: every fault kind of quav_sitl_plant/faults/catalogue.py at a few magnitudes, flown in
lockstep by two processes (`gcs_tools.sitl.fly`, default gain profile, estimator fed back) on a paper-start
mission and on a ground mission (take-off, the mission, landing), scored against the truth.

Per run: the outcome (quav_config/outcomes.py; "failsafe" when the autopilot announced one), the truth
after the onset (peak and RMS of |plant truth - the autopilot's reference| at the full rate, from the onset
to the end of the flight: summary.json's "faults" block, gcs_tools/truth_score.py), the wrench estimator's
error against the true disturbance while the fault acts (peak force error, time to within 5 %), and the
detection time where the vehicle has a detector (the rotor failure detection's "rotor_failure" event in
/autopilot/events after the onset, with the rotor it named, or the frozen-odometry check's "odometry_frozen"
failsafe event; "-" when none came).

Full: the 150 s paper mission and its ground variant, onset 60 s into the flight, every magnitude. Quick
(--quick): one magnitude per kind on a 12 s paper-start mission (onset 3 s after the release) and a few kinds
on a short ground mission (onset 6 s after start-up, in the line), about 30 flights. --every-magnitude
with --quick: every magnitude of every kind on both short missions (about 110 flights, ~20 min here; the
record is docs/fault_matrix.md). Flights run one at a time (the machines here have two cores for both
processes). Writes markdown and JSON.

    .venv/bin/python benchmarks/fault_matrix.py --quick --out runs/fault_matrix
    .venv/bin/python benchmarks/fault_matrix.py --quick --every-magnitude --out docs   # docs/fault_matrix.md
    .venv/bin/python benchmarks/fault_matrix.py --kinds rotor_loss wind --missions paper
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gcs_tools.mission_files import items_to_text, mission_items  # noqa: E402
from gcs_tools.sitl import SitlOptions, fly  # noqa: E402
from quav_autopilot.api import MissionItem, items_from_mission, load_mission, mission_items as mi  # noqa: E402
from quav_sitl_plant.faults.catalogue import KINDS  # noqa: E402
from quav_telemetry import read_log  # noqa: E402

#: kind -> [(target, params), ...]: the magnitudes flown; the first is the one --quick flies
MAGNITUDES: dict[str, list[tuple[str, dict]]] = {
    "rotor_loss": [("rotor1", {"loss": 0.25}), ("rotor1", {"loss": 0.5}), ("rotor1", {"loss": 0.8})],
    "rotor_off": [("rotor1", {})],
    "rotor_stuck": [("rotor1", {}), ("rotor1", {"speed_frac": 0.15})],
    "rotor_max_speed": [("rotor1", {"frac": 0.3}), ("rotor1", {"frac": 0.24})],
    "motor_lag": [("rotor1", {"tau_s": 0.02}), ("rotor1", {"tau_s": 0.1})],
    "wrench_step": [("body", {"force_world": [1.0, 0.0, 0.0]}), ("body", {"force_world": [0.0, 2.0, 0.0]})],
    "wrench_ramp": [("body", {"force_world": [1.0, 0.0, 0.0], "ramp_s": 2.0})],
    "wrench_sine": [("body", {"force_world": [0.5, 0.0, 0.0], "freq_hz": 1.0}),
                    ("body", {"torque_body": [0.0, 0.02, 0.0], "freq_hz": 2.0})],
    "wind": [("body", {"mean_ned": [5.0, 0.0, 0.0], "gust_sigma": 2.0, "altitude_m": 2.0}),
             ("body", {"mean_ned": [0.0, 2.0, 0.0], "gust_sigma": 0.5, "altitude_m": 2.0})],
    "payload": [("body", {"mass_kg": 0.1}), ("body", {"mass_kg": -0.1}),
                ("body", {"mass_kg": 0.1, "com_body": [0.03, 0.0, 0.0]})],
    "sensor_off": [("odometry", {}), ("gyro", {})],
    "sensor_stuck": [("odometry", {})],
    "sensor_noise": [("odometry", {"sigma": 0.01}), ("gyro", {"sigma": 0.05})],
    "sensor_bias": [("odometry", {"bias": [0.1, 0.0, 0.0]}), ("accel", {"bias": [0.2, 0.0, 0.0]})],
    "sensor_drift": [("odometry", {"rate": [0.05, 0.0, 0.0]})],
    "sensor_garbage": [("odometry", {"values": "nan"}), ("odometry", {"values": "random", "scale": 10.0})],
    "sensor_delay": [("odometry", {"samples": 5}), ("odometry", {"samples": 20})],
    "gps_fix_loss": [("gps", {})],
    "gps_jump": [("gps", {"offset_ned": [5.0, 0.0, 0.0]})],
    "gps_degrade": [("gps", {"fix_type": 2, "satellites": 4})],
    "link_delay": [("sensor", {"samples": 3}), ("actuator", {"samples": 3})],
    "link_drop": [("actuator", {"p": 0.2}), ("sensor", {"p": 0.2})],
    "link_duplicate": [("sensor", {"p": 0.2})],
    "link_reorder": [("sensor", {"p": 0.2})],
    "battery_capacity_loss": [("battery", {"loss": 0.99}), ("battery", {"loss": 0.5})],
    "battery_cell_fail": [("battery", {"cells": 1})],
    "battery_drain": [("battery", {"factor": 1000.0}), ("battery", {"factor": 100.0})],
}
#: the kinds --quick also flies on the ground mission
QUICK_GROUND = ("rotor_loss", "wind", "payload", "sensor_off", "link_drop")

SHORT = """name = "matrix-short"
start = [0.0, 0.0, -2.0]
start_yaw = 0.0
[[item]]
kind = "line"
to = [2.0, 0.0, -2.0]
duration = 8.0
hold = 2.0
yaw = 0.0
"""


def _toml(v) -> str:
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml(x)}" for k, x in v.items()) + " }"
    return json.dumps(v)


def scenario_file(path: Path, start: str, fault: dict) -> Path:
    body = [f'name = "matrix-{fault["kind"]}"', 'description = "fault matrix run"', f'start = "{start}"',
            "[autopilot]", '"estimator.feedback" = true', "[[faults]]"]
    body += [f"{k} = {_toml(v)}" for k, v in fault.items()]
    path.write_text("\n".join(body) + "\n")
    return path


def missions(tmp: Path, quick: bool) -> dict[str, dict]:
    """name -> {"start", "file" (None: the packaged one), "onset_s", "from_release"}."""
    if not quick:
        return {"paper": {"start": "paper", "file": None, "onset_s": 60.0, "from_release": True},
                "ground": {"start": "ground", "file": None, "onset_s": 60.0, "from_release": True}}
    (tmp / "short.toml").write_text(SHORT)
    short = load_mission(str(tmp / "short.toml"))
    takeoff = MissionItem(0, mi.MAV_FRAME_LOCAL_NED, mi.MAV_CMD_NAV_TAKEOFF, param4=math.nan, z=short.start[2])
    land = MissionItem(0, mi.MAV_FRAME_LOCAL_NED, mi.MAV_CMD_NAV_LAND, param4=math.nan)
    items = [it.renumbered(i) for i, it in enumerate([takeoff, *items_from_mission(short), land])]
    (tmp / "ground_short.json").write_text(items_to_text(items, "json"))
    mission_items(tmp / "ground_short.json")                # checks it reads back
    return {"paper": {"start": "paper", "file": str(tmp / "short.toml"), "onset_s": 3.0, "from_release": True},
            "ground": {"start": "ground", "file": str(tmp / "ground_short.json"), "onset_s": 6.0,
                       "from_release": True}}


#: the odometry checks' failsafe events (their "name"), as the table says them
_WATCHED = {"odometry_frozen": "odometry frozen", "odometry_jump": "odometry jump"}


def _detection(events: list[tuple[float, dict]], onset: float | None) -> str | None:
    """The vehicle's first detection at or after the onset, "<delay> (<what>)": a "rotor_failure" event of
    its rotor failure detection (quav_autopilot/app.py) or the entry of an odometry check's failsafe."""
    if onset is None:
        return None
    for t, e in events:
        if t < onset - 1e-9:
            continue
        kind, v = e.get("kind"), e.get("value")
        if kind == "rotor_failure":
            return f"{t - onset:.3f} (rotor {e.get('rotor')})"
        if kind == "failsafe" and isinstance(v, dict) and v.get("name") in _WATCHED and v.get("phase") == "entry":
            return f"{t - onset:.3f} ({_WATCHED[v['name']]})"
    return None


def classify(summary: dict, events: list[tuple[float, dict]], onset: float | None) -> tuple[str, float | None]:
    """(outcome class, detection delay [s] after the onset or None)."""
    name = (summary.get("outcome") or {}).get("name", "error")
    texts = [(t, str(e.get("value", e.get("text", "")))) for t, e in events if e.get("kind") in ("text", "failsafe")]
    after = [(t, s) for t, s in texts if onset is None or t >= onset - 1e-9]
    detected = _detection(events, onset)
    failsafe = any("failsafe" in s.lower() for _, s in after) or any(
        e.get("kind") == "failsafe" for t, e in events if onset is None or t >= onset - 1e-9)
    if name == "completed":
        return ("completed, failsafe announced" if failsafe else "completed"), detected
    if name in ("failsafe",):
        return "failsafe taken", detected
    if name in ("lost", "over-speed", "non-finite", "ground-impact"):
        return f"lost ({name})", detected
    return ("failsafe taken" if failsafe else name), detected


def one(tmp: Path, mission: dict, kind: str, target: str, params: dict, k: int) -> dict:
    fault = {"id": "f", "kind": kind, "target": target, "onset_s": mission["onset_s"],
             "from_release": mission["from_release"], "params": params}
    out = tmp / f"run{k}"
    sc = scenario_file(tmp / f"s{k}.toml", mission["start"], fault)
    wall = time.monotonic()
    status, s = fly(SitlOptions(scenario=str(sc), mission=mission["file"], out=str(out), free_ports=True,
                                quiet=True, mission_timeout_s=None if mission["file"] is None else 60.0))
    row = {"kind": kind, "target": target, "params": params, "wall_s": round(time.monotonic() - wall, 1),
           "rtf": s.get("real_time_factor")}
    f = next((x for x in (s.get("faults") or {}).get("faults", []) if x["id"] == "f"), None)
    try:
        events = list(read_log(out / "autopilot.mcap", topics="/autopilot/events",
                               allow_truncated=True).messages("/autopilot/events"))
    except (OSError, ValueError, KeyError):
        events = []
    row["outcome"], det = classify(s, events, None if f is None else f["on_s"])
    row["outcome_text"] = (s.get("outcome") or {}).get("message", s.get("error", ""))
    row["detected_s"] = det
    if f is None:
        row["note"] = "the fault never took effect (the flight ended first)"
        return row
    tr = f.get("truth_after_onset") or {}
    row["truth_peak_m"], row["truth_rms_m"] = tr.get("peak_m"), tr.get("rms_m")
    est = (f.get("estimator") or {}).get("force") or {}
    row["est_force_peak_n"], row["est_settle_s"] = est.get("peak"), est.get("settle_s")
    row["true_force_peak_n"] = est.get("true_peak")
    return row


def _fmt(v, unit="") -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.3g}{unit}"
    return str(v)


def markdown(rows: list[dict], title: str) -> str:
    out = [title, "", "| mission | kind | target | params | outcome | truth peak / RMS after onset [m] | "
                      "f̂ error peak [N] (true peak) | f̂ within 5 % after [s] | detected after [s] |",
           "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        params = ", ".join(f"{k}={v}" for k, v in r["params"].items()) or "-"
        out.append(f"| {r['mission']} | {r['kind']} | {r['target']} | {params} | {r['outcome']} | "
                   f"{_fmt(r.get('truth_peak_m'))} / {_fmt(r.get('truth_rms_m'))} | "
                   f"{_fmt(r.get('est_force_peak_n'))} ({_fmt(r.get('true_force_peak_n'))}) | "
                   f"{_fmt(r.get('est_settle_s')) if 'est_settle_s' in r and r['est_settle_s'] is not None else ('never' if r.get('est_force_peak_n') is not None else '-')} | "
                   f"{_fmt(r.get('detected_s'))} |")
    return "\n".join(out) + "\n"


def plan(missions, quick: bool, every: bool = False, kinds=None) -> list[tuple[str, str, str, dict]]:
    """(mission, kind, target, params) of every flight, in flying order: full, every magnitude on both
    missions; quick, the first magnitude of each kind and, on the ground mission, QUICK_GROUND's kinds only
    (unless kinds are named); quick and every, every magnitude of every kind on both short missions."""
    out = []
    for mname in missions:
        for kind, mags in MAGNITUDES.items():
            if kinds and kind not in kinds:
                continue
            if quick and not every and mname == "ground" and kind not in QUICK_GROUND and not kinds:
                continue
            out += [(mname, kind, target, params) for target, params in (mags[:1] if quick and not every else mags)]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one magnitude per kind, short missions (~30 flights)")
    ap.add_argument("--every-magnitude", action="store_true",
                    help="with --quick: every magnitude of every kind on both short missions (~110 flights)")
    ap.add_argument("--kinds", nargs="+", help="only these fault kinds")
    ap.add_argument("--missions", nargs="+", choices=("paper", "ground"), default=["paper", "ground"])
    ap.add_argument("--out", default="runs/fault_matrix", help="folder for fault_matrix.md and .json")
    a = ap.parse_args(argv)
    if a.every_magnitude and not a.quick:
        ap.error("--every-magnitude goes with --quick (the full matrix flies every magnitude already)")
    unknown = [k for k in (a.kinds or []) if k not in KINDS]
    if unknown:
        ap.error(f"unknown kinds {unknown} (known: {', '.join(KINDS)})")
    missing = [k for k in KINDS if k not in MAGNITUDES]
    if missing:
        print(f"note: no magnitudes defined for {missing}", file=sys.stderr)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        ms = missions(tmp, a.quick)
        for k, (mname, kind, target, params) in enumerate(plan(a.missions, a.quick, a.every_magnitude, a.kinds), 1):
            r = {"mission": mname, **one(tmp, ms[mname], kind, target, params, k)}
            rows.append(r)
            print(f"[{time.monotonic() - t0:6.0f} s] {mname:6s} {kind:16s} {target:9s} {r['outcome']:>16s} "
                  f"truth peak {_fmt(r.get('truth_peak_m'))} m ({r['wall_s']} s wall)", flush=True)
            (out / "fault_matrix.json").write_text(json.dumps(rows, indent=1))
    scope = ("quick, every magnitude: short missions" if a.every_magnitude else
             "quick: one magnitude per kind, short missions" if a.quick else "full")
    title = (f"Fault matrix ({scope}; "
             f"lockstep, default profile, estimator fed back; {len(rows)} flights, "
             f"{time.monotonic() - t0:.0f} s wall)")
    (out / "fault_matrix.md").write_text(markdown(rows, title))
    print(markdown(rows, title))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
