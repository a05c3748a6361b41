"""Two-process SITL speed, measured side by side in one run (.venv/bin/python benchmarks/bench_sitl.py).

Prints, for UDP and Zenoh: the lockstep real-time factor of the whole 150 s paper mission at 1 kHz (S1,
`quav-sitl run` as shipped: full-rate summary, logs at 100 Hz), the raw two-process ping-pong rate of the
same transport with the HIL messages (quav_wire codec, no control work) in the same run, and their ratio;
and the launch of both processes to ready-to-arm (first heartbeat with a state estimate).
Targets: UDP >= 10x, Zenoh >= 5x, launch <= 2 s.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_wire import ping_pong  # noqa: E402

from gcs_tools.connection import VehicleConnection  # noqa: E402
from gcs_tools.sitl import Process, SitlOptions, _bin, fly  # noqa: E402
from quav_wire.transport import free_port  # noqa: E402


def launch_to_ready(out: Path) -> float:
    """Seconds from starting both processes to a heartbeat and a position from the vehicle."""
    plant_port, gcs_port, listen = free_port("udp"), free_port("udp"), free_port("udp")
    t0 = time.monotonic()
    plant = Process("plant", _bin("quav-plant") + ["--speed", "0", "--port", str(plant_port), "--out", "none"],
                    out / "plant.log")
    ap = Process("autopilot", _bin("quav-autopilot") + ["--plant-port", str(plant_port), "--gcs-port", str(gcs_port),
                                                        "--gcs-remote", f"127.0.0.1:{listen}"], out / "ap.log")
    try:
        with VehicleConnection(("127.0.0.1", listen)) as v:
            v.wait_heartbeat(30.0)
            end = time.monotonic() + 30.0
            while "LOCAL_POSITION_NED" not in v.latest and time.monotonic() < end:
                v.pump(0.01)
            return time.monotonic() - t0
    finally:
        ap.stop()
        plant.stop()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--exchanges", type=int, default=20000)
    ap.add_argument("--transports", default="udp,zenoh")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        ready = [launch_to_ready(tmp) for _ in range(3)]
        print(f"launch to ready-to-arm: best {min(ready):.2f} s, worst {max(ready):.2f} s (target <= 2 s)")
        for transport in args.transports.split(","):
            pp = ping_pong(transport, "quav_wire", args.exchanges)
            status, s = fly(SitlOptions(scenario="S1", transport=transport, out=str(tmp / transport),
                                        free_ports=True, quiet=True))
            rtf = s.get("real_time_factor") or 0.0
            pp2 = ping_pong(transport, "quav_wire", args.exchanges)
            rate = max(r["rate"] for r in (pp, pp2) if r) if (pp or pp2) else float("nan")
            target = 10.0 if transport == "udp" else 5.0
            print(f"{transport}: paper mission 150 s in {s.get('wall_s')} s wall -> real-time factor {rtf:.1f}x "
                  f"(target >= {target:.0f}x: {'met' if rtf >= target else 'NOT met'}); completed={s.get('completed')}")
            print(f"{transport}: raw ping-pong {rate:,.0f} exchanges/s = {rate / 1000:.1f}x real time at 1 kHz; "
                  f"SITL / ping-pong = {rtf / (rate / 1000):.2f}")


if __name__ == "__main__":
    main()
