"""What MAVLink 2 signing costs on the vehicle's GCS link, side by side in one run.

Run:  .venv/bin/python benchmarks/bench_signing.py [--n 3000] [--rounds 5]

1. Receive: µs per GCS message through GcsEndpoint._decode (split, check, pymavlink decode), unsigned
   frames with no key against signed frames verified with the key (SHA-256 and the replay check), for a
   mix of what ground stations send (HEARTBEAT, COMMAND_LONG, MISSION_ITEM_INT, PARAM_SET).
2. Send: µs per vehicle message, GcsLink.encode (pymavlink pack) against encode + LinkSigning.sign, for
   one simulated second of the vehicle's telemetry (GcsLink.tick at 250 Hz); and what signing adds per
   simulated second of that telemetry (the GCS side runs between lockstep steps).
3. Signing off: the endpoint with a key-less LinkSigning (what quav-autopilot builds without
   --signing-key) against the endpoint of the commit before signing (`git show <rev>:...`), on the calls
   the runner makes every 4 ms of simulated time (receive on an empty socket) and per datagram (_decode,
   send to one route). The per-step lockstep path (runner.run_lockstep -> Autopilot.on_hil) has no
   signing code at all; the GCS side is served at 250 Hz.

Timings are the best chunk of 50 messages over --rounds interleaved passes (on and off alternate chunk by
chunk), so a burst of machine load spoils a chunk, not the comparison.
"""
from __future__ import annotations

import argparse
import importlib.util
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from quav_autopilot.app import Autopilot  # noqa: E402
from quav_autopilot.config import autopilot_config  # noqa: E402
from quav_autopilot.control.config import controller_config  # noqa: E402
from quav_autopilot.estimation.state import VehicleState  # noqa: E402
from quav_autopilot.gcs_endpoint import GcsEndpoint  # noqa: E402
from quav_autopilot.link.gcs import GcsLink  # noqa: E402
from quav_wire import signing as sg  # noqa: E402

KEY = bytes(range(32))
BEFORE_SIGNING = "a0d13a4"          # main before the signing branch
CHUNK = 50                          # messages per timed chunk; the best chunk is kept


def gcs_messages(mav: mavlink.MAVLink, n: int) -> list:
    """n messages a ground station sends (a repeating mix)."""
    mix = [lambda i: mav.heartbeat_encode(6, 8, 0, 0, 4),
           lambda i: mav.command_long_encode(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0),
           lambda i: mav.mission_item_int_encode(1, 1, i % 10, 1, 16, 0, 1, 0, 0, 0, 0, 473977420, 85455940, 10.0),
           lambda i: mav.param_set_encode(1, 1, b"ISMC_ATT_K1_R", 150.0, 9)]
    return [mix[i % len(mix)](i) for i in range(n)]


def packed(msgs: list, key: bytes | None) -> list[bytes]:
    mav = mavlink.MAVLink(None, 255, 190)
    if key is not None:
        mav.signing.secret_key, mav.signing.sign_outgoing = key, True
        mav.signing.timestamp = sg.timestamp_of_unix(time.time())
    out = []
    for m in msgs:
        out.append(m.pack(mav))
        mav.seq = (mav.seq + 1) % 256
    return out


def time_decode(ep: GcsEndpoint, datagrams: list[bytes], key: bytes | None) -> float:
    """µs per datagram (one message each) through ep._decode; a fresh signing state per round."""
    ep.signing = sg.LinkSigning(key, crc_extras=sg.crc_extras())
    t0 = time.perf_counter()
    for d in datagrams:
        ep._decode(d)
    dt = time.perf_counter() - t0
    if key is not None:
        assert ep.signing.accepted == len(datagrams), ep.signing.stats
    return dt / len(datagrams) * 1e6


def time_check(frames: list, key: bytes) -> float:
    """µs per LinkSigning.check alone (signature and replay check of one parsed frame)."""
    sig = sg.LinkSigning(key)
    t0 = time.perf_counter()
    for f in frames:
        sig.check(f.raw, f.msgid, f.sysid, f.compid, f.version)
    dt = time.perf_counter() - t0
    assert sig.accepted == len(frames), sig.stats
    return dt / len(frames) * 1e6


