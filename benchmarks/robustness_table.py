"""The robustness table: the sideways (and other) pushes that lost the paper's gains, flown with each gain
profile offline, in lockstep SITL and free-running, scored on the truth.

Scenario files: tests/data/robustness/*.toml (paper mission, the push from the release or from t = 45 s).
Per run: the peak truth position error after the onset, the peak from onset + 2 s on, the longest time a
rotor sat at a limit, and whether the vehicle was lost (error > 1 m). Offline, the plant's state is the
truth at every step; two-process runs are scored from the plant's log (/plant/truth at 1 kHz) against
the autopilot's reference (/autopilot/setpoint), matched by simulated time.

    python benchmarks/robustness_table.py                          # offline + lockstep, default and paper
    python benchmarks/robustness_table.py --modes offline --profiles default
    python benchmarks/robustness_table.py --modes free --only x01_release_fb x1_hold_fb   # speed 1
"""
from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gcs_tools.offline import build_run, fly  # noqa: E402
from quav_autopilot.control.config import load_profile  # noqa: E402
from quav_sitl_plant.scenario import load_scenario  # noqa: E402

SCENARIOS = ROOT / "tests" / "data" / "robustness"
LOST_M = 1.0


def _score(samples, onset: float) -> dict:
    """samples: (t, |truth - reference| [m], pinned) after the onset."""
    peak = peak2 = pin = run = 0.0
    last_t = None
    lost = False
    for t, err, pinned in samples:
        if t < onset:
            continue
        if not err < LOST_M:
            lost = True
        peak = max(peak, err if err == err else math.inf)
        if t >= onset + 2.0:
            peak2 = max(peak2, err)
        dt = 0.0 if last_t is None else t - last_t
        run = run + dt if pinned else 0.0
        pin = max(pin, run)
        last_t = t
    return {"peak_m": peak, "peak_after_2s_m": peak2, "pinned_s": pin, "lost": lost}


def offline(path: Path, profile: str) -> dict:
    sc = load_scenario(str(path))
    run = build_run(sc, controller_overrides=load_profile(profile))
    w_lo, w_hi = run.controller_cfg.omega_min, run.controller_cfg.omega_max
    samples = []

    def hook(t, s, ref, c, plant):
        e = c.outer.error                       # plant state - reference: the truth, offline
        om = c.omega_cmd
        samples.append((t, math.sqrt(e[0] ** 2 + e[1] ** 2 + e[2] ** 2),
                        min(om) <= w_lo + 1e-9 or max(om) >= w_hi - 1e-9))
        if not abs(e[0]) + abs(e[1]) + abs(e[2]) < 1e3:
            raise _Gone
    try:
        fly(run, on_step=hook)
    except _Gone:
        pass
    return _score(samples, sc.wrench.t_start)


class _Gone(Exception):
    pass


def sitl(path: Path, profile: str, lockstep: bool) -> dict:
    from gcs_tools.truth_check import truth_errors

    sc = load_scenario(str(path))
    with tempfile.TemporaryDirectory() as out:
        argv = [sys.executable, "-m", "gcs_tools.sitl_cli", "run", "--scenario", str(path), "--profile", profile,
                "--free-ports", "--log-rate", "1000", "--out", out, "--json"]
        if not lockstep:
            argv.append("--no-lockstep")
        r = subprocess.run(argv, capture_output=True, text=True, cwd=ROOT, timeout=900)
        try:
            summary = json.loads((Path(out) / "summary.json").read_text())
            offset = (summary.get("autopilot_stats", {}).get("clock_sync") or {}).get("offset_s") or 0.0
            t, _, _, err, ok = truth_errors(out, offset)    # the plant's clock, free-running too
        except (OSError, ValueError, KeyError) as exc:      # no logs: the run did not fly
            return {"exit": r.returncode, "error": str(exc)}
        # the wrench's onset counts from the plant's release (the paper start holds the vehicle until armed)
        t0 = summary.get("plant_stats", {}).get("release_s") or (float(t[ok][0]) if ok.any() else 0.0)
        samples = [(float(tk) - t0, float(ek), False) for tk, ek, okk in zip(t, err, ok) if okk]
        out_d = _score(samples, sc.wrench.t_start)
        out_d["exit"] = r.returncode
        out_d["outcome"] = summary.get("outcome", {}).get("name")
        out_d["rotor_rad_s"] = summary.get("rotor_rad_s")
        return out_d


def fmt(r: dict) -> str:
    if "error" in r:
        return f"no flight (exit {r['exit']})"
    if r["lost"]:
        return f"LOST (peak {r['peak_m']:.3g} m)" + (f", outcome {r['outcome']}" if r.get("outcome") else "")
    pin = f"pin {r['pinned_s']:.2f} s" if "rotor_rad_s" not in r else \
        f"rotors {r['rotor_rad_s'][0]:.0f}-{r['rotor_rad_s'][1]:.0f} rad/s"
    return f"{r['peak_m'] * 1e3:.3g} / {r['peak_after_2s_m'] * 1e3:.3g} mm, {pin}" + \
        (f", outcome {r['outcome']}" if r.get("outcome") else "")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--profiles", nargs="+", default=["default", "paper"])
    ap.add_argument("--modes", nargs="+", default=["offline", "lockstep"], choices=["offline", "lockstep", "free"])
    ap.add_argument("--only", nargs="+", help="scenario names (file stems)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    files = sorted(SCENARIOS.glob("*.toml"))
    if a.only:
        files = [f for f in files if f.stem in a.only]
    results = []
    for f in files:
        for prof in a.profiles:
            for mode in a.modes:
                r = offline(f, prof) if mode == "offline" else sitl(f, prof, lockstep=mode == "lockstep")
                results.append({"scenario": f.stem, "profile": prof, "mode": mode, **r})
                if not a.json:
                    print(f"| {f.stem} | {prof} | {mode} | {fmt(r)} |", flush=True)
    if a.json:
        print(json.dumps(results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
