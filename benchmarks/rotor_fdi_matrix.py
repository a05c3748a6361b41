"""Rotor failure detection and isolation from the wrench residual, over a matrix of failures, offline.

Each run flies the paper mission in process (gcs_tools.offline, default gain profile, estimator fed
back) with one rotor losing a fraction of its effectiveness at `--onset` s, and runs the detector as the
vehicle does (quav_autopilot/runtime/rotor_fdi.py: estimation/rotor_fault.py on the estimator's f_hat /
tau_hat at the controller's fault_detection.rate_hz, 100 Hz). It reports the rotor named, the loss
estimated and the detection time after the onset; then the runs that must raise no alarm: S1-S5, wind
and the payload drop (S8). Scored on the truth: the peak |plant - reference| after the onset.

    python benchmarks/rotor_fdi_matrix.py                      # rotors 1-4 x loss 0.3 0.5 0.8 1.0, onset 10 s
    python benchmarks/rotor_fdi_matrix.py --rotors 2 --losses 0.5 --after 3
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path
from types import SimpleNamespace

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gcs_tools.offline import build_run, fly  # noqa: E402
from quav_autopilot.control.config import load_profile  # noqa: E402
from quav_sitl_plant.faults import parse_fault  # noqa: E402
from quav_sitl_plant.scenario import load_scenario  # noqa: E402

WIND = {"kind": "wind", "params": {"mean_ned": [5.0, 0.0, 0.0], "gust_sigma": 2.0, "altitude_m": 4.0}}


def _fly(scenario, faults, duration, profile, onset):
    base = load_scenario(scenario)      # its own faults kept (S8's payload drop), the run's added
    sc = dataclasses.replace(base, faults=base.faults + tuple(parse_fault(f) for f in faults))
    run = build_run(sc, controller_overrides={**load_profile(profile), "estimator.feedback": True})
    seen = {"peak": 0.0}

    def hook(t, s, ref, ctrl, plant):
        if t >= onset:
            seen["peak"] = max(seen["peak"], math.dist(plant.position, ref.p))
    summary = fly(run, duration=duration, on_step=hook, fdi=True)
    d = summary["rotor_failure"]
    return (None if d is None else SimpleNamespace(**d)), seen["peak"], summary["outcome"]["name"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rotors", type=int, nargs="+", default=[1, 2, 3, 4])
    ap.add_argument("--losses", type=float, nargs="+", default=[0.3, 0.5, 0.8, 1.0])
    ap.add_argument("--onset", type=float, default=10.0, help="s into the paper mission")
    ap.add_argument("--after", type=float, default=2.0, help="s flown after the onset")
    ap.add_argument("--profile", default="default")
    ap.add_argument("--no-clean", action="store_true", help="skip the runs that must raise no alarm")
    args = ap.parse_args(argv)
    duration = args.onset + args.after
    print(f"rotor loss at t = {args.onset:g} s, {args.after:g} s flown after it, profile {args.profile}")
    print(f"{'rotor':>5} {'loss':>5} | {'named':>5} {'est. loss':>9} {'after [ms]':>10} | "
          f"{'truth peak [m]':>14} outcome")
    wrong = 0
    for r in args.rotors:
        for k in args.losses:
            f = {"kind": "rotor_loss", "target": f"rotor{r}", "onset_s": args.onset, "params": {"loss": k}}
            d, peak, outcome = _fly("S1", [f], duration, args.profile, args.onset)
            named = "-" if d is None else str(d.rotor)
            if d is not None and d.rotor != r:
                wrong += 1
            est = "" if d is None else f"{d.loss:.2f}"
            after = "" if d is None else f"{(d.t - args.onset) * 1e3:.0f}"
            print(f"{r:>5} {k:>5.2f} | {named:>5} {est:>9} {after:>10} | {peak:>14.3e} {outcome}")
    if not args.no_clean:
        print("no-alarm runs (whole mission):")
        for name, scenario, faults in [(s, s, []) for s in ("S1", "S2", "S3", "S4", "S5", "S8")] + [("wind", "S1", [WIND])]:
            d, peak, outcome = _fly(scenario, faults, None, args.profile, 0.0)
            print(f"  {name:>5}: {'no alarm' if d is None else f'ALARM rotor {d.rotor} at {d.t:.3f} s'}"
                  f"  (outcome {outcome})")
            wrong += d is not None
    print(f"wrong rotors or false alarms: {wrong}")
    return 1 if wrong else 0


if __name__ == "__main__":
    sys.exit(main())
