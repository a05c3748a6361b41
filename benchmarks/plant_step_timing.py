"""Microseconds per Plant.step (pure CPython), for the 1 kHz in-process loop's budget (≲ 15 µs).

Run:  .venv/bin/python benchmarks/plant_step_timing.py
Prints the best of several repeats for each configuration, in flight (ground contact not engaged).
"""
from __future__ import annotations

import time

from quav_sitl_plant.dynamics import Plant
from quav_sitl_plant.vehicle import load_vehicle
from quav_sitl_plant.wrench import ExternalWrench


def per_step_us(plant: Plant, cmd, n: int = 20000, repeats: int = 5) -> float:
    step = plant.step
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            step(cmd)
        best = min(best, time.perf_counter() - t0)
    return best / n * 1e6


def main() -> None:
    v = load_vehicle()
    w = v.hover_omega
    cmd = (w * 1.0001, w * 0.9999, w * 1.00005, w)   # near hover, slowly turning: stays airborne
    cases = [
        ("rk4, no lag", v, "rk4", None),
        ("rk4, no lag, S4 wrench (tau_e)", v, "rk4", ExternalWrench.paper_s4()),
        ("rk4, motor lag 20 ms", v.replaced(motor_tau=0.02), "rk4", None),
        ("euler, no lag", v, "euler", None),
    ]
    for label, veh, integ, wrench in cases:
        plant = Plant(veh, integrator=integ, position=(0.0, 0.0, -1000.0), ground=False, wrench=wrench,
                      rotor_speeds=cmd, body_rates=(0.01, -0.02, 0.03))
        us = per_step_us(plant, cmd)
        print(f"{label:34s} {us:6.2f} µs/step   ({1000.0 / us:6.1f}x real time at 1 kHz, plant alone)")
    plant = Plant(v, position=(0.0, 0.0, -1000.0), ground=False)
    n = 200000
    t0 = time.perf_counter()
    for _ in range(n):
        plant.state
        plant.rotor_speeds
    print(f"{'read state + rotor_speeds':34s} {(time.perf_counter() - t0) / n * 1e6:6.2f} µs")


if __name__ == "__main__":
    main()
