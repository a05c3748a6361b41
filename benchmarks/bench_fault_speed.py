"""What faults cost lockstep speed, side by side in one run: no fault, ten active faults, and no fault with
another commit's code (the one before, by default).

Each configuration flies the same short mission (a line and back, S1 paper start, lockstep UDP, logs at
100 Hz) with `quav-sitl run` in its own process tree; the other commit's tree is unpacked with `git archive`
into a temporary folder and put first on PYTHONPATH, so the same venv runs its code. Configurations are
alternated round by round so that a change in the shared machine's load hits all of them alike; the
real-time factor is the mission's vehicle seconds over its wall seconds (summary.json), beside the plant's
own work per step (its STATS line's step_us: reply in to sample out, the faults' share). Also printed: the
cost of one row appended to a packed block channel (the per-step truth / reference record).

The issue's targets: no fault unchanged within noise against the commit before; ten active faults cost at
most 10 % (ratio >= 0.90).

    .venv/bin/python benchmarks/bench_fault_speed.py                    # 3 rounds, 20 s mission, base main
    .venv/bin/python benchmarks/bench_fault_speed.py --rounds 5 --base HEAD~1 --seconds 30
    .venv/bin/python benchmarks/bench_fault_speed.py --rounds 7 --base afdf285 --base-faults   # both, both commits

Also printed: each round's ten faults / no fault (the two flights back to back), and their median; and the
plant's median lockstep exchange (reply to reply, its STATS cycle_us): a whole flight's real-time factor
takes every burst of the shared host's other load, the median exchange hardly any, so it is the steadier
measure of the same cost.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: ten faults active from 0.5 s after the release to the end, one or more of each group, none that
#: the vehicle cannot fly through
TEN_FAULTS = [
    {"kind": "rotor_loss", "target": "rotor1", "params": {"loss": 0.1}},
    {"kind": "motor_lag", "target": "rotor3", "params": {"tau_s": 0.005}},
    {"kind": "wrench_sine", "params": {"force_world": [0.05, 0.0, 0.0], "freq_hz": 0.5}},
    {"kind": "wind", "params": {"mean_ned": [2.0, 0.0, 0.0], "gust_sigma": 0.5, "altitude_m": 2.0}},
    {"kind": "payload", "params": {"mass_kg": 0.02}},
    {"kind": "sensor_noise", "target": "gyro", "params": {"sigma": 0.001}},
    {"kind": "sensor_bias", "target": "mag", "params": {"bias": [0.01, 0.0, 0.0]}},
    {"kind": "gps_degrade", "params": {"fix_type": 3, "satellites": 8}},
    {"kind": "link_duplicate", "target": "sensor", "params": {"p": 0.01}},
    {"kind": "link_drop", "target": "actuator", "params": {"p": 0.01}},
]


def _toml_value(v) -> str:
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    return json.dumps(v)


def scenario_text(faults) -> str:
    lines = ['name = "bench"', 'description = "fault speed benchmark"', 'start = "paper"']
    for f in faults:
        lines.append("[[faults]]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in {"onset_s": 0.5, **f}.items()]
    return "\n".join(lines) + "\n"


def mission_text(seconds: float) -> str:
    leg = max(1.0, seconds / 2.0 - 1.0)
    return f"""name = "bench"
