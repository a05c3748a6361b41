"""Disturbance envelope: the largest step force per world axis (+-x, +-y, +-z) and body torque per axis
that the vehicle survives on the paper mission, per gain profile and onset, found by bisection.

Survives: over [onset, onset + 10 s] the peak truth position error stays below 5 cm and no rotor is
pinned at a limit (omega_min or omega_max) for more than 0.1 s. The estimator is fed back. The offline
loop flies the very classes the SITL flies; the plant's state is the truth. Each run is flown to its
onset once and copied for every trial, so a trial costs only its 10 s.

    python benchmarks/disturbance_envelope.py                       # default and paper profiles, all onsets
    python benchmarks/disturbance_envelope.py --profiles default --onsets 0 --json
    python benchmarks/disturbance_envelope.py --check default        # the robustness table's cases
"""
from __future__ import annotations

import argparse
import copy
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gcs_tools.offline import _yaw_quaternion, build_run  # noqa: E402
from quav_autopilot.control.cascade import FlightController  # noqa: E402
from quav_autopilot.control.config import load_profile  # noqa: E402
from quav_autopilot.estimation.state import VehicleState  # noqa: E402
from quav_sitl_plant.dynamics import Plant  # noqa: E402
from quav_sitl_plant.wrench import ExternalWrench  # noqa: E402

PEAK_LIMIT_M = 0.05
PIN_LIMIT_S = 0.1
SPAN_S = 10.0
ONSETS = (0.0, 20.0, 95.0)
#: (label, unit vector of force_world [N], unit vector of torque_body [N m], upper bound of the search)
AXES = [("+x", (1, 0, 0), (0, 0, 0), 8.0), ("-x", (-1, 0, 0), (0, 0, 0), 8.0),
        ("+y", (0, 1, 0), (0, 0, 0), 8.0), ("-y", (0, -1, 0), (0, 0, 0), 8.0),
        ("+z", (0, 0, 1), (0, 0, 0), 8.0), ("-z", (0, 0, -1), (0, 0, 0), 8.0),
        ("roll", (0, 0, 0), (1, 0, 0), 1.0), ("pitch", (0, 0, 0), (0, 1, 0), 1.0),
        ("yaw", (0, 0, 0), (0, 0, 1), 0.3)]

_snapshots: dict = {}


class OfflineLoop:
    """gcs_tools.offline.fly's closed loop, one step at a time (so that it can be copied mid-flight)."""

    def __init__(self, run):
        self.dt = run.controller_cfg.dt
        self.mission = run.mission
        self.ctrl = FlightController(run.controller_cfg)
        self.plant = Plant(run.vehicle, self.dt, position=run.mission.start,
                           quaternion=_yaw_quaternion(run.mission.start_yaw), wrench=run.scenario.wrench)
        self.k = 0

    @property
    def t(self) -> float:
        return self.k * self.dt

    def step(self) -> None:
        t, p = self.k * self.dt, self.plant
        s = VehicleState(t, p.position, p.velocity, p.quaternion, p.body_rates)
        p.step(p.rotors.omegas_from_commands(self.ctrl.step(s, self.mission.sample(t))))
        self.k += 1

    def run_until(self, t_end: float) -> None:
        while self.t < t_end - 0.5 * self.dt:
            self.step()


def _loop_at(profile: str, onset: float, feedback: bool = True) -> OfflineLoop:
    key = (profile, onset, feedback)
    if key not in _snapshots:
        over = {**load_profile(profile), "estimator.feedback": feedback}
        loop = OfflineLoop(build_run("S1", controller_overrides=over))
        loop.run_until(onset)
        _snapshots[key] = loop
    return copy.deepcopy(_snapshots[key])


