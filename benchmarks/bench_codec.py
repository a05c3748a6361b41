"""Hand-written against the library, side by side in one run: is each hand-written part worth keeping?

Run:  .venv/bin/python benchmarks/bench_codec.py [--n 4000] [--rounds 5] [--log FILE.mcap] [--log-s 30]

1. quav_wire's MAVLink codec against pymavlink (dialect common, MAVLink 2), for the six HIL messages
   (HEARTBEAT, HIL_ACTUATOR_CONTROLS, HIL_SENSOR, HIL_GPS, HIL_STATE_QUATERNION, ODOMETRY): µs per encode
   (plain values -> frame bytes: Encoder.<msg> against <msg>_encode(...).pack) and per parse (frame bytes
   -> record: FrameParser.feed against MAVLink.parse_buffer), frames checked byte-identical first.
2. The codec work of one lockstep step as the link does it, averaged over a 1000-step cycle: the plant
   encodes its datagram (HIL_SENSOR + ODOMETRY every step, HIL_STATE_QUATERNION every 5th, HIL_GPS every
   100th, the default sensor rates), the autopilot parses it and encodes HIL_ACTUATOR_CONTROLS, the
   plant parses that.
3. quav_telemetry's MCAP record scanner (reader._scan: chunks split with struct into per-channel
   (log_time, bytes) lists) against the mcap package's readers doing the same job (NonSeekingReader,
   and make_reader's indexed reader), on a realistic log: a full-rate offline S5 flight (paper
   profile, --log-s seconds) unless --log names one.

Every ratio is library time / hand-written time; the project keeps a hand-written part only where the
ratio on the path that matters (2 for the codec, 3 for the log reader) is at least 1.5. Timings are
the best of --rounds interleaved rounds, so a change of machine load hits both sides alike.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_wire import ac_args, hs_args, od_args  # noqa: E402

from quav_wire.codec import Encoder  # noqa: E402
from quav_wire.framing import FrameParser  # noqa: E402

KEEP_RATIO = 1.5


def gps_args(k: int) -> tuple:
    return (k * 1000, 3, 473977420 + k, 85455940 - k, 488000 + k, 100, 100, 150, 120, -80, 5, 31500, 10, 0, 0)


def hsq_args(k: int) -> tuple:
    return (k * 1000, (0.999, 0.01, 0.02, 0.03), 0.01, 0.02 + k * 1e-6, 0.03, 473977420, 85455940, 488000,
            120, -80, 5, 145, 145, 12, -7, -1001)


def hb_args(k: int) -> tuple:
    return (2, 12, 129, k & 0xFFFF, 4, 3)


# name, our Encoder method, pymavlink's encode method, argument maker
MESSAGES = [
    ("HEARTBEAT", "heartbeat", "heartbeat_encode", hb_args),
    ("HIL_ACTUATOR_CONTROLS", "hil_actuator_controls", "hil_actuator_controls_encode", ac_args),
    ("HIL_SENSOR", "hil_sensor", "hil_sensor_encode", hs_args),
    ("HIL_GPS", "hil_gps", "hil_gps_encode", gps_args),
    ("HIL_STATE_QUATERNION", "hil_state_quaternion", "hil_state_quaternion_encode", hsq_args),
    ("ODOMETRY", "odometry", "odometry_encode", od_args),
]


def interleaved(fns, rounds: int) -> list[float]:
    """Best wall time of each function over `rounds` rounds, each round running every function once."""
    best = [float("inf")] * len(fns)
    for _ in range(rounds):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            fn()
            best[i] = min(best[i], time.perf_counter() - t0)
    return best


def pymavlink_pair():
    from pymavlink.dialects.v20 import common as mavlink

    tx = mavlink.MAVLink(None, 1, 200)
    rx = mavlink.MAVLink(None, 1, 1)
    rx.robust_parsing = True
    return tx, rx


def message_bench(n: int, rounds: int) -> None:
    enc, parser = Encoder(1, 200), FrameParser()
    tx, rx = pymavlink_pair()
    print(f"1. codec per message, µs (best of {rounds} x {n}); ratio = pymavlink / quav_wire")
    print(f"   {'message':22s} {'enc ours':>8s} {'enc pym':>8s} {'ratio':>6s}   "
          f"{'parse ours':>10s} {'parse pym':>9s} {'ratio':>6s}")
    for name, ours_name, theirs_name, make in MESSAGES:
        ours, theirs, args = getattr(enc, ours_name), getattr(tx, theirs_name), make(7)
        tx.seq = enc.seq
        frame = ours(*args)
        if frame != theirs(*args).pack(tx):
            raise SystemExit(f"{name}: quav_wire and pymavlink frames differ")
        got, ref = parser.feed(frame), rx.parse_buffer(frame)
        if len(got) != 1 or len(ref) != 1 or got[0].msgid != ref[0].get_msgId():
            raise SystemExit(f"{name}: a parser did not return the one message")

        def enc_ours():
            for _ in range(n):
                ours(*args)

        def enc_pym():
            for _ in range(n):
                theirs(*args).pack(tx)

        def parse_ours():
            for _ in range(n):
                parser.feed(frame)

        def parse_pym():
            for _ in range(n):
                rx.parse_buffer(frame)

        eo, ep, po, pp = (t / n * 1e6 for t in interleaved([enc_ours, enc_pym, parse_ours, parse_pym], rounds))
        print(f"   {name:22s} {eo:8.2f} {ep:8.2f} {ep / eo:5.1f}x   {po:10.2f} {pp:9.2f} {pp / po:5.1f}x")


def step_bench(rounds: int, cycle: int = 1000) -> float:
    """µs of codec work per lockstep step, both libraries; returns the ratio."""
    steps = []
    for k in range(cycle):
        plant_msgs = [("hil_sensor", "hil_sensor_encode", hs_args(k)), ("odometry", "odometry_encode", od_args(k))]
        if k % 5 == 0:
            plant_msgs.append(("hil_state_quaternion", "hil_state_quaternion_encode", hsq_args(k)))
        if k % 100 == 0:
            plant_msgs.append(("hil_gps", "hil_gps_encode", gps_args(k)))
        steps.append((plant_msgs, ac_args(k)))

    p_enc, a_enc = Encoder(1, 200), Encoder(1, 1)
    p_parser, a_parser = FrameParser(), FrameParser()
    p_tx, a_rx = pymavlink_pair()
    a_tx, p_rx = pymavlink_pair()
    ours_plant = [[(getattr(p_enc, m), a) for m, _, a in msgs] for msgs, _ in steps]
    theirs_plant = [[(getattr(p_tx, m), a) for _, m, a in msgs] for msgs, _ in steps]
    replies = [ac for _, ac in steps]

    def ours():
        for msgs, ac in zip(ours_plant, replies):
            dgram = b"".join([f(*a) for f, a in msgs])
            if len(a_parser.feed(dgram)) != len(msgs):
                raise SystemExit("quav_wire: a frame was lost")
            p_parser.feed(a_enc.hil_actuator_controls(*ac))

    def theirs():
        for msgs, ac in zip(theirs_plant, replies):
            dgram = b"".join([f(*a).pack(p_tx) for f, a in msgs])
            if len(a_rx.parse_buffer(dgram)) != len(msgs):
                raise SystemExit("pymavlink: a frame was lost")
            p_rx.parse_buffer(a_tx.hil_actuator_controls_encode(*ac).pack(a_tx))

    to, tt = (t / cycle * 1e6 for t in interleaved([ours, theirs], rounds))
    ratio = tt / to
    print(f"2. codec work of one lockstep step (plant encode, autopilot parse + encode, plant parse), "
          f"mean over a {cycle}-step cycle:")
    print(f"   quav_wire {to:.1f} µs, pymavlink {tt:.1f} µs: {ratio:.1f}x -> "
          f"{'keep the hand-written codec' if ratio >= KEEP_RATIO else 'below 1.5x: use pymavlink'}")
    return ratio


def make_log(path: Path, seconds: float) -> None:
    cmd = [sys.executable, "-m", "gcs_tools.sitl_cli", "offline", "--scenario", "S5", "--profile", "paper",
           "--duration", f"{seconds:g}", "--out", str(path)]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)


def scanner_bench(path: Path, rounds: int) -> float:
    """Seconds to split a log into per-channel (log_time, bytes) lists; returns the ratio."""
    from mcap.reader import NonSeekingReader, make_reader

    from quav_telemetry.reader import _scan

    counts = {}

    def ours():
        st, problem = _scan(str(path), None)
        if problem:
            raise SystemExit(f"{path}: {problem}")
        counts["ours"] = sum(len(times) for times, _ in st.sinks.values())

    def with_reader(name, open_reader):
        def run():
            sinks: dict[int, tuple[list, list]] = {}
            with open(path, "rb") as f:
                for _schema, channel, message in open_reader(f).iter_messages():
                    sink = sinks.get(channel.id)
                    if sink is None:
                        sink = sinks[channel.id] = ([], [])
                    sink[0].append(message.log_time)
                    sink[1].append(message.data)
            counts[name] = sum(len(times) for times, _ in sinks.values())
        return run

    fns = [ours, with_reader("non_seeking", lambda f: NonSeekingReader(f, validate_crcs=True)),
           with_reader("indexed", make_reader)]
    t_ours, t_ns, t_ix = interleaved(fns, rounds)
    if len(set(counts.values())) != 1:
        raise SystemExit(f"the readers disagree on the message count: {counts}")
    n = counts["ours"]
    best_lib = min(t_ns, t_ix)
    ratio = best_lib / t_ours
    size = path.stat().st_size
    print(f"3. MCAP record scan of {path.name} ({size / 1e6:.1f} MB, {n} messages), best of {rounds}:")
    print(f"   quav_telemetry reader._scan   {t_ours:6.2f} s  ({n / t_ours / 1e3:5.0f}k msg/s)")
    print(f"   mcap NonSeekingReader         {t_ns:6.2f} s  ({n / t_ns / 1e3:5.0f}k msg/s)  {t_ns / t_ours:4.1f}x")
    print(f"   mcap make_reader (indexed)    {t_ix:6.2f} s  ({n / t_ix / 1e3:5.0f}k msg/s)  {t_ix / t_ours:4.1f}x")
    print(f"   against the faster library reader: {ratio:.1f}x -> "
          f"{'keep the hand-written scanner' if ratio >= KEEP_RATIO else 'below 1.5x: use the mcap reader'}")
    return ratio


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=4000, help="calls per timing of one message")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--log", type=Path, help="an MCAP log to scan (default: fly one offline)")
    ap.add_argument("--log-s", type=float, default=30.0, help="seconds of offline S5 flight for the log")
    args = ap.parse_args()
    message_bench(args.n, args.rounds)
    print()
    step_bench(args.rounds)
    print()
    with tempfile.TemporaryDirectory() as tmp:
        path = args.log
        if path is None:
            path = Path(tmp) / "offline_s5.mcap"
            make_log(path, args.log_s)
        scanner_bench(path, max(1, args.rounds // 2))


if __name__ == "__main__":
    main()