start = [0.0, 0.0, -2.0]
start_yaw = 0.0
[[item]]
kind = "line"
to = [2.0, 0.0, -2.0]
duration = {leg}
hold = 1.0
yaw = 0.0
[[item]]
kind = "line"
to = [0.0, 0.0, -2.0]
duration = {leg}
hold = 1.0
yaw = 0.0
"""


def unpack(rev: str, dest: Path) -> str:
    """The tree of `rev` in dest; returns its short hash."""
    sha = subprocess.run(["git", "rev-parse", "--short", rev], cwd=ROOT, capture_output=True, text=True,
                         check=True).stdout.strip()
    dest.mkdir(parents=True, exist_ok=True)
    archive = subprocess.run(["git", "archive", rev], cwd=ROOT, capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    return sha


def fly(code: Path, scenario: Path, mission: Path, out: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(code)}
    argv = [sys.executable, "-m", "gcs_tools.sitl_cli", "run", "--scenario", str(scenario), "--mission", str(mission),
            "--free-ports", "--out", str(out), "--json"]
    r = subprocess.run(argv, cwd=code, env=env, capture_output=True, text=True, timeout=900)
    try:
        s = json.loads((out / "summary.json").read_text())
    except (OSError, ValueError):
        return {"error": f"exit {r.returncode}: {r.stderr[-400:]}"}
    step = ((s.get("plant_stats") or {}).get("step_us") or {})
    cycle = ((s.get("plant_stats") or {}).get("cycle_us") or {})
    return {"rtf": s.get("real_time_factor"), "outcome": (s.get("outcome") or {}).get("name"),
            "wall_s": s.get("wall_s"), "sim_s": s.get("sim_s"), "plant_step_us": step.get("p50"),
            "cycle_us": cycle.get("p50")}


def block_add_cost(n: int = 200_000) -> float:
    """µs per row appended to a 4-column block channel (the per-step truth / reference record)."""
    sys.path.insert(0, str(ROOT))
    from quav_telemetry import LogWriter
    with tempfile.TemporaryDirectory() as tmp:
        with LogWriter(Path(tmp) / "b.mcap") as log:
            add = log.block_channel("/b", {"t": "float", "p": 3}).add
            t0 = time.perf_counter()
            for k in range(n):
                add(k * 1e-3, 1.0, 2.0, 3.0)
            return (time.perf_counter() - t0) / n * 1e6


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=20.0, help="mission length (vehicle s)")
    ap.add_argument("--base", default="main", help="the commit to compare the no-fault run with ('' to skip)")
    ap.add_argument("--base-faults", action="store_true", help="fly the ten faults with the base commit too")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        clean, faulty, mission = tmp / "clean.toml", tmp / "ten.toml", tmp / "mission.toml"
        clean.write_text(scenario_text([]))
        faulty.write_text(scenario_text(TEN_FAULTS))
        mission.write_text(mission_text(a.seconds))
        configs = {"no fault": (ROOT, clean), "ten faults": (ROOT, faulty)}
        if a.base:
            sha = unpack(a.base, tmp / "base")
            configs[f"no fault @ {sha}"] = (tmp / "base", clean)
            if a.base_faults:
                configs[f"ten faults @ {sha}"] = (tmp / "base", faulty)
        runs: dict[str, list] = {k: [] for k in configs}
        for r in range(a.rounds):
            for name, (code, sc) in configs.items():
                res = fly(code, sc, mission, tmp / f"{r}-{len(runs[name])}-{name.replace(' ', '_')}")
                runs[name].append(res)
                if not a.json:
                    print(f"round {r + 1} {name:>20s}: " + (f"{res['rtf']:.2f}x ({res['outcome']}), plant step "
                                                          f"p50 {res['plant_step_us']} us, exchange p50 "
                                                          f"{res['cycle_us']} us" if "rtf" in res
                                                          else res["error"]), flush=True)
    med = {k: statistics.median([x["rtf"] for x in v if x.get("rtf")] or [float("nan")]) for k, v in runs.items()}
    step = {k: statistics.median([x["plant_step_us"] for x in v if x.get("plant_step_us")] or [float("nan")])
            for k, v in runs.items()}
    cyc = {k: statistics.median([x["cycle_us"] for x in v if x.get("cycle_us")] or [float("nan")])
           for k, v in runs.items()}
    ref = med["no fault"]
    # within a round the two flights are back to back: their ratio is less exposed to the host's drift
    per_round = {}
    for k in runs:
        if k.startswith("ten faults"):
            clean_k = "no fault" + k[len("ten faults"):]
            per_round[k] = [t["rtf"] / c["rtf"] for t, c in zip(runs[k], runs[clean_k]) if t.get("rtf") and c.get("rtf")]
    report = {"mission_s": a.seconds, "rounds": a.rounds, "median_rtf": med, "median_plant_step_us": step,
              "ratio_to_no_fault": {k: v / ref for k, v in med.items()},
              "round_ratios": per_round, "median_exchange_us": cyc, "block_add_us": block_add_cost(), "runs": runs}
    if a.json:
        print(json.dumps(report))
        return 0
    print(f"\nlockstep UDP, {a.seconds:g} s mission, median of {a.rounds} alternated rounds:")
    for k, v in med.items():
        print(f"  {k:>20s}: {v:6.2f}x real time   ratio to no fault {v / ref:.3f}   "
              f"plant step (reply in -> sample out) p50 {step[k]:.1f} us")
    print(f"  ten faults / no fault = {med['ten faults'] / ref:.3f} (target >= 0.90)")
    print(f"  lockstep exchange (reply to reply) p50, median over the rounds: no fault {cyc['no fault']:.1f} us, "
          f"ten faults {cyc['ten faults']:.1f} us: speed ratio {cyc['no fault'] / cyc['ten faults']:.3f}")
    for k, v in per_round.items():
        print(f"  {k} / its no fault, round by round: {', '.join(f'{x:.3f}' for x in v)}; median "
              f"{statistics.median(v) if v else float('nan'):.3f}")
    print(f"  one row appended to a block channel: {report['block_add_us']:.2f} us")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
