"""The wire's cost between two processes: lockstep ping-pong on loopback (the codec alone: bench_codec.py).

Run:  .venv/bin/python benchmarks/bench_wire.py [--rounds 3] [--exchanges 5000]
          [--zenoh-exchanges 3000] [--transports udp,zenoh,zenoh-ll] [--no-zenoh]
      (QUAV_WIRE_BENCH_SPIN_US=<µs> makes both UDP ends busy-poll that long before sleeping)

Two-process ping-pong on loopback, the plant's lockstep pattern: this process (plant) sends
HIL_SENSOR+ODOMETRY in one datagram, a child process (autopilot) answers HIL_ACTUATOR_CONTROLS.
Modes: "raw" (pre-built bytes, no codec: the transport floor), "quav_wire" (encode and parse on
both sides), "pymavlink" (same with pymavlink). Over UDP (the autopilot replies to the source,
PX4 -u style) and Zenoh (peer, multicast off, tcp/127.0.0.1:<free port>; "zenoh" = plain
transport, "zenoh-ll" = zenoh's LowLatency transport, ZenohLink's default). Bounded count; the
child exits on a STOP message, or by itself after 5 s without traffic; it is waited for.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
try:
    import quav_wire  # noqa: F401
except ImportError:  # editable install predating quav_wire
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from quav_wire.codec import Encoder  # noqa: E402
from quav_wire.framing import FrameParser  # noqa: E402
from quav_wire.transport import UdpLink, ZenohLink, free_port  # noqa: E402

HELLO, STOP = b"HELLO", b"STOP"
COV = tuple(0.01 * (k + 1) for k in range(21))


def hs_args(k: int) -> tuple:
    x = k * 1e-3
    return (k * 1000, 0.01 + x, -0.02, -9.81 + x, 0.001, -0.002 + x, 0.003, 0.21, 0.01, 0.43,
            1013.25 - x, 0.0, 12.5 + x, 20.0, 0x1FFF, 0)


def od_args(k: int) -> tuple:
    x = k * 1e-3
    return (k * 1000, 1, 8, 1.0 + x, 2.0, -3.0 - x, (0.999, 0.01, 0.02, 0.03), 0.1, 0.2 + x, -0.3,
            0.01, 0.02, 0.03 + x, COV, COV, 0, 6, 100)


def ac_args(k: int) -> tuple:
    u = 0.5 + 1e-5 * (k % 100)
    return (k * 1000, (u, u, u, u) + (0.0,) * 12, 129, 1)


# --------------------------------------------------------------------------------------------
# two-process ping-pong
# --------------------------------------------------------------------------------------------


SPIN_S = float(os.environ.get("QUAV_WIRE_BENCH_SPIN_US", "0")) * 1e-6


def open_link(transport: str, role: str, where: str):
    if transport == "udp":
        host, port = where.rsplit(":", 1)
        if role == "autopilot":                               # replies to the source (PX4 -u)
            return UdpLink((host, int(port)), spin_s=SPIN_S)
        return UdpLink(("127.0.0.1", 0), remote=(host, int(port)), spin_s=SPIN_S)
    return ZenohLink(1, role, where, listen=(role == "plant"),
                     low_latency=(transport == "zenoh-ll"))   # "zenoh" = the plain transport


def child_main(transport: str, mode: str, where: str) -> int:
    """The autopilot side: answer every sensor datagram with one actuator frame."""
    link = open_link(transport, "autopilot", where)
    try:
        if mode == "pymavlink":
            from pymavlink.dialects.v20 import common as mavlink
            mav = mavlink.MAVLink(None, 1, 1)
            mav.robust_parsing = True
        enc, parser = Encoder(1, 1), FrameParser()
        reply_len = len(enc.hil_actuator_controls(*ac_args(1)))
        while True:
            data = link.recv(5.0)
            if data is None:
                return 2                      # the plant went away: stop by ourselves
            if data == STOP:
                return 0
            if data == HELLO:
                link.send(HELLO)
                continue
            if mode == "raw":
                link.send(data[:reply_len])   # same size as the real reply; proves lockstep
            elif mode == "quav_wire":
                frames = parser.feed(data)
                t = frames[0].msg.time_usec
                link.send(enc.hil_actuator_controls(*ac_args(t // 1000)))
            else:
                msgs = mav.parse_buffer(data)
                t = msgs[0].time_usec
                a = ac_args(t // 1000)
                link.send(mav.hil_actuator_controls_encode(*a).pack(mav))
    finally:
        link.close()


def ping_pong(transport: str, mode: str, n: int) -> dict | None:
    """One run: n lockstep exchanges with a fresh child. Returns rate and per-exchange stats."""
    if transport == "udp":
        where = f"127.0.0.1:{free_port('udp')}"
    else:
        where = f"tcp/127.0.0.1:{free_port('tcp')}"
    link = open_link(transport, "plant", where) if transport != "udp" else None
    child = subprocess.Popen([sys.executable, os.path.abspath(__file__), "--child", transport,
                              mode, where])
    try:
        if link is None:
            link = open_link(transport, "plant", where)
        # free-wheeling phase: poke until the autopilot answers
        deadline = time.monotonic() + 20.0
        while True:
            link.send(HELLO)
            r = link.recv(0.05)
            if r == HELLO:
                break
            if time.monotonic() > deadline or child.poll() is not None:
                print(f"   {transport}/{mode}: the child did not come up")
                return None
        while link.recv(0.02) is not None:  # drain extra HELLO replies
            pass
        enc, parser = Encoder(1, 200), FrameParser()
        if mode == "pymavlink":
            from pymavlink.dialects.v20 import common as mavlink
            mav = mavlink.MAVLink(None, 1, 200)
            mav.robust_parsing = True
        if mode == "raw":  # pre-built, distinct datagrams; the child echoes a reply-sized head
            raw = [enc.hil_sensor(*hs_args(k)) + enc.odometry(*od_args(k)) for k in range(n + 1)]
        per = [0.0] * n
        clock = time.perf_counter
        send, recv = link.send, link.recv
        t0 = clock()
        for k in range(1, n + 1):
            ts = clock()
            if mode == "raw":
                d = raw[k]
                send(d)
                r = recv(1.0)
                ok = r is not None and r == d[:len(r)]
            elif mode == "quav_wire":
                send(enc.hil_sensor(*hs_args(k)) + enc.odometry(*od_args(k)))
                r = recv(1.0)
                ok = r is not None and parser.feed(r)[0].msg.time_usec == k * 1000
            else:
                send(mav.hil_sensor_encode(*hs_args(k)).pack(mav) +
                     mav.odometry_encode(*od_args(k)).pack(mav))
                r = recv(1.0)
                ok = r is not None and mav.parse_buffer(r)[0].time_usec == k * 1000
            per[k - 1] = clock() - ts
            if not ok:
                print(f"   {transport}/{mode}: lockstep broken at exchange {k}")
                return None
        dt = clock() - t0
        send(STOP)
        per.sort()
        return {"rate": n / dt, "median_us": per[n // 2] * 1e6, "p99_us": per[int(n * 0.99)] * 1e6}
    finally:
        try:
            child.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()
        if link is not None:
            link.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--exchanges", type=int, default=5000, help="UDP exchanges per run")
    ap.add_argument("--zenoh-exchanges", type=int, default=3000, help="Zenoh exchanges per run")
    ap.add_argument("--rounds", type=int, default=3,
                    help="runs per configuration, interleaved (the machine is noisy)")
    ap.add_argument("--no-zenoh", action="store_true")
    ap.add_argument("--transports", default="udp,zenoh,zenoh-ll",
                    help="comma-separated subset of udp,zenoh,zenoh-ll")
    ap.add_argument("--child", nargs=3, metavar=("TRANSPORT", "MODE", "WHERE"),
                    help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        sys.exit(child_main(*args.child))

    wanted = {t.strip() for t in args.transports.split(",")}
    if args.no_zenoh:
        wanted -= {"zenoh", "zenoh-ll"}
    configs = []
    if "udp" in wanted:
        configs += [("udp", m, args.exchanges) for m in ("raw", "quav_wire", "pymavlink")]
    if "zenoh" in wanted:
        configs += [("zenoh", m, args.zenoh_exchanges) for m in ("raw", "quav_wire", "pymavlink")]
    if "zenoh-ll" in wanted:
        configs += [("zenoh-ll", m, args.zenoh_exchanges) for m in ("raw", "quav_wire")]
    print("two-process lockstep ping-pong: HIL_SENSOR+ODOMETRY -> HIL_ACTUATOR_CONTROLS")
    print(f"   {args.rounds} interleaved runs per configuration ({args.exchanges} UDP / "
          f"{args.zenoh_exchanges} Zenoh exchanges each; pymavlink runs half as many)")
    results: dict[tuple[str, str], list[dict]] = {(t, m): [] for t, m, _ in configs}
    for _ in range(args.rounds):
        for transport, mode, n in configs:
            res = ping_pong(transport, mode, n if mode != "pymavlink" else max(500, n // 2))
            if res is not None:
                results[(transport, mode)].append(res)
    print(f"   {'transport/mode':20s} {'exch/s best':>11s} {'median':>8s} {'worst':>8s}   "
          f"{'µs/exch p50':>11s} {'p99':>7s}   RTF ceiling (median run)")
    medians: dict[tuple[str, str], float] = {}
    for key, runs in results.items():
        if not runs:
            print(f"   {key[0] + '/' + key[1]:20s} (no successful run)")
            continue
        rates = sorted(r["rate"] for r in runs)
        mid = sorted(runs, key=lambda r: r["rate"])[len(runs) // 2]
        p50 = sorted(r["median_us"] for r in runs)[len(runs) // 2]
        medians[key] = p50
        print(f"   {key[0] + '/' + key[1]:20s} {rates[-1]:11.0f} {mid['rate']:8.0f} {rates[0]:8.0f}   "
              f"{p50:11.1f} {mid['p99_us']:7.0f}   {mid['rate'] / 1000:.1f}x")
    for transport in ("udp", "zenoh", "zenoh-ll"):
        raw, wire, pym = (medians.get((transport, m)) for m in ("raw", "quav_wire", "pymavlink"))
        if raw is not None and wire is not None:
            line = f"   {transport}: median exchange, quav_wire {wire - raw:+.1f} µs over raw bytes"
            if pym is not None:
                line += f", pymavlink {pym - raw:+.1f} µs"
            print(line)
    print("   RTF at 1 kHz ~= 1000 / (µs per exchange + control µs + plant step µs)")


if __name__ == "__main__":
    main()