def vehicle_second() -> tuple[GcsLink, list]:
    """One simulated second of the vehicle's telemetry (GcsLink.tick at 250 Hz)."""
    ap = Autopilot(autopilot_config(), controller_config())
    link = GcsLink(ap.vehicle, params=ap.param_service)
    state = VehicleState(0.0, (0.0, 0.0, -2.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    ap.vehicle.publish_state(state)
    out: list = []
    for k in range(1, 251):
        out += link.tick(k * 0.004)
    return link, out


def time_encode(link: GcsLink, msgs: list, signing: sg.LinkSigning | None) -> float:
    encode = link.encode
    t0 = time.perf_counter()
    if signing is None:
        for m in msgs:
            encode(m)
    else:
        sign = signing.sign
        for m in msgs:
            sign(encode(m))
    return (time.perf_counter() - t0) / len(msgs) * 1e6


def old_endpoint_class():
    """GcsEndpoint as it was before signing (from git), or None when git cannot give it."""
    try:
        src = subprocess.run(["git", "show", f"{BEFORE_SIGNING}:quav_autopilot/gcs_endpoint.py"], cwd=ROOT,
                             capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    path = Path(tempfile.mkdtemp()) / "gcs_endpoint_before.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location("gcs_endpoint_before", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.GcsEndpoint


def time_off_path(ep, datagram: bytes, frame: bytes, n: int) -> tuple[float, float, float]:
    """µs per receive(now) on an empty socket, per _decode of one datagram, per send to one route."""
    t0 = time.perf_counter()
    for k in range(n):
        ep.receive(k * 0.004)
    t1 = time.perf_counter()
    for _ in range(n):
        ep._decode(datagram)
    t2 = time.perf_counter()
    for _ in range(n):
        ep.send(frame)
    t3 = time.perf_counter()
    return ((t1 - t0) / n * 1e6, (t2 - t1) / n * 1e6, (t3 - t2) / n * 1e6)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=3000, help="messages per timing (default 3000)")
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds; the best is kept (default 5)")
    args = ap.parse_args(argv)

    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.setblocking(False)
    ep = GcsEndpoint(0, [("127.0.0.1", sink.getsockname()[1])], own_sysid=1)
    msgs = gcs_messages(mavlink.MAVLink(None, 255, 190), args.n)
    plain, signed = packed(msgs, None), packed(msgs, KEY)
    frames = [f for d in signed for f in ep.frames.feed(d)]
    best_rx = {"off": 1e9, "on": 1e9, "check": 1e9}
    for _ in range(args.rounds):
        for i in range(0, args.n, CHUNK):       # short interleaved chunks: a load burst hits one chunk
            best_rx["off"] = min(best_rx["off"], time_decode(ep, plain[i:i + CHUNK], None))
            best_rx["on"] = min(best_rx["on"], time_decode(ep, signed[i:i + CHUNK], KEY))
            best_rx["check"] = min(best_rx["check"], time_check(frames[i:i + CHUNK], KEY))

    link, second = vehicle_second()
    best_tx = {"off": 1e9, "on": 1e9}
    signer = sg.LinkSigning(KEY, crc_extras=sg.crc_extras(), epoch=sg.timestamp_of_unix(time.time()))
    for _ in range(args.rounds * max(1, args.n // len(second))):
        for i in range(0, len(second), CHUNK):
            best_tx["off"] = min(best_tx["off"], time_encode(link, second[i:i + CHUNK], None))
            best_tx["on"] = min(best_tx["on"], time_encode(link, second[i:i + CHUNK], signer))

    print(f"signing cost per GCS message (best chunk of {CHUNK} over {args.rounds} passes of {args.n}; "
          f"SHA-256 of key + frame, as the spec defines)")
    print(f"  receive  decode, unsigned, no key      {best_rx['off']:7.2f} us")
    print(f"           decode + verify, signed       {best_rx['on']:7.2f} us   x{best_rx['on'] / best_rx['off']:.2f}"
          f"  (+{best_rx['on'] - best_rx['off']:.2f} us)")
    print(f"           of which LinkSigning.check    {best_rx['check']:7.2f} us")
    print(f"  send     encode (pymavlink pack)       {best_tx['off']:7.2f} us")
    print(f"           encode + sign                 {best_tx['on']:7.2f} us   x{best_tx['on'] / best_tx['off']:.2f}"
          f"  (+{best_tx['on'] - best_tx['off']:.2f} us)")
    extra_ms = (best_tx["on"] - best_tx["off"]) * len(second) / 1000
    print(f"  telemetry: {len(second)} messages per simulated second; signing them adds {extra_ms:.2f} ms of "
          f"wall time per simulated second")

    Old = old_endpoint_class()
    if Old is None:
        print("signing off: the endpoint before signing is not available from git here; skipped")
    else:
        old = Old(0, [("127.0.0.1", sink.getsockname()[1])], own_sysid=1)
        new = GcsEndpoint(0, [("127.0.0.1", sink.getsockname()[1])], own_sysid=1,
                          signing=sg.LinkSigning(None, crc_extras=sg.crc_extras()))
        frame = link.encode(second[0])
        best = {"old": [1e9] * 3, "new": [1e9] * 3}
        for _ in range(args.rounds * max(1, args.n // CHUNK)):
            for name, e in (("old", old), ("new", new)):
                best[name] = [min(a, b) for a, b in zip(best[name], time_off_path(e, plain[1], frame, CHUNK))]
            while True:                       # keep the sink from filling up
                try:
                    sink.recv(65536)
                except OSError:
                    break
        print(f"signing off (no key): the endpoint before signing ({BEFORE_SIGNING}) against now, us per call")
        for i, what in enumerate(("receive(now), empty socket (every 4 ms)", "_decode, one datagram",
                                  "send, one route")):
            o, n_ = best["old"][i], best["new"][i]
            print(f"  {what:42s} {o:7.3f}  {n_:7.3f}   x{n_ / o:.2f}")
        old.close()
        new.close()
    ep.close()
    sink.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
