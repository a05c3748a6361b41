"""Ground-station side costs, measured side by side in one run (.venv/bin/python benchmarks/bench_gcs.py).

Prints, on this machine:
  1. the vehicle's GCS side per simulated second (GcsLink.tick at 250 Hz, every message packed as the
     runner sends it) with the full stream set against the basic one (HEARTBEAT, SYS_STATUS, ATTITUDE,
     LOCAL/GLOBAL_POSITION, EXTENDED_SYS_STATE, MISSION_CURRENT, HOME_POSITION) - the share of a 1 kHz
     lockstep second (~100 ms of wall time at 10x) it takes;
  2. a whole parameter-list download, vehicle ParamService <-> ground ParamClient over packed bytes,
     in simulated time and in wall time per parameter;
  3. reading a run's autopilot log for a report: messages per second of quav-gcs report's loader.
"""
from __future__ import annotations

import math
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from quav_autopilot.app import Autopilot  # noqa: E402
from quav_autopilot.config import autopilot_config  # noqa: E402
from quav_autopilot.control.config import controller_config  # noqa: E402
from quav_autopilot.estimation.state import VehicleState  # noqa: E402
from quav_autopilot.link.gcs import GcsLink  # noqa: E402
from quav_autopilot.link.snapshot import ControlOutputs  # noqa: E402
from quav_autopilot.link import streams  # noqa: E402

BASIC = {0, 1, 30, 32, 33, 42, 242, 245}


def gcs_second(full: bool, seconds: float = 5.0) -> tuple[float, int]:
    """Wall seconds per simulated second of the GCS side, and messages per simulated second."""
    ap = Autopilot(autopilot_config(), controller_config())
    link = GcsLink(ap.vehicle, params=ap.param_service)
    ap.attach_gcs(link)
    if not full:
        for msgid in set(streams.BUILDERS) - BASIC:
            link.set_interval(msgid, -1)
    ap.vehicle.publish_state(VehicleState(t=0.0, p=(0.1, 0.2, -2.0), v=(0.1, 0.0, 0.0), q=(1.0, 0.0, 0.0, 0.0),
                                   omega=(0.0, 0.0, 0.0)))
    ap.vehicle.publish_control(ControlOutputs((0.25,) * 4, 6.4, 12.5, (0.0, 0.0, 0.0), (0.1, 0.2, -2.0), (0.0, 0.0, 0.0),
                                              (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 10.0, 0.1), True))
    n = 0
    steps = int(seconds * 250)
    t0 = time.perf_counter()
    for k in range(steps):
        now = k * 0.004
        for m in link.tick(now):
            link.encode(m)
            n += 1
    wall = time.perf_counter() - t0
    return wall / seconds, round(n / seconds)


def param_download() -> tuple[float, float, int]:
    from gcs_tools.param_client import ParamClient
    ap = Autopilot(autopilot_config(), controller_config())
    svc = ap.param_service
    vmav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)      # the vehicle's encoder
    g = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    vparse, gparse = mavlink.MAVLink(None), mavlink.MAVLink(None)
    client = ParamClient(g, (1, 1))
    now = 0.0
    t0 = time.perf_counter()
    out = client.start_list(now)
    while client.busy:
        back = []
        for m in out:
            for msg in vparse.parse_buffer(bytearray(m.pack(g))) or []:
                back += svc.handle(msg, now)
        back += svc.tick(now)
        out = []
        for m in back:
            for msg in gparse.parse_buffer(bytearray(m.pack(vmav))) or []:
                out += client.handle(msg, now)
        out += client.tick(now)
        now += 0.004
    wall = time.perf_counter() - t0
    return now, wall, len(client.values)


def report_read(seconds: float = 20.0) -> tuple[float, int]:
    """A synthetic full-rate autopilot log of `seconds`, read back as quav-gcs report does."""
    from quav_telemetry import LogWriter
    from quav_autopilot.telemetry.recorder import ControlRecorder
    from gcs_tools.report import build_report, load_run
    from quav_autopilot.control.cascade import FlightController
    from quav_autopilot.guidance import paper_mission

    path = Path(tempfile.mkdtemp()) / "autopilot.mcap"
    log = LogWriter(path)
    rec = ControlRecorder(log)
    ctrl = FlightController(controller_config())
    mission = paper_mission()
    n = int(seconds * 1000)
    for k in range(n):
        t = k * 1e-3
        ref = mission.sample(t)
        s = VehicleState(t=t, p=ref.p, v=ref.v, q=(1.0, 0.0, 0.0, 0.0), omega=(0.0, 0.0, 0.0))
        ctrl.step(s, ref)
        rec.record(t, s, ref, ctrl)
    log.metadata("summary", {"mission_start_s": "0.0", "duration_s": str(seconds)})
    log.close()
    t0 = time.perf_counter()
    build_report(load_run(path))
    wall = time.perf_counter() - t0
    return wall, n * 6


def main() -> None:
    print("1. the vehicle's GCS side, per simulated second (tick at 250 Hz + packing)")
    basic, n_basic = gcs_second(False)
    full, n_full = gcs_second(True)
    print(f"   basic streams: {n_basic} msg/s, {basic * 1e3:.2f} ms wall per simulated s")
    print(f"   full set     : {n_full} msg/s, {full * 1e3:.2f} ms wall per simulated s "
          f"(x{full / basic:.2f} the basic set; {100 * full / 0.1:.1f} % of the 100 ms a simulated second takes at 10x)")
    sim_s, wall, count = param_download()
    print(f"2. parameter list: {count} parameters in {sim_s * 1e3:.0f} ms of vehicle time (paced "
          f"{count / max(sim_s, 1e-9):.0f}/s), {wall / count * 1e6:.0f} us wall per parameter round trip in-process")
    wall, msgs = report_read()
    print(f"3. report of a 20 s full-rate log: {wall:.2f} s for {msgs} messages = {msgs / wall / 1e3:.0f}k msg/s "
          f"(a 150 s full-rate S5 log: ~{150 / 20 * wall:.0f} s)")
    if not math.isfinite(full):
        raise SystemExit(1)


if __name__ == "__main__":
    main()
