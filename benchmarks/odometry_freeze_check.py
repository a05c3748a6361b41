"""False-alarm check of the frozen-odometry watch (quav_autopilot/estimation/position_watch.py,
FS_ODOM_STALE_T): fly scenarios offline and feed the watch, every step, what lockstep ODOMETRY would carry
(the plant's position and velocity rounded to float32, as the wire packs them; sensor noise off, as the
paper scenarios fly). Prints per run the longest time the position stayed bit-identical, the most the
velocity moved the vehicle meanwhile, and whether the watch would have refused the source.

    python benchmarks/odometry_freeze_check.py                       # S1-S8, default and paper profiles
    python benchmarks/odometry_freeze_check.py --scenarios S1 S5 --profiles paper
"""
from __future__ import annotations

import argparse
import struct
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gcs_tools.offline import build_run, fly  # noqa: E402
from quav_autopilot.config import autopilot_config  # noqa: E402
from quav_autopilot.control.config import load_profile  # noqa: E402
from quav_autopilot.estimation.position_watch import FrozenPosition  # noqa: E402

_F3 = struct.Struct("<3f")


def f32(v) -> tuple:
    return _F3.unpack(_F3.pack(*v))


def check(scenario: str, profile: str, timeout: float) -> dict:
    run = build_run(scenario, controller_overrides=load_profile(profile))
    w = FrozenPosition(timeout)
    worst = {"same_s": 0.0, "moved_m": 0.0, "refused": 0, "first_refused_t": None}

    def hook(t, s, ref, c, plant):
        x = plant.state
        ok = w.update(t, f32(x[0:3]), f32(x[3:6]))
        if t - w.since > worst["same_s"]:
            worst["same_s"] = t - w.since
        d = (w._dx * w._dx + w._dy * w._dy + w._dz * w._dz) ** 0.5
        worst["moved_m"] = max(worst["moved_m"], d)
        if not ok:
            worst["refused"] += 1
            if worst["first_refused_t"] is None:
                worst["first_refused_t"] = t
    out = fly(run, on_step=hook)
    worst["outcome"] = out["outcome"]["name"]
    return worst


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenarios", nargs="+", default=[f"S{i}" for i in range(1, 9)])
    ap.add_argument("--profiles", nargs="+", default=["default", "paper"])
    ap.add_argument("--timeout", type=float, default=autopilot_config().failsafe["odom_stale_t"],
                    help="FS_ODOM_STALE_T [s] (default: autopilot.toml's)")
    a = ap.parse_args(argv)
    print(f"FS_ODOM_STALE_T {a.timeout:g} s; per run: longest bit-identical position [s], most the velocity "
          "moved meanwhile [m], samples refused")
    alarms = 0
    for sc in a.scenarios:
        for prof in a.profiles:
            r = check(sc, prof, a.timeout)
            alarms += r["refused"] > 0
            print(f"| {sc} | {prof} | {r['same_s']:.3f} | {r['moved_m']:.2e} | {r['refused']}"
                  + (f" (from {r['first_refused_t']:.3f} s)" if r["refused"] else "") + f" | {r['outcome']} |",
                  flush=True)
    print(f"runs with a refused sample: {alarms}")
    return 1 if alarms else 0


if __name__ == "__main__":
    raise SystemExit(main())
