"""Benchmark of quav_telemetry's write path, side by side with the alternatives, in one run.

    .venv/bin/python benchmarks/bench_telemetry.py [--quick]

Prints, all measured in this run on this machine:
  1. text formatting alone for a 20-float message: quav template (%.17G), a '%r' template,
     json.dumps of a dict;
  2. full writes into an mcap Writer (format + encode + add_message): LogWriter channel vs
     json.dumps + add_message vs '%r' template + add_message vs pre-encoded bytes (the floor);
  3. chunk size x compression: mean and worst write time (the write that fills a chunk
     compresses it inline), file size;
  4. a 1 ms control step writing 5 channels (85 floats);
  5. memory over a long run (resident memory sampled; tracemalloc peak over a shorter run);
  6. reading: read_log + series vs mcap's reader + json.loads per message.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import random
import shutil
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mcap.reader import make_reader  # noqa: E402
from mcap.writer import CompressionType, Writer  # noqa: E402

from quav_telemetry import LogWriter, read_log  # noqa: E402
from quav_telemetry.writer import _RawSink  # noqa: E402

KEYS = ["t", "x", "y", "z", "vx", "vy", "vz", "qw", "qx", "qy", "qz", "p", "q", "r",
        "thrust", "tx", "ty", "tz", "s", "sdot"]
SPEC = {k: "float" for k in KEYS}  # 20 floats


def rows(n: int, seed: int = 0) -> list[tuple]:
    """Full-precision, smoothly varying values, as a simulation produces them."""
    rng = random.Random(seed)
    out = []
    for i in range(n):
        t = i * 1e-3
        out.append(tuple([t] + [math.sin(0.1 * t * (j + 1)) * (j + 1) + rng.gauss(0, 1e-3) for j in range(19)]))
    return out


def interleaved(fns, repeats: int = 5) -> list[float]:
    """Best of `repeats` rounds, each round running every alternative once, so that a change of
    machine load hits all alternatives alike and the ratios stay meaningful."""
    best = [math.inf] * len(fns)
    for _ in range(repeats):
        for i, fn in enumerate(fns):
            best[i] = min(best[i], fn())
    return best


def rss() -> int:
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except OSError:
        return 0


def raw_writer(path: Path, compression=CompressionType.ZSTD, chunk_size=64 * 1024):
    f = open(path, "wb", buffering=0)
    w = Writer(_RawSink(f), chunk_size=chunk_size, compression=compression)
    w.start()
    sid = w.register_schema("bench", "jsonschema", b'{"type":"object","properties":{}}')
    cid = w.register_channel("/bench", "json", sid)
    return f, w, cid


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer messages (noisier)")
    args = ap.parse_args()
    n = 20_000 if args.quick else 100_000
    tmp = Path(tempfile.mkdtemp(prefix="bench_telemetry_"))
    data = rows(n)
    print(f"python {sys.version.split()[0]}, {n} messages of 20 floats per measurement; sections 1, 2, 6: "
          f"best of 5 interleaved rounds; load average at start {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs\n")
    try:
        # ---------------------------------------------------------------- 1. formatting only
        tmpl_g = "{" + ",".join(f'"{k}":%.17G' for k in KEYS) + "}"
        tmpl_r = "{" + ",".join(f'"{k}":%r' for k in KEYS) + "}"

        def fmt_quav():
            t0 = time.perf_counter()
            for r in data:
                s = tmpl_g % r
                if "N" in s and ("NAN" in s or "INF" in s):
                    raise AssertionError
                s.encode()
            return (time.perf_counter() - t0) / n * 1e6

        def fmt_repr():
            t0 = time.perf_counter()
            for r in data:
                (tmpl_r % r).encode()
            return (time.perf_counter() - t0) / n * 1e6

        def fmt_json():
            t0 = time.perf_counter()
            for r in data:
                json.dumps(dict(zip(KEYS, r))).encode()
            return (time.perf_counter() - t0) / n * 1e6

        f_q, f_r, f_j = interleaved([fmt_quav, fmt_repr, fmt_json])
        print("1. text only (us/message, 20 floats)")
        print(f"   quav template %.17G + NaN check + encode  {f_q:6.2f}")
        print(f"   '%r' template + encode                    {f_r:6.2f}   ratio vs quav {f_r / f_q:4.2f}x")
        print(f"   json.dumps(dict(zip(keys, values)))       {f_j:6.2f}   ratio vs quav {f_j / f_q:4.2f}x\n")

        # ---------------------------------------------------------------- 2. full write path
        def full_quav(**kw):
            log = LogWriter(tmp / "q.mcap", record_wall_time=False, **kw)
            w = log.channel("/bench", SPEC).write
            t0 = time.perf_counter()
            for r in data:
                w(r[0], r)
            dt = time.perf_counter() - t0
            log.close()
            return dt / n * 1e6

        def full_json():
            f, w, cid = raw_writer(tmp / "j.mcap")
            add = w.add_message
            t0 = time.perf_counter()
            for i, r in enumerate(data):
                ns = round(r[0] * 1e9)
                add(cid, ns, json.dumps(dict(zip(KEYS, r))).encode(), ns, i)
            dt = time.perf_counter() - t0
            w.finish()
            f.close()
            return dt / n * 1e6

        def full_repr():
            f, w, cid = raw_writer(tmp / "r.mcap")
            add = w.add_message
            t0 = time.perf_counter()
            for i, r in enumerate(data):
                ns = round(r[0] * 1e9)
                add(cid, ns, (tmpl_r % r).encode(), ns, i)
            dt = time.perf_counter() - t0
            w.finish()
            f.close()
            return dt / n * 1e6

        pre = [(tmpl_g % r).encode() for r in data]

        def full_floor():
            f, w, cid = raw_writer(tmp / "b.mcap")
            add = w.add_message
            t0 = time.perf_counter()
            for i, b in enumerate(pre):
                add(cid, i * 1_000_000, b, i * 1_000_000, i)
            dt = time.perf_counter() - t0
            w.finish()
            f.close()
            return dt / n * 1e6

        nan_rows = [tuple(float("nan") if j == 5 else v for j, v in enumerate(r)) for r in data[: n // 5]]

        def full_nan():
            log = LogWriter(tmp / "n.mcap", record_wall_time=False)
            w = log.channel("/bench", SPEC).write
            t0 = time.perf_counter()
            for r in nan_rows:
                w(r[0], r)
            dt = time.perf_counter() - t0
            log.close()
            return dt / len(nan_rows) * 1e6

        w_q, w_j, w_r, w_b, w_n, w_9, w_l = interleaved(
            [full_quav, full_json, full_repr, full_floor, full_nan,
             lambda: full_quav(digits=9), lambda: full_quav(thread_safe=True)])
        print("2. full write into MCAP (zstd, 64 KiB chunks), us/message")
        print(f"   LogWriter channel.write                   {w_q:6.2f}   ({1e6 / w_q / 1e3:5.0f}k msg/s)")
        print(f"   json.dumps + add_message                  {w_j:6.2f}   ratio vs quav {w_j / w_q:4.2f}x")
        print(f"   '%r' template + add_message               {w_r:6.2f}   ratio vs quav {w_r / w_q:4.2f}x")
        print(f"   pre-encoded bytes + add_message (floor)   {w_b:6.2f}   quav / floor {w_q / w_b:4.2f}x")
        print(f"   channel.write, 1 NaN per message (slow)   {w_n:6.2f}   ratio vs quav {w_n / w_q:4.2f}x")
        print(f"   channel.write, digits=9 (lossy)           {w_9:6.2f}   ratio vs quav {w_9 / w_q:4.2f}x")
        print(f"   channel.write, thread_safe=True           {w_l:6.2f}   ratio vs quav {w_l / w_q:4.2f}x\n")

        # ---------------------------------------------------------------- 3. chunks x compression
        print("3. chunk size x compression (LogWriter, 20 floats): mean / p99.9 / worst write, file size")
        for comp in ("zstd", "lz4", "none"):
            for cs in (64 * 1024, 256 * 1024, 1024 * 1024, 4 * 1024 * 1024):
                log = LogWriter(tmp / "c.mcap", compression=comp, chunk_size=cs, record_wall_time=False)
                w = log.channel("/bench", SPEC).write
                lat = []
                pc = time.perf_counter_ns
                t_all = time.perf_counter()
                for r in data:
                    a = pc()
                    w(r[0], r)
                    lat.append(pc() - a)
                t_all = time.perf_counter() - t_all
                log.close()
                lat.sort()
                size = os.path.getsize(tmp / "c.mcap")
                print(f"   {comp:4s} {cs // 1024:5d} KiB  mean {t_all / n * 1e6:5.2f} us  "
                      f"p99.9 {lat[int(0.999 * n)] / 1e3:7.1f} us  worst {lat[-1] / 1e3:7.1f} us  "
                      f"file {size / n:6.1f} B/msg ({size / 1e6:5.2f} MB)")
        print()

        # ---------------------------------------------------------------- 4. a control step
        steps = n // 5

        def control_step():
            log = LogWriter(tmp / "step.mcap", record_wall_time=False)
            c_ctl = log.channel("/autopilot/control", {"t": "float", "thrust": "float", "tau": 3, "omega": 4,
                                                       "mode": "str"}).write
            c_est = log.channel("/autopilot/estimate", {"pos": 3, "vel": 3, "q": 4, "rates": 3}).write
            c_ref = log.channel("/autopilot/reference", {"pos": 3, "vel": 3, "acc": 3, "yaw": "float",
                                                         "s": "float"}).write
            c_smc = log.channel("/autopilot/ismc", {"sigma": 6, "f_hat": 3, "int": 6}).write
            c_pl = log.channel("/plant/state", {"pos": 3, "vel": 3, "q": 4, "rates": 3, "omega": 4}).write
            t0 = time.perf_counter()
            for i in range(steps):
                r = data[i]
                t = r[0]
                v3, v4 = r[1:4], r[4:8]
                c_ctl(t, (t, r[14], v3, v4, "MISSION"))
                c_est(t, (v3, r[4:7], v4, r[11:14]))
                c_ref(t, (v3, v3, v3, r[8], r[18]))
                c_smc(t, (r[1:7], v3, r[7:13]))
                c_pl(t, (v3, r[4:7], v4, r[11:14], v4))
            dt = (time.perf_counter() - t0) / steps * 1e6
            log.close()
            return dt

        step_us = interleaved([control_step], 3)[0]
        print(f"4. one 1 ms control step writing 5 channels (85 values): {step_us:6.1f} us/step "
              f"({step_us / 10:4.1f}% of a 1 kHz step in real time)\n")

        # ---------------------------------------------------------------- 5. memory
        long_n = 10 * n
        log = LogWriter(tmp / "long.mcap", record_wall_time=False)
        w = log.channel("/bench", SPEC).write_ns
        samples = []
        for i in range(long_n):
            w(i * 1_000_000, data[i % n])
            if i % (long_n // 10) == 0:
                samples.append(rss())
        samples.append(rss())
        log.close()
        mb = [s / 1e6 for s in samples]
        size = os.path.getsize(tmp / "long.mcap")
        print(f"5. memory: {long_n} messages ({long_n * len(pre[0]) / 1e6:.0f} MB of JSON, file {size / 1e6:.1f} MB): "
              f"resident {mb[1]:.1f} -> {mb[-1]:.1f} MB (samples {', '.join(f'{m:.1f}' for m in mb[1:])})")
        tracemalloc.start()
        log = LogWriter(tmp / "traced.mcap", record_wall_time=False)
        w = log.channel("/bench", SPEC).write
        for r in data[: n // 2]:
            w(r[0], r)
        cur, peak = tracemalloc.get_traced_memory()
        log.close()
        tracemalloc.stop()
        print(f"   tracemalloc over {n // 2} messages: current {cur / 1e3:.0f} kB, peak {peak / 1e3:.0f} kB\n")

        # ---------------------------------------------------------------- 6. reading
        path = tmp / "q.mcap"
        full_quav()

        def read_quav():
            t0 = time.perf_counter()
            d = read_log(path)
            s = d.series("/bench")
            assert s["t"].shape == (n,)
            return n / (time.perf_counter() - t0)

        def read_mcap():
            t0 = time.perf_counter()
            with open(path, "rb") as f:
                m = [json.loads(msg.data) for _s, _c, msg in make_reader(f).iter_messages()]
            assert len(m) == n
            return n / (time.perf_counter() - t0)

        r_q, r_m = interleaved([read_quav, read_mcap], 3)
        print("6. reading (msgs/s)")
        print(f"   read_log + series (numpy columns)         {r_q / 1e3:6.0f}k")
        print(f"   mcap make_reader + json.loads each        {r_m / 1e3:6.0f}k   quav / mcap {r_q / r_m:4.2f}x")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
