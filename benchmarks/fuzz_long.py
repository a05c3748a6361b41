"""The fuzzer's long run (quav_wire/fuzz.py): >= 1 M fuzzed datagrams into each receiver's handling path,
in process, plus (--flight) the fuzzed two-process lockstep flight of the test suite as the flight sample.

    nice -n 10 .venv/bin/python benchmarks/fuzz_long.py [--frames 1000000] [--seed 1] [--flight]

In process, deeper than in flight (where both HIL ends drop a stranger's datagram by its source address
before parsing it): the datagrams go straight into the handling code as if from the paired peer,
  * GCS: GcsEndpoint's frame split and pymavlink decode, then GcsLink.handle (and encode of every answer,
    GcsLink.tick every 16 datagrams), the allowed-GCS list set (MAV_GCS_ALLOW1 = 255);
  * autopilot HIL: Autopilot.on_hil, one real plant sample between every 10 fuzzed datagrams, a third of
    the run on each state source (odometry, ground_truth, ground_truth_imu);
  * plant HIL: HilLink.feed from the paired source (lockstep matching on), then HilLink.advance;
  * the plant's fault service (FaultService.handle) on malformed requests (--frames / 10 of them).
A crash is an exception out of one of these calls (the run loops' nets are not used): counted, the first
few printed. Then the receivers' counters, by reason. --flight runs
tests/e2e/test_sitl_flight.py::test_fuzzed_lockstep_flight_equals_the_clean_one (20 000 datagrams per port
during S5, peaks compared with the clean flight to every printed digit) and prints its line.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import subprocess
import sys
import time
import traceback
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from quav_autopilot.app import Autopilot  # noqa: E402
from quav_autopilot.config import autopilot_config  # noqa: E402
from quav_autopilot.control.config import controller_config  # noqa: E402
from quav_autopilot.gcs_endpoint import GcsEndpoint  # noqa: E402
from quav_autopilot.link.gcs import GcsLink  # noqa: E402
from quav_sitl_plant.dynamics import Plant  # noqa: E402
from quav_sitl_plant.faults import FaultSchedule  # noqa: E402
from quav_sitl_plant.faults.service import FaultService, encode  # noqa: E402
from quav_sitl_plant.hil import HilLink  # noqa: E402
from quav_sitl_plant.vehicle import load_vehicle  # noqa: E402
from quav_wire.fuzz import Fuzzer  # noqa: E402

PEER = ("127.0.0.1", 14600)


class Crashes:
    def __init__(self) -> None:
        self.count: dict[str, int] = {}

    def __call__(self, where: str, fn, *args):
        try:
            return fn(*args)
        except Exception:  # noqa: BLE001 - what the fuzzer is looking for
            n = self.count.get(where, 0) + 1
            self.count[where] = n
            if n <= 3:
                print(f"CRASH in {where}:\n{traceback.format_exc()}", flush=True)
            return None


def _autopilot(source: str = "odometry") -> Autopilot:
    cfg = dataclasses.replace(autopilot_config(), lockstep=True, state_source=source)
    ap = Autopilot(cfg, controller_config())
    ap.attach_gcs(GcsLink(ap.vehicle, sysid=cfg.sysid, compid=cfg.compid, params=ap.param_service))
    return ap


def gcs_run(n: int, seed: int, crash: Crashes) -> dict:
    ap = _autopilot()
    assert ap.param_service.set_local({"MAV_GCS_ALLOW1": 255.0}, 0.0) is None
    gcs = ap.gcs
    ep = GcsEndpoint(0, [], own_sysid=1)
    fz = Fuzzer(seed)
    now = 1.0
    answers = 0
    try:
        for i in range(n):
            msgs = crash("GcsEndpoint._decode", ep._decode, fz.gcs_datagram()[1]) or []
            for m in msgs:
                for out in crash("GcsLink.handle", gcs.handle, m, now) or []:
                    answers += crash("GcsLink.encode", gcs.encode, out) is not None
            if i % 16 == 15:
                now += 0.004
                for out in crash("GcsLink.tick", gcs.tick, now) or []:
                    crash("GcsLink.encode", gcs.encode, out)
    finally:
        ep.close()
    st = gcs.link_stats
    return {"datagrams": n, "kinds": dict(fz.counts), "messages": len(fz.by_message),
            "parser": ep.frames.stats.as_dict(), "undecodable": ep.undecodable, "handled": st["received"],
            "not_for_us": st["not_for_us"], "own_echo": st["own_echo"], "unknown": st["unknown"],
            "refused_not_allowed": sum(st["refused_not_allowed"].values()), "commands": st["commands"],
            "handler_errors": st["handler_errors"], "answers": answers}


def hil_run(n: int, seed: int, crash: Crashes) -> tuple[dict, dict]:
    fz = Fuzzer(seed + 1)
    ap_stats: dict = {}
    plant_dropped: dict = {}
    plant_received: dict = {}
    for part, source in enumerate(("odometry", "ground_truth", "ground_truth_imu")):
        ap = _autopilot(source)
        ctrl_dt = controller_config().dt
        plant = Plant(load_vehicle(), ctrl_dt, position=(0.0, 0.0, -2.0), held=True)
        link = HilLink(plant, sysid=1, peer=PEER)
        m = n // 3 + (n % 3 if part == 2 else 0)
        for i in range(m):
            if i % 10 == 0:        # a real step: the plant's sample, the autopilot's reply, one physics step
                reply = crash("Autopilot.on_hil", ap.on_hil, crash("HilLink.sample", link.sample))
                crash("Autopilot.after_step", ap.after_step, ap.clock.now)
                if reply is not None:
                    crash("HilLink.feed", link.feed, reply, PEER, link.time_us)
                crash("HilLink.advance", link.advance)
            data = fz.hil_datagram()[1]
            crash("Autopilot.on_hil", ap.on_hil, data)
            crash("HilLink.feed", link.feed, data, PEER, link.time_us)
        s = ap.stats_dict()
        for k in ("sensor_samples", "stale_samples", "backwards_samples", "time_jumps", "wrong_sysid",
                  "control_errors"):
            ap_stats[k] = ap_stats.get(k, 0) + s[k]
        for k, v in s["hil_parser"].items():
            ap_stats["parser." + k] = ap_stats.get("parser." + k, 0) + v
        for k, v in s["state_source"].items():
            if isinstance(v, int):
                ap_stats["source." + k] = ap_stats.get("source." + k, 0) + v
        c = link.counts()
        for k, v in c["dropped"].items():
            plant_dropped[k] = plant_dropped.get(k, 0) + v
        for k, v in c["received"].items():
            plant_received[k] = plant_received.get(k, 0) + v
    return ap_stats, {"received": plant_received, "dropped": plant_dropped, "kinds": dict(fz.counts)}


def fault_run(n: int, seed: int, crash: Crashes) -> dict:
    svc = FaultService(FaultSchedule(seed=0, dt=0.001))
    fz = Fuzzer(seed + 2)
    for _ in range(n):
        answer = crash("FaultService.handle", svc.handle, fz.fault_payload(), 1.0)
        if answer is not None:
            crash("fault encode", encode, answer)
    return {"requests": n, "accepted": svc.accepted, "refused": svc.refused}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=1_000_000, help="fuzzed datagrams per receiver (default 1 M)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--flight", action="store_true", help="also run the fuzzed lockstep flight test")
    a = p.parse_args()
    crash = Crashes()
    t0 = time.monotonic()
    g = gcs_run(a.frames, a.seed, crash)
    t1 = time.monotonic()
    print(f"GCS: {g['datagrams']} datagrams ({g['messages']} message types; kinds {g['kinds']}) in {t1 - t0:.0f} s",
          flush=True)
    pr = g["parser"]
    print(f"  frames {pr['frames']} (v1 {pr['frames_v1']}, signed {pr['signed']}, unknown id {pr['unknown_msgid']}),"
          f" rejected: bad_crc {pr['bad_crc']}, truncated {pr['truncated']}, bad_length {pr['bad_length']},"
          f" bad_layout {pr['bad_layout']}, garbage bytes {pr['garbage_bytes']}; undecodable {g['undecodable']}")
    print(f"  handled {g['handled']}: not_for_us {g['not_for_us']}, own_echo {g['own_echo']}, unknown {g['unknown']},"
          f" refused (not allowed) {g['refused_not_allowed']}, commands {g['commands']},"
          f" handler_errors {g['handler_errors']}; answers {g['answers']}", flush=True)
    ap, pl = hil_run(a.frames, a.seed, crash)
    t2 = time.monotonic()
    print(f"autopilot HIL: {a.frames} datagrams (kinds {pl['kinds']}) in {t2 - t1:.0f} s: "
          + ", ".join(f"{k} {v}" for k, v in ap.items()), flush=True)
    print(f"plant HIL: {a.frames} datagrams: received {pl['received']}, dropped {pl['dropped']}", flush=True)
    f = fault_run(max(1, a.frames // 10), a.seed, crash)
    t3 = time.monotonic()
    print(f"fault service: {f['requests']} requests, accepted {f['accepted']}, refused {f['refused']}"
          f" in {t3 - t2:.0f} s", flush=True)
    print(f"crashes: {sum(crash.count.values())} {crash.count}", flush=True)
    status = 1 if crash.count else 0
    if a.flight:
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-s", "-p", "no:cacheprovider",
                            "tests/e2e/test_sitl_flight.py::test_fuzzed_lockstep_flight_equals_the_clean_one"],
                           cwd=ROOT, env=env, capture_output=True, text=True)
        lines = [ln for ln in r.stdout.splitlines() if "[fuzzed S5]" in ln or "passed" in ln or "failed" in ln]
        print("flight: " + "\n  ".join(lines) if lines else r.stdout[-2000:], flush=True)
        print("flight peaks equal to the clean flight's to every printed digit: "
              + ("yes" if r.returncode == 0 else "NO (see above)"))
        status = status or r.returncode
    print(f"total {time.monotonic() - t0:.0f} s")
    return status


if __name__ == "__main__":
    sys.exit(main())
