"""The autopilot's HIL receive path in-process, CPU time per lockstep sample (.venv/bin/python
benchmarks/bench_on_hil.py): `Autopilot.on_hil` on the datagram the plant sends each step (HIL_SENSOR +
HIL_STATE_QUATERNION, HIL_GPS every 10th), disarmed, and the same with the parser decoding every frame
as well (the double decode on_hil had before each frame was decoded once), side by side in one run.
CPU time (time.process_time), best of 5: the machine's other load does not count.
"""
from __future__ import annotations

import time

from quav_autopilot.app import Autopilot
from quav_autopilot.config import autopilot_config
from quav_autopilot.control.config import controller_config
from quav_wire import Encoder, FrameParser

N = 20000


def datagrams(n: int) -> list[bytes]:
    enc = Encoder(1, 200)
    out = []
    for k in range(1, n + 1):
        t = k * 1000
        d = enc.hil_sensor(t, 0.0, 0.0, -9.81, 0.0, 0.0, 0.0, 0.2, 0.0, 0.4, 1013.0, 0.0, 0.0, 25.0, 0x1FFF, 0)
        d += enc.hil_state_quaternion(t, (1.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0, 473977420, 85455940, 488000,
                                      0, 0, 0, 0, 0, 0, 0, 0)
        if k % 10 == 0:
            d += enc.hil_gps(t, 3, 473977420, 85455940, 488000, 50, 50, 0, 0, 0, 0, 65535, 12)
        out.append(d)
    return out


def per_sample_us(data: list[bytes], parser_decodes: bool) -> float:
    best = float("inf")
    for _ in range(5):
        ap = Autopilot(autopilot_config(), controller_config())
        if parser_decodes:
            ap.parser = FrameParser(decode=True)
        t0 = time.process_time()
        for d in data:
            ap.on_hil(d)
        best = min(best, (time.process_time() - t0) / len(data) * 1e6)
    return best


def main() -> None:
    data = datagrams(N)
    once, twice = per_sample_us(data, False), per_sample_us(data, True)
    print(f"on_hil, each frame decoded once : {once:.2f} us CPU per sample")
    print(f"on_hil, parser decoding as well : {twice:.2f} us CPU per sample (x{twice / once:.2f})")


if __name__ == "__main__":
    main()
