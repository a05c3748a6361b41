"""Flight-core speed, measured side by side in one run (run: .venv/bin/python benchmarks/bench_flight_core.py).

Prints µs per control step (outer + filter + inner + estimator + mixer), per plant step (RK4), per mission
sample, the plain-float inner law against the same law written with numpy 3-vectors, and the real-time
factor of the whole 150 s offline S5 run (target >= 20x).
"""
from __future__ import annotations

import math
import time

import numpy as np

from gcs_tools.offline import build_run, fly
from quav_autopilot.control.cascade import FlightController
from quav_autopilot.control.euler_model import body_rates
from quav_autopilot.control.ismc import InnerISMC
from quav_autopilot.estimation.state import VehicleState
from quav_sitl_plant.dynamics import Plant


def best_us(fn, n: int, repeat: int = 5) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn(n)
        best = min(best, (time.perf_counter() - t0) / n * 1e6)
    return best


class NumpyInner:
    """The inner law of InnerISMC with numpy 3-vectors and 3x3 matrices (the reference for the ratio)."""

    def __init__(self, gains, inertia, dt):
        self.l1, self.l2 = np.array(gains.lambda1), np.array(gains.lambda2)
        self.k1, self.k2 = np.array(gains.k1), np.array(gains.k2)
        self.I = np.diag(inertia)
        self.dt, self.integral = dt, np.zeros(3)

    def update(self, eta, eta_dot, eta_d, eta_dot_d, eta_dd_d):
        phi, th = eta[0], eta[1]
        sp, cp, st, ct = math.sin(phi), math.cos(phi), math.sin(th), math.cos(th)
        Q = np.array([[1, 0, -st], [0, cp, ct * sp], [0, -sp, ct * cp]])
        dp, dt_ = eta_dot[0], eta_dot[1]
        Qd = np.array([[0, 0, -ct * dt_], [0, -sp * dp, -st * sp * dt_ + ct * cp * dp],
                       [0, -cp * dp, -st * cp * dt_ - ct * sp * dp]])
        e = np.asarray(eta) - eta_d
        ed = np.asarray(eta_dot) - eta_dot_d
        self.integral += e * self.dt
        s = ed + self.k1 * e + self.k2 * self.integral
        nu = np.asarray(eta_dd_d) - self.k2 * e - self.k1 * ed - self.l1 * np.tanh(s) - self.l2 * s
        w = Q @ eta_dot
        return self.I @ (Q @ nu + Qd @ eta_dot) + np.cross(w, self.I @ w)


def main() -> None:
    run = build_run("S5")
    cfg = run.controller_cfg
    ctrl = FlightController(cfg)
    ref = run.mission.sample(10.0)
    s = VehicleState(10.0, (0.30, 0.95, -2.2), (0.1, 0.2, -0.1), (0.999, 0.01, -0.02, 0.03), (0.01, 0.02, 0.03))

    def control(n):
        step = ctrl.step
        for _ in range(n):
            step(s, ref)

    plant = Plant(run.vehicle, 1e-3, position=(0.0, 0.0, -50.0), wrench=run.scenario.wrench, ground=False)
    w = (226.0, 225.0, 226.0, 225.0)

    def plant_step(n):
        step = plant.step
        for _ in range(n):
            step(w)

    mission = run.mission

    def sample(n):
        f = mission.sample
        for k in range(n):
            f(k * 1e-3)

    inner = InnerISMC(cfg.inner, cfg.inertia, 1e-3)
    ninner = NumpyInner(cfg.inner, cfg.inertia, 1e-3)
    eta, eta_dot = (0.02, -0.03, 0.5), (0.01, 0.02, 0.03)
    omega = body_rates(eta[0], eta[1], *eta_dot)
    args = (eta, eta_dot, (0.021, -0.029, 0.5), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert np.allclose(ninner.update(*args), inner.update(eta, eta_dot, omega, *args[2:], (0.0, 0.0, 0.0)),
                       rtol=1e-9, atol=1e-12)

    def plain_law(n):
        for _ in range(n):
            inner.update(eta, eta_dot, omega, args[2], args[3], args[4], (0.0, 0.0, 0.0))

    def numpy_law(n):
        for _ in range(n):
            ninner.update(*args)

    c_us = best_us(control, 20000)
    p_us = best_us(plant_step, 20000)
    m_us = best_us(sample, 20000)
    pl_us = best_us(plain_law, 20000)
    np_us = best_us(numpy_law, 5000)
    t0 = time.perf_counter()
    summary = fly(build_run("S5"))
    wall = time.perf_counter() - t0
    rtf = summary["duration_s"] / wall
    print(f"control step (outer+filter+inner+estimator+mixer): {c_us:7.2f} us")
    print(f"plant step (RK4, S5 wrench):                        {p_us:7.2f} us")
    print(f"mission sample:                                     {m_us:7.2f} us")
    print(f"inner law, plain floats: {pl_us:6.2f} us   numpy: {np_us:6.2f} us   numpy/plain = {np_us / pl_us:5.2f}x")
    print(f"offline S5, 150 s at 1 kHz: wall {wall:.2f} s   real-time factor {rtf:5.1f}x   (target >= 20x: "
          f"{'met' if rtf >= 20 else 'NOT met'})")
    try:                                   # the general-use gains: shaped reference, bounds, outcome checks
        from quav_autopilot.control.config import load_profile
        default = load_profile("default")
    except Exception:                      # (an older tree without that profile)
        default = None
    if default is not None:
        t0 = time.perf_counter()
        summary = fly(build_run("S5", controller_overrides=default))
        wall_d = time.perf_counter() - t0
        rtf_d = summary["duration_s"] / wall_d
        print(f"offline S5, default profile: wall {wall_d:.2f} s   real-time factor {rtf_d:5.1f}x   "
              f"(default / paper time {wall_d / wall:.2f})")
    budget = 1e6 / 1000 / 20
    print(f"per-step budget at 20x: {budget:.0f} us; control + plant + sample = {c_us + p_us + m_us:.1f} us "
          f"({(c_us + p_us + m_us) / budget:.2f} of it)")


if __name__ == "__main__":
    main()
