"""The plant's per-step cost in lockstep, as ratios to a bare Plant.step.

1. In process (no I/O): HilLink.feed(reply) + advance() (= Plant.step) + sample() per step.
2. Two processes over UDP: `quav-plant --speed 0` against a minimal echo autopilot; the plant's
   STATS line reports step_us (reply arrived -> next sample built; the plant's work), send_us (the
   one sendto, which on loopback also pays for waking the peer) and log_us (logging, done after
   sending while the autopilot computes).
Numbers on this project's shared 2-vCPU machines move by ±30 %: read the ratios.
"""
from __future__ import annotations

import json
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from quav_sitl_plant.dynamics import Plant  # noqa: E402
from quav_sitl_plant.hil import HilLink  # noqa: E402
from quav_sitl_plant.vehicle import load_vehicle  # noqa: E402
from quav_wire import Encoder, FrameParser  # noqa: E402
from quav_wire.codec import MSG_ID_HIL_SENSOR  # noqa: E402
from quav_wire.transport import free_port  # noqa: E402

N = 5000


def in_process() -> dict[str, float]:
    v = load_vehicle()
    plant = Plant(v, 0.001, position=(0.0, 0.0, -2.0))
    link = HilLink(plant)
    ap = Encoder(1, 1)
    u = v.hover_omega / v.omega_max
    replies = [ap.hil_actuator_controls(k * 1000, [u] * 4, 132, 1) for k in range(N)]
    pc = time.perf_counter
    parts = {"feed": [], "advance": [], "sample": []}
    for k, r in enumerate(replies):
        t0 = pc()
        link.feed(r, None, k * 1000)
        t1 = pc()
        link.advance()
        t2 = pc()
        link.sample()
        t3 = pc()
        parts["feed"].append(t1 - t0)
        parts["advance"].append(t2 - t1)
        parts["sample"].append(t3 - t2)
    bare = Plant(v, 0.001, position=(0.0, 0.0, -2.0))
    cmd = (v.hover_omega,) * 4
    step = []
    for _ in range(N):
        t0 = pc()
        bare.step(cmd)
        step.append(pc() - t0)
    out = {k: statistics.median(x) * 1e6 for k, x in parts.items()}
    out["total"] = sum(out.values())
    out["bare_step"] = statistics.median(step) * 1e6
    return out


def two_processes(log_path: Path, steps: int = 5000) -> dict:
    port = free_port("udp")
    exe = Path(sys.executable).with_name("quav-plant")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "quav_sitl_plant.cli"]
    proc = subprocess.Popen(cmd + ["--port", str(port), "--speed", "0", "--duration", str(steps / 1000),
                                   "--out", str(log_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        sock.settimeout(0.1)
        enc, parser = Encoder(1, 1), FrameParser()
        u = 225.68 / 1000.0
        t_first = None
        while True:
            try:
                data = sock.recv(65536)
            except socket.timeout:
                if t_first is None:
                    sock.sendto(enc.heartbeat(2, 12, 0, 0, 3), ("127.0.0.1", port))
                    continue
                break
            if t_first is None:
                t_first = time.perf_counter()
            for f in parser.feed(data):
                if f.msgid == MSG_ID_HIL_SENSOR:
                    sock.sendto(enc.hil_actuator_controls(f.msg.time_usec, [u] * 4, 132, 1),
                                ("127.0.0.1", port))
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.terminate()
            proc.wait(5)
        sock.close()
    line = [ln for ln in out.splitlines() if ln.startswith("PLANT STATS ")][-1]
    return json.loads(line[len("PLANT STATS "):])


def main() -> None:
    ip = in_process()
    print("in process, median us per lockstep step: " + ", ".join(f"{k} {v:.1f}" for k, v in ip.items()))
    print(f"  ratio plant work / bare Plant.step = {ip['total'] / ip['bare_step']:.2f}")
    with tempfile.TemporaryDirectory() as tmp:
        st = two_processes(Path(tmp) / "plant.mcap")   # truth logged at 1 kHz, as by default
    print(f"two processes over UDP, {st['steps']} steps: exchanges/s = {st['steps'] / st['wall_s']:.0f} "
          f"(real-time factor {st['real_time_factor']})")
    for key in ("step_us", "send_us", "log_us"):
        s = st[key]
        print(f"  {key:8s} p50 {s['p50']:6.1f}  mean {s['mean']:6.1f}  p99 {s['p99']:7.1f}  max {s['max']:8.1f}")
    print(f"  ratio step_us p50 / bare Plant.step = {st['step_us']['p50'] / ip['bare_step']:.2f}")


if __name__ == "__main__":
    main()
