"""How well the wrench estimator's f_hat follows the true wind drag, offline (S7 by default).

Flies the scenario in process (gcs_tools.offline, the vehicle's rotor failure detection on, as `quav-sitl
offline` does) and compares, per horizontal world axis over the whole mission, f_hat at each step with the
drag force the plant applied over the step before it (the fault wrench the estimator has just seen;
S7 has no other): Pearson correlation, RMS of the drag and of f_hat - drag. Also prints the truth peak /
RMS (of the norm and per axis) and the detector's verdict (any alarm on a wind run is a false one).

    .venv/bin/python benchmarks/wind_drag_estimate.py                   # S7, default profile
    .venv/bin/python benchmarks/wind_drag_estimate.py --set estimator.force_scale=1
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gcs_tools import offline  # noqa: E402
from gcs_tools.offline import build_run  # noqa: E402
from quav_autopilot.control.config import load_profile  # noqa: E402
from quav_sitl_plant.dynamics import Plant  # noqa: E402


class _RecordingPlant(Plant):
    """The plant, keeping the last fault force it was given (the drag, in a wind run)."""

    applied = (0.0, 0.0, 0.0)

    def set_fault_wrench(self, force_world=(0.0, 0.0, 0.0), torque_body=(0.0, 0.0, 0.0), extra_mass=0.0):
        self.applied = tuple(force_world)
        super().set_fault_wrench(force_world, torque_body, extra_mass)


def measure(scenario: str = "S7", profile: str = "default", overrides: dict | None = None) -> dict:
    run = build_run(scenario, controller_overrides={**load_profile(profile), **(overrides or {})})
    rows: list[tuple[float, ...]] = []

    def hook(t, s, ref, ctrl, plant):
        f, d = ctrl.estimator.f_hat, plant.applied       # d: the force over the step that led to this state
        x, r = plant.position, ref.p
        rows.append((t, f[0], f[1], d[0], d[1], math.dist(x, r)))

    offline.Plant = _RecordingPlant
    try:
        summary = offline.fly(run, on_step=hook, fdi=True)
    finally:
        offline.Plant = Plant
    a = np.asarray(rows)
    out = {"scenario": scenario, "profile": profile, "outcome": summary["outcome"]["name"],
           "truth_peak_m": float(a[:, 5].max()), "truth_rms_m": float(np.sqrt(np.mean(a[:, 5] ** 2))),
           "truth_axes_peak_m": summary["truth"]["peak"]["pos"], "truth_axes_rms_m": summary["truth"]["rms"]["pos"],
           "rotor_failure": summary.get("rotor_failure"), "axes": {}}
    for i, name in ((0, "x"), (1, "y")):
        f_hat, drag = a[:, 1 + i], a[:, 3 + i]
        out["axes"][name] = {"pearson": float(np.corrcoef(f_hat, drag)[0, 1]),
                             "drag_rms_n": float(np.sqrt(np.mean(drag ** 2))),
                             "error_rms_n": float(np.sqrt(np.mean((f_hat - drag) ** 2)))}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="S7")
    ap.add_argument("--profile", default="default")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="controller setting over the profile, e.g. --set estimator.force_scale=1")
    a = ap.parse_args(argv)
    sets = {k: json.loads(v) for k, _, v in (x.partition("=") for x in a.set)}
    r = measure(a.scenario, a.profile, sets)
    axes = " ".join(f"{p * 1e3:.2f}/{q * 1e3:.2f}" for p, q in zip(r["truth_axes_peak_m"], r["truth_axes_rms_m"]))
    print(f"{r['scenario']}, profile {r['profile']}: {r['outcome']}; truth |plant - reference| peak "
          f"{r['truth_peak_m'] * 1e3:.2f} mm, RMS {r['truth_rms_m'] * 1e3:.2f} mm (x y z peak/RMS: {axes} mm); "
          f"rotor alarm: {r['rotor_failure'] or 'none'}")
    for name, m in r["axes"].items():
        print(f"  {name}: Pearson(f_hat, drag) {m['pearson']:.4f}, drag RMS {m['drag_rms_n']:.3f} N, "
              f"f_hat - drag RMS {m['error_rms_n']:.3f} N")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