def trial(profile: str, onset: float, force=(0.0, 0.0, 0.0), torque=(0.0, 0.0, 0.0), span: float = SPAN_S,
          feedback: bool = True) -> dict:
    """Fly one step disturbance from `onset` for `span` s; peak truth error, after-2 s peak, longest pin."""
    loop = _loop_at(profile, onset, feedback)
    loop.plant.set_wrench(ExternalWrench(force_world=force, torque_body=torque, t_start=onset))
    w_lo, w_hi = loop.ctrl.mixer.w_min, loop.ctrl.mixer.w_max
    peak = peak2 = pin = run = 0.0
    lost = False
    dt = loop.dt
    end = onset + span
    while loop.t < end - 0.5 * dt:
        loop.step()
        e = loop.ctrl.outer.error        # plant truth minus reference (the offline state is the truth)
        n = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
        if not n < 5.0:                  # gone (or NaN): no need to fly on
            lost, peak = True, max(peak, n) if n == n else math.inf
            break
        peak = max(peak, n)
        if loop.t >= onset + 2.0:
            peak2 = max(peak2, n)
        om = loop.ctrl.omega_cmd
        pinned = min(om) <= w_lo + 1e-9 or max(om) >= w_hi - 1e-9
        run = run + dt if pinned else 0.0
        pin = max(pin, run)
    return {"peak": peak, "peak_after_2s": peak2, "pinned_s": pin, "lost": lost}


def survives(r: dict) -> bool:
    return not r["lost"] and r["peak"] < PEAK_LIMIT_M and r["pinned_s"] <= PIN_LIMIT_S


def largest(profile: str, onset: float, axis: tuple, iters: int = 9) -> float:
    """Bisection on the magnitude along one axis: the largest that survives (within hi / 2**iters)."""
    _, f, t, hi = axis
    lo = 0.0
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        r = trial(profile, onset, tuple(mid * c for c in f), tuple(mid * c for c in t))
        lo, hi = (mid, hi) if survives(r) else (lo, mid)
    return lo


def _job(args):
    profile, onset, i = args
    return profile, onset, AXES[i][0], largest(profile, onset, AXES[i])


def envelope(profiles, onsets, workers: int = 2) -> dict:
    jobs = [(p, o, i) for p in profiles for o in onsets for i in range(len(AXES))]
    out: dict = {}
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for p, o, label, v in pool.map(_job, jobs):
            out.setdefault(p, {}).setdefault(f"{o:g}", {})[label] = v
    return out


def print_table(env: dict) -> None:
    labels = [a[0] for a in AXES]
    print(f"{'profile':8s} {'onset':>6s} " + " ".join(f"{lab:>6s}" for lab in labels))
    print(f"{'':8s} {'[s]':>6s} " + " ".join(f"{'[N]' if i < 6 else '[N m]':>6s}" for i in range(len(labels))))
    for p, by_onset in env.items():
        for o, vals in by_onset.items():
            print(f"{p:8s} {o:>6s} " + " ".join(f"{vals[lab]:6.3f}" for lab in labels))


CHECK_CASES = [(0.1, 0, 0), (-0.1, 0, 0), (0, 0.1, 0), (0, -0.1, 0), (0, 0, 0.1), (0, 0, -0.1),
               (1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1), (0.7, 0.7, 0)]


def check(profile: str, onsets=(0.0, 45.0)) -> None:
    """Peaks of the robustness table's cases: 0.1 N and 1 N steps along every axis, at the release and in
    a hold, with and without the estimator fed back."""
    print(f"profile {profile}: peak / after-2 s peak [mm], longest rotor pin [s]")
    for fb in (True, False):
        for onset in onsets:
            for f in CHECK_CASES:
                r = trial(profile, onset, f, feedback=fb)
                state = "LOST" if r["lost"] else f"{r['peak'] * 1e3:8.2f} / {r['peak_after_2s'] * 1e3:7.2f}"
                print(f"  feedback {'on ' if fb else 'off'} onset {onset:5.1f} s  force {str(f):16s} {state}"
                      f"  pin {r['pinned_s']:.3f}", flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--profiles", nargs="+", default=["default", "paper"])
    ap.add_argument("--onsets", nargs="+", type=float, default=list(ONSETS))
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--check", metavar="PROFILE")
    a = ap.parse_args(argv)
    if a.check:
        check(a.check)
        return 0
    t0 = time.perf_counter()
    env = envelope(a.profiles, a.onsets, a.workers)
    if a.json:
        print(json.dumps(env))
    else:
        print_table(env)
        print(f"({time.perf_counter() - t0:.0f} s wall; bisection to 1/512 of the search range)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
