"""Robustness analysis of the ISMC cascade: linearised loop margins per axis and profile, and the physical
lower bound of the peak excursion under a step force (docs/robustness.md has the results).

Linear models. Each loop is the cascade's code (quav_autopilot/control/{ismc,cascade,reference_filter,
wrench_estimator}.py) linearised about hover at yaw 0, step by step as it runs at the control rate:
tanh(sigma/eps) -> sigma/eps (so lambda = lambda1/eps + lambda2), small angles, Euler rates = body
rates, no saturation, no tilt or feedback bound active, the reference filter in its linear region
(difference: one- and two-sample backward differences, unclipped; shaped and filter: their
second-order models, discretised as the code does; "shaped" shapes only what the feedback and the
estimate add, the planned attitude bypasses it and is the same with and without the disturbance, so the
model is of that part). The plant is the rigid body's small-signal model
(x'' = -g theta + F/m, y'' = g phi + F/m, z'' = -du/m + F/m, I eta'' = tau), discretised exactly with
a zero-order hold: the command computed from sample k acts over [t_k, t_k+1], as in lockstep SITL and
`quav-sitl offline` (so a command reaches the measurement one sample after the state it was computed
from). Each model is a one-step function of its state, and its matrices are read off by unit
perturbations (exact, the step is linear). `validate()` checks the closed-loop models against the
nonlinear offline loop with a tiny step force.

Loop-breaking points (the loop is cut there, the downstream side is the input, the upstream side the
output; L = -output/input):
- z:            the collective thrust (the actuator);
- roll, pitch, yaw (inner loops alone, outer loop open, phi_d/theta_d = 0): the body torque;
- x, y lateral cascade, "at theta_d" (resp. phi_d): the outer loop's output, with the reference filter,
  the inner loop and the attitude closed downstream;
- x, y lateral cascade, "at tau": the pitch (roll) torque with every loop closed.
The estimator (when fed back) is on the controller side of every cut: it integrates the command the
controller computed, as `est.integrate(thrust, tau_applied)` does.

Margins: gain margins are the factors k (above and below 1) at which the closed loop with the cut
closed through k becomes unstable (eigenvalues, exact); phase margins and delay margins from L(e^jwT)
at each unity-gain crossing (delay margin = phase margin / crossover frequency, the extra latency the
loop tolerates, in ms; "steps" is the first whole number of extra control periods that destabilises,
by eigenvalues).

Lower bound: small-angle attitude as a double integrator with |eta''| <= alpha (the rotors' authority),
horizontal position x'' = g eta - F/m; the minimum over all control histories of the peak |x| under a
step force F known at t = 0, ending in a hold (velocity 0, eta = F/(m g), eta' = 0): a linear programme.

    python benchmarks/robustness_analysis.py             # margins table, poles, lower bounds
    python benchmarks/robustness_analysis.py --validate  # also: linear models vs the nonlinear loop
    python benchmarks/robustness_analysis.py --no-estimator   # margins with the estimator not fed back
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
from scipy.linalg import expm
from scipy.optimize import linprog

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from quav_autopilot.control.cascade import attitude_authority  # noqa: E402
from quav_autopilot.control.config import controller_config, load_profile  # noqa: E402

PROFILES = ("paper", "robust", "default")


def profile_config(name: str, feedback: bool = True):
    return controller_config(overrides={**load_profile(name), "estimator.feedback": feedback})


def _lam(g, i: int) -> float:
    return g.lambda1[i] / g.epsilon[i] + g.lambda2[i]


def _zoh(ac: np.ndarray, bc: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    n, m = ac.shape[0], bc.shape[1]
    big = np.zeros((n + m, n + m))
    big[:n, :n], big[:n, n:] = ac, bc
    e = expm(big * dt)
    return e[:n, :n], e[:n, n:]


# ----------------------------------------------------------------------------------------------------
# one-step linear models (state dicts; every value a float)

class RefModel:
    """The attitude reference of one channel, linear region: (value, rate, acceleration) from the input."""

    def __init__(self, cfg, axis: int):
        self.kind, self.dt = cfg.filter_kind, cfg.dt
        if self.kind == "filter":
            from quav_autopilot.control.reference_filter import AttitudeReferenceFilter
            f = AttitudeReferenceFilter("filter", cfg.dt, cfg.filter_omega_n, cfg.filter_zeta)
            self.phi, self.gam, self.wn2, self.c = f._phi, f._gam, f.wn * f.wn, 2.0 * f.zeta * f.wn
        elif self.kind == "shaped":
            self.wn = cfg.filter_omega_n
            acc = attitude_authority(cfg, cfg.filter_authority)[axis]
            self.linear_region = acc / (0.5 * self.wn) ** 2      # |u - y| beyond this the sqrt law acts
        elif self.kind != "difference":
            raise ValueError(f"no linear model of reference kind {self.kind!r}")
        self.states = ["r0", "r1"]

    def step(self, s: dict, u: float) -> tuple[float, float, float]:
        dt = self.dt
        if self.kind == "difference":       # r0: last input, r1: last rate
            rate = (u - s["r0"]) / dt
            acc = (rate - s["r1"]) / dt
            s["r0"], s["r1"] = u, rate
            return u, rate, acc
        y, v = s["r0"], s["r1"]
        if self.kind == "filter":
            p11, p12, p21, p22 = self.phi
            g1, g2 = self.gam
            y, v = p11 * y + p12 * v + g1 * u, p21 * y + p22 * v + g2 * u
            s["r0"], s["r1"] = y, v
            return y, v, self.wn2 * (u - y) - self.c * v
        wn = self.wn                         # shaped: a = 2 wn (wn/2 (u - y) - v), v += a dt, y += v dt
        a = 2.0 * wn * (0.5 * wn * (u - y) - v)
        v += a * dt
        y += v * dt
        s["r0"], s["r1"] = y, v
        return y, v, a


class Lateral:
    """x (pitch, sign -1) or y (roll, sign +1) with its attitude channel; cut: 'theta_d', 'tau' or None.
    inner_only: the outer loop open (attitude reference 0), the inner loop cut at the torque."""

    def __init__(self, cfg, axis: str, cut: str | None, inner_only: bool = False):
        self.cfg, self.cut, self.inner_only = cfg, cut, inner_only
        self.dt, self.m, self.g = cfg.dt, cfg.mass, cfg.g
        self.j = 1 if axis == "x" else 0                       # attitude channel: pitch for x, roll for y
        self.pos = 0 if axis == "x" else 1
        self.sign = -1.0 if axis == "x" else 1.0               # x'' = -g theta, y'' = +g phi
        self.inertia = cfg.inertia[self.j]
        self.fb = cfg.estimator_feedback
        self.c0 = cfg.estimator_coefficients[0]                 # torque channel
        self.c0f = self.c0 * cfg.estimator_force_scale          # force channel
        if len(cfg.estimator_coefficients) != 1:
            raise ValueError("only first-order estimators are modelled")
        self.ref = RefModel(cfg, self.j)
        ac = np.array([[0, 1, 0, 0], [0, 0, self.sign * self.g, 0], [0, 0, 0, 1], [0, 0, 0, 0.0]])
        bc = np.array([[0, 0], [0, 1 / self.m], [0, 0], [1 / self.inertia, 0]])     # inputs: tau, F
        self.pa, self.pb = _zoh(ac, bc, self.dt)
        self._all = (["x", "v", "th", "q", "ix", "ith", "If", "fprev", "thprev", "J", "tprev", "tcprev"]
                     + self.ref.states)
        # the inner loop alone: the position and the force estimate are out of the loop
        drop = ("x", "v", "ix", "If", "fprev", "thprev") if inner_only else ()
        self.states = [nm for nm in self._all if nm not in drop]

    def step(self, s: dict, u_cut: float, force: float) -> tuple[dict, float, dict]:
        cfg, dt, m, g = self.cfg, self.dt, self.m, self.g
        o, n = cfg.outer, cfg.inner
        i, j = self.pos, self.j
        s = {**dict.fromkeys(self._all, 0.0), **s}
        x, v, th, q = s["x"], s["v"], s["th"], s["q"]
        # estimator: close the interval since the last sample, then the new estimate
        c0, c0f = self.c0, self.c0f
        s["If"] += dt * (s["fprev"] + 0.5 * (self.sign * m * g * s["thprev"] + self.sign * m * g * th))
        s["J"] += dt * (s["tprev"] + s["tcprev"])
        f_hat = c0f * (m * v - s["If"])
        t_hat = c0 * (self.inertia * q - s["J"])
        f_fb, t_fb = (f_hat, t_hat) if self.fb else (0.0, 0.0)
        # outer ISMC (eq. 26-30) and the attitude that realises mu (small angle)
        s["ix"] += x * dt
        sig_o = v + o.k1[i] * x + o.k2[i] * s["ix"]
        mu = -o.k2[i] * x - o.k1[i] * v - _lam(o, i) * sig_o - f_fb / m
        att_d = 0.0 if self.inner_only else self.sign * mu / g       # theta_d = -mu_x/g, phi_d = mu_y/g
        out = {"att_d": att_d, "f_hat": f_hat}
        att_in = u_cut if self.cut == "theta_d" else att_d
        ref_err = att_in - s["r0"]                 # shaped/filter: input minus reference (the sqrt law's e)
        yr, rr, ar = self.ref.step(s, att_in)
        # inner ISMC
        e, de = th - yr, q - rr
        s["ith"] += e * dt
        sig_i = de + n.k1[j] * e + n.k2[j] * s["ith"]
        tau_c = self.inertia * (ar - n.k2[j] * e - n.k1[j] * de - _lam(n, j) * sig_i) - t_fb
        out.update(tau=tau_c, sigma_inner=sig_i, ref=yr, ref_rate=rr, ref_acc=ar, ref_err=ref_err)
        tau_p = u_cut if self.cut == "tau" else tau_c
        # estimator opens the next interval with the controller's command; the plant steps
        s["fprev"], s["thprev"], s["tprev"], s["tcprev"] = f_hat, th, t_hat, tau_c
        nx = self.pa @ np.array([x, v, th, q]) + self.pb @ np.array([tau_p, force])
        s["x"], s["v"], s["th"], s["q"] = (float(a) for a in nx)
        y = {"theta_d": att_d, "tau": tau_c, None: 0.0}[self.cut]
        return s, y, out


class Vertical:
    """z with the collective; cut 'thrust' or None."""

    def __init__(self, cfg, cut: str | None):
        self.cfg, self.cut, self.dt, self.m = cfg, cut, cfg.dt, cfg.mass
        self.fb, self.c0 = cfg.estimator_feedback, cfg.estimator_coefficients[0] * cfg.estimator_force_scale
        self.pa, self.pb = _zoh(np.array([[0, 1], [0, 0.0]]), np.array([[0, 0], [-1 / self.m, 1 / self.m]]), self.dt)
        self.states = ["z", "v", "iz", "If", "fprev", "uprev"]

    def step(self, s: dict, u_cut: float, force: float):
        o, dt, m = self.cfg.outer, self.dt, self.m
        s = dict(s)
        z, v = s["z"], s["v"]
        s["If"] += dt * (s["fprev"] - s["uprev"])          # model rate m g - u_T: the thrust part
        f_hat = self.c0 * (m * v - s["If"])
        f_fb = f_hat if self.fb else 0.0
        s["iz"] += z * dt
        sig = v + o.k1[2] * z + o.k2[2] * s["iz"]
        mu = -o.k2[2] * z - o.k1[2] * v - _lam(o, 2) * sig - f_fb / m
        du = -m * mu                                        # u_T = m |mu - g e3| ~ m (g - mu_z)
        u_p = u_cut if self.cut == "thrust" else du
        s["fprev"], s["uprev"] = f_hat, du
        nx = self.pa @ np.array([z, v]) + self.pb @ np.array([u_p, force])
        s["z"], s["v"] = float(nx[0]), float(nx[1])
        return s, (du if self.cut else 0.0), {"du": du}


class Yaw:
    """The inner yaw loop alone, cut at the yaw torque."""

    def __init__(self, cfg, cut: str | None):
        self.cfg, self.cut, self.dt = cfg, cut, cfg.dt
        self.inertia, self.fb, self.c0 = cfg.inertia[2], cfg.estimator_feedback, cfg.estimator_coefficients[0]
        self.pa, self.pb = _zoh(np.array([[0, 1], [0, 0.0]]), np.array([[0, 0], [1 / self.inertia, 1.0]]), self.dt)
        self.states = ["psi", "r", "ipsi", "J", "tprev", "tcprev"]

    def step(self, s: dict, u_cut: float, force: float):
        n, dt = self.cfg.inner, self.dt
        s = dict(s)
        e, de = s["psi"], s["r"]
        s["J"] += dt * (s["tprev"] + s["tcprev"])
        t_hat = self.c0 * (self.inertia * de - s["J"])
        s["ipsi"] += e * dt
        sig = de + n.k1[2] * e + n.k2[2] * s["ipsi"]
        tau = self.inertia * (-n.k2[2] * e - n.k1[2] * de - _lam(n, 2) * sig) - (t_hat if self.fb else 0.0)
        s["tprev"], s["tcprev"] = t_hat, tau
        tp = u_cut if self.cut else tau
        nx = self.pa @ np.array([e, de]) + self.pb @ np.array([tp, force])
        s["psi"], s["r"] = float(nx[0]), float(nx[1])
        return s, (tau if self.cut else 0.0), {"tau": tau}


def matrices(model) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C, D) of the cut loop: input the cut's downstream side, output its upstream side."""
    names = model.states
    n = len(names)
    zero = dict.fromkeys(names, 0.0)
    a, c = np.zeros((n, n)), np.zeros((1, n))
    for k, name in enumerate(names):
        s, y, _ = model.step({**zero, name: 1.0}, 0.0, 0.0)
        a[:, k] = [s[nm] for nm in names]
        c[0, k] = y
    s, y, _ = model.step(zero, 1.0, 0.0)
    b = np.array([[s[nm]] for nm in names])
    return a, b, c, np.array([[y]])


# ----------------------------------------------------------------------------------------------------
# margins

def _closed(a, b, c, d, k: float) -> np.ndarray:
    return a + b @ (k * c) / (1.0 - k * d[0, 0])            # u = k y (y = -L u: loop closed through k)


def _rho(m: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(m))))


def _gain_limit(a, b, c, d, up: bool) -> float:
    """The factor k (> 1 if up, < 1 otherwise) at which the loop closed through k loses stability."""
    stable = lambda k: _rho(_closed(a, b, c, d, k)) < 1.0 - 1e-12      # noqa: E731
    if not stable(1.0):
        return float("nan")
    lo = 1.0
    hi = lo
    for _ in range(60):
        hi = hi * 2.0 if up else hi / 2.0
        if not stable(hi):
            break
    else:
        return math.inf if up else 0.0
    for _ in range(50):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


def _delay_steps(a, b, c, d, limit: int = 200) -> int:
    """The first whole number of extra control periods of latency at the cut that destabilises."""
    n = a.shape[0]
    for dly in range(1, limit + 1):
        # augmented: u_plant(k) = y(k - dly); delay line w1..wdly, w1 = newest
        big = np.zeros((n + dly, n + dly))
        big[:n, :n] = a
        big[:n, n + dly - 1:n + dly] = b
        big[n, :n] = c[0]
        big[n, n + dly - 1] = d[0, 0]
        for i in range(1, dly):
            big[n + i, n + i - 1] = 1.0
        if _rho(big) >= 1.0:
            return dly
    return limit + 1


def freq_response(a, b, c, d, dt: float, w: np.ndarray) -> np.ndarray:
    """L(e^jwT) = -(C (zI - A)^-1 B + D)."""
    n = a.shape[0]
    eye = np.eye(n)
    out = np.empty(len(w), dtype=complex)
    for i, wi in enumerate(w):
        z = np.exp(1j * wi * dt)
        out[i] = -(c @ np.linalg.solve(z * eye - a, b) + d)[0, 0]
    return out


def margins(model, dt: float) -> dict:
    a, b, c, d = matrices(model)
    poles = np.linalg.eigvals(_closed(a, b, c, d, 1.0))
    w = np.logspace(-3, math.log10(math.pi / dt * 0.999), 6000)
    lw = freq_response(a, b, c, d, dt, w)
    mag = np.abs(lw)
    crossings = []
    for i in np.nonzero(np.diff(np.sign(mag - 1.0)))[0]:
        lo, hi = w[i], w[i + 1]                                  # refine |L| = 1 by bisection in w
        for _ in range(40):
            mid = math.sqrt(lo * hi)
            lm = abs(freq_response(a, b, c, d, dt, np.array([mid]))[0])
            lo, hi = (mid, hi) if (lm - 1.0) * (mag[i] - 1.0) > 0 else (lo, mid)
        wc = 0.5 * (lo + hi)
        ph = math.degrees(np.angle(freq_response(a, b, c, d, dt, np.array([wc]))[0]))
        pm = (ph + 180.0) % 360.0
        crossings.append((wc, pm, math.radians(pm) / wc))
    if crossings:
        wc, pm, _ = min(crossings, key=lambda t: t[1])
        dm = min(t[2] for t in crossings)
    else:
        wc = pm = dm = math.nan
    return {"gm_up": _gain_limit(a, b, c, d, True), "gm_down": _gain_limit(a, b, c, d, False),
            "pm": pm, "wc": wc, "dm": dm, "dm_steps": _delay_steps(a, b, c, d), "crossings": crossings,
            "poles": poles, "stable": _rho(_closed(a, b, c, d, 1.0)) < 1.0}


def s_poles(z: np.ndarray, dt: float) -> list[complex]:
    """Continuous-equivalent poles ln(z)/T of the closed loop (the deadbeat ones at z = 0 dropped)."""
    z = z[np.abs(z) > 1e-6]
    return sorted((np.log(z.astype(complex)) / dt).tolist(), key=lambda p: (abs(p), p.imag))


LOOPS = [  # (label, builder, what is cut)
    ("x cascade (pitch)", lambda c: Lateral(c, "x", "theta_d"), "theta_d"),
    ("x cascade (pitch)", lambda c: Lateral(c, "x", "tau"), "pitch torque"),
    ("y cascade (roll)", lambda c: Lateral(c, "y", "theta_d"), "phi_d"),
    ("y cascade (roll)", lambda c: Lateral(c, "y", "tau"), "roll torque"),
    ("z", lambda c: Vertical(c, "thrust"), "thrust"),
    ("inner pitch", lambda c: Lateral(c, "x", "tau", inner_only=True), "pitch torque"),
    ("inner roll", lambda c: Lateral(c, "y", "tau", inner_only=True), "roll torque"),
    ("inner yaw", lambda c: Yaw(c, "tau"), "yaw torque"),
]


def _db(k: float) -> str:
    if k == 0.0:
        return "-inf"
    if math.isinf(k):
        return "inf"
    return f"{20 * math.log10(k):+.1f}"


def margins_table(feedback: bool = True) -> None:
    print(f"Linearised loop margins at 1 kHz, ZOH, estimator {'fed back' if feedback else 'not fed back'}.")
    print("GM: gain factors (dB) at which the loop closed at the cut goes unstable (up / down); "
          "PM at the crossover wc; DM: extra delay tolerated (ms, and whole steps that destabilise)")
    print(f"{'profile':8s} {'loop':18s} {'cut at':13s} {'GM up':>7s} {'GM down':>8s} {'PM':>7s} {'wc':>8s} "
          f"{'DM':>8s} {'steps':>5s}")
    print(f"{'':8s} {'':18s} {'':13s} {'[dB]':>7s} {'[dB]':>8s} {'[deg]':>7s} {'[rad/s]':>8s} {'[ms]':>8s}")
    for prof in PROFILES:
        cfg = profile_config(prof, feedback)
        for label, build, cut in LOOPS:
            r = margins(build(cfg), cfg.dt)
            if not r["stable"]:
                print(f"{prof:8s} {label:18s} {cut:13s}  UNSTABLE closed loop")
                continue
            print(f"{prof:8s} {label:18s} {cut:13s} {_db(r['gm_up']):>7s} {_db(r['gm_down']):>8s} "
                  f"{r['pm']:7.1f} {r['wc']:8.2f} {r['dm'] * 1e3:8.2f} "
                  + (f"{r['dm_steps']:5d}" if r["dm_steps"] <= 200 else " >200"))


def poles_table(feedback: bool = True) -> None:
    print(f"\nClosed-loop poles ln(z)/T [rad/s] of the whole linearised x cascade, z loop and inner loops "
          f"(estimator {'fed back' if feedback else 'not fed back'})")
    for prof in PROFILES:
        cfg = profile_config(prof, feedback)
        for label, build in [("x cascade", lambda c: Lateral(c, "x", None)), ("y cascade", lambda c: Lateral(c, "y", None)),
                             ("z", lambda c: Vertical(c, None)), ("inner pitch", lambda c: Lateral(c, "x", None, True))]:
            a, b, c, d = matrices(build(cfg))
            ps = s_poles(np.linalg.eigvals(a), cfg.dt)
            slow = [p for p in ps if abs(p) < 1500.0]
            txt = ", ".join(f"{p.real:.3g}" + (f"{p.imag:+.3g}j" if abs(p.imag) > 1e-9 else "") for p in slow
                            if not (p.imag < -1e-9))
            fast = len(ps) - len(slow)
            print(f"  {prof:8s} {label:12s} {txt}" + (f"  (+{fast} with |s| > 1500: |z| < 0.22)" if fast else ""))
    print("  (ideal continuous per-axis law: (s + lambda)(s^2 + K1 s + K2), lambda = lambda1/eps + lambda2)")
    for prof in PROFILES:
        cfg = profile_config(prof, feedback)
        for loop, g, i in [("outer x", cfg.outer, 0), ("outer z", cfg.outer, 2), ("inner pitch", cfg.inner, 1)]:
            roots = np.roots([1.0, g.k1[i], g.k2[i]])
            print(f"  {prof:8s} {loop:12s} -lambda = {-_lam(g, i):.3g}; s^2 + {g.k1[i]:g} s + {g.k2[i]:g}: "
                  + ", ".join(f"{r.real:.3g}" + (f"{r.imag:+.3g}j" if abs(r.imag) > 1e-9 else "") for r in roots))


def linear_range(duration: float = 3.0) -> None:
    """Per newton of step force from rest, the peaks of the linear closed loop's demands, and the force at
    which the first limit is met (the end of the linear region)."""
    print(f"\nLinear range: peaks per 1 N step force (linear closed loop, estimator fed back, {duration:g} s), and "
          f"the force at which each limit is first met")
    print("  limits: torque l m g/2 (hover collective), thrust down to 0 (m g below hover); difference: rate "
          "max_rate, acceleration max_acc; shaped: |theta_d - ref| within its linear region A/(wn/2)^2")
    print(f"{'profile':8s} {'axis':4s} {'peak pos':>9s} {'torque':>8s} {'rate':>8s} {'acc':>9s} "
          f"{'ref err':>8s}   first limit met at")
    print(f"{'':8s} {'':4s} {'[cm/N]':>9s} {'[Nm/N]':>8s} {'[1/sN]':>8s} {'[1/s2N]':>9s} {'[rad/N]':>8s}")
    for prof in PROFILES:
        cfg = profile_config(prof, True)
        tau_max = 0.5 * cfg.arm * cfg.mass * cfg.g
        steps = int(round(duration / cfg.dt))
        for axis in ("x", "y", "z"):
            if axis == "z":
                model = Vertical(cfg, None)
                st = dict.fromkeys(model.states, 0.0)
                pk_pos = pk_u = 0.0
                for _ in range(steps):
                    pk_pos = max(pk_pos, abs(st["z"]))
                    st, _, o = model.step(st, 0.0, 1.0)
                    pk_u = max(pk_u, abs(o["du"]))
                print(f"{prof:8s} {axis:4s} {pk_pos * 100:9.3f} {'':>8s} {'':>8s} {'':>9s} {'':>8s}   thrust "
                      f"(peak {pk_u:.2f} N/N of the {cfg.mass * cfg.g:.2f} N below hover): "
                      f"{cfg.mass * cfg.g / pk_u:.2f} N upward (-z)")
                continue
            model = Lateral(cfg, axis, None)
            st = dict.fromkeys(model.states, 0.0)
            pk = dict.fromkeys(("pos", "tau", "rate", "acc", "err"), 0.0)
            for _ in range(steps):
                pk["pos"] = max(pk["pos"], abs(st["x"]))
                st, _, o = model.step(st, 0.0, 1.0)
                pk["tau"] = max(pk["tau"], abs(o["tau"]))
                pk["rate"] = max(pk["rate"], abs(o["ref_rate"]))
                pk["acc"] = max(pk["acc"], abs(o["ref_acc"]))
                pk["err"] = max(pk["err"], abs(o["ref_err"]))
            lim = {"torque": tau_max / pk["tau"]}
            if cfg.filter_kind == "difference":
                lim["rate clip"] = cfg.filter_max_rate / pk["rate"]
                lim["acc clip"] = cfg.filter_max_acc / pk["acc"]
                err = f"{'':>8s}"
            else:
                err = f"{pk['err']:8.4f}"
                if cfg.filter_kind == "shaped":
                    lim["shaped limit"] = model.ref.linear_region / pk["err"]
            first = ", ".join(f"{k} {v * 1e3:.3g} mN" for k, v in sorted(lim.items(), key=lambda kv: kv[1]))
            print(f"{prof:8s} {axis:4s} {pk['pos'] * 100:9.3f} {pk['tau']:8.3f} {pk['rate']:8.3f} {pk['acc']:9.1f} "
                  f"{err}   {first}")


# ----------------------------------------------------------------------------------------------------
# the physical lower bound

def lower_bound(force: float, alpha: float, m: float = 0.65, g: float = 9.81, horizon: float = 3.0,
                dt: float = 0.005) -> float:
    """min over attitude-acceleration histories |u| <= alpha of max_t |x(t)| [m], with x'' = g eta - F/m,
    eta'' = u, from rest at hover, ending at rest with eta = F/(m g) (after which x holds)."""
    n = int(round(horizon / dt))
    ac = np.array([[0, 1, 0, 0], [0, 0, g, 0], [0, 0, 0, 1], [0, 0, 0, 0.0]])
    ad, bd = _zoh(ac, np.array([[0, 0], [-1 / m, 0], [0, 0], [0, 1.0]]), dt)   # inputs: F, u
    # x_k = sum_j ad^(k-1-j) (bd_F F + bd_u u_j): build the response matrices
    resp_u = np.zeros((n + 1, 4, n))
    resp_f = np.zeros((n + 1, 4))
    for k in range(1, n + 1):
        resp_u[k] = ad @ resp_u[k - 1]
        resp_u[k][:, k - 1] += bd[:, 1]
        resp_f[k] = ad @ resp_f[k - 1] + bd[:, 0] * force
    cost = np.zeros(n + 1)
    cost[-1] = 1.0                                                   # variables: u_0..u_{n-1}, peak
    a_ub = np.zeros((2 * n, n + 1))
    b_ub = np.zeros(2 * n)
    for k in range(1, n + 1):
        a_ub[2 * k - 2, :n], a_ub[2 * k - 2, -1], b_ub[2 * k - 2] = resp_u[k][0], -1.0, -resp_f[k][0]
        a_ub[2 * k - 1, :n], a_ub[2 * k - 1, -1], b_ub[2 * k - 1] = -resp_u[k][0], -1.0, resp_f[k][0]
    final = {1: 0.0, 2: force / (m * g), 3: 0.0}
    a_eq = np.array([np.r_[resp_u[n][i], 0.0] for i in final])
    b_eq = np.array([final[i] - resp_f[n][i] for i in final])
    r = linprog(cost, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=b_eq,
                bounds=[(-alpha, alpha)] * n + [(0.0, None)], method="highs")
    return float(r.x[-1]) if r.success else math.nan


def bounds_table(forces=(0.1, 0.5, 1.0, 2.0, 4.0)) -> None:
    cfg = profile_config("paper")
    tau = 0.5 * cfg.arm * cfg.mass * cfg.g          # l u_T / 2: one rotor of the pair at 0, the other at 2x
    from quav_autopilot.control.mixer import COLLECTIVE_SHIFT
    print(f"\nLower bound of the peak excursion under a step force (small-angle double-integrator attitude, "
          f"|eta''| <= alpha; LP, dt 5 ms, horizon 3 s)")
    print(f"  largest roll/pitch torque at the hover collective, zero yaw torque: l m g / 2 = {tau:.3f} N m")
    print(f"{'axis':22s} {'alpha':>8s} " + " ".join(f"{f:>7g} N" for f in forces))
    print(f"{'':22s} {'[rad/s2]':>8s} " + " ".join(f"{'[cm]':>9s}" for _ in forces))
    for name, inertia in [("x (pitch, Iy)", cfg.inertia[1]), ("y (roll, Ix)", cfg.inertia[0])]:
        for band, k in [("hover collective", 1.0), (f"+{COLLECTIVE_SHIFT:.0%} collective", 1.0 + COLLECTIVE_SHIFT)]:
            alpha = k * tau / inertia
            vals = [lower_bound(f, alpha) * 100 for f in forces]
            print(f"{name + ', ' + band:22s}"[:22] + f" {alpha:8.1f} " + " ".join(f"{v:9.2f}" for v in vals))
    print(f"  (check: horizon 6 s, dt 2 ms, x, 2 N, hover collective: "
          f"{lower_bound(2.0, tau / cfg.inertia[1], horizon=6.0, dt=0.002) * 100:.2f} cm)")


# ----------------------------------------------------------------------------------------------------
# validation against the nonlinear loop

def simulate(model, force: float, steps: int) -> dict:
    s = dict.fromkeys(model.states, 0.0)
    rec = {"pos": [], "att": []}
    for _ in range(steps):
        rec["pos"].append(s[model.states[0]])
        rec["att"].append(s.get("th", 0.0))
        s, _, _ = model.step(s, 0.0, force)
    return {k: np.array(v) for k, v in rec.items()}


def validate(duration: float = 1.0, force: float = 1e-4) -> None:
    """The closed-loop linear x, y and z models against the nonlinear offline loop: a disturbed minus an
    undisturbed run of the paper mission from its release (superposition: the force is small enough
    that nothing clips, saturates or leaves the tanh's linear region)."""
    from gcs_tools.offline import build_run, fly
    from quav_sitl_plant.scenario import Scenario
    from quav_sitl_plant.wrench import ExternalWrench
    from quav_autopilot.control.euler_model import euler_from_quaternion

    print(f"\nValidation: linear closed loop vs `gcs_tools.offline.fly` (paper mission, step {force:g} N from "
          f"the release, estimator fed back), {duration:g} s; peak of each and of their difference")
    steps = int(round(duration * 1000))
    for prof in PROFILES:
        for axis, vec in (("x", (force, 0, 0)), ("y", (0, force, 0)), ("z", (0, 0, force))):
            over = {**load_profile(prof), "estimator.feedback": True}
            rec = []
            for f in ((0.0, 0.0, 0.0), vec):
                run = build_run(Scenario("v", "", "paper", None, ExternalWrench(force_world=f), {}),
                                controller_overrides=over)
                pos, att = [], []
                ai = {"x": 1, "y": 0, "z": 0}[axis]
                pi = {"x": 0, "y": 1, "z": 2}[axis]

                def hook(t, s, ref, c, plant, pos=pos, att=att):
                    pos.append(s.p[pi])
                    att.append(euler_from_quaternion(*s.q)[ai])
                fly(run, duration=duration, on_step=hook)
                rec.append((np.array(pos), np.array(att)))
            d_pos = rec[1][0] - rec[0][0]
            cfg = run.controller_cfg
            model = Vertical(cfg, None) if axis == "z" else Lateral(cfg, axis, None)
            lin = simulate(model, force, steps)
            err = np.max(np.abs(d_pos - lin["pos"])) / max(np.max(np.abs(d_pos)), 1e-30)
            line = f"  {prof:8s} {axis}: peak |pos| nonlinear {np.max(np.abs(d_pos)):.4e} m, linear " \
                   f"{np.max(np.abs(lin['pos'])):.4e} m, max difference {err:.2%} of the peak"
            if axis != "z":
                d_att = rec[1][1] - rec[0][1]
                ea = np.max(np.abs(d_att - lin["att"])) / max(np.max(np.abs(d_att)), 1e-30)
                line += f"; attitude {ea:.2%}"
            print(line)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--no-estimator", action="store_true", help="margins with the estimator not fed back")
    ap.add_argument("--validate", action="store_true", help="check the linear models against the nonlinear loop")
    ap.add_argument("--skip-bounds", action="store_true")
    a = ap.parse_args(argv)
    fb = not a.no_estimator
    margins_table(fb)
    poles_table(fb)
    linear_range()
    if not a.skip_bounds:
        bounds_table()
    if a.validate:
        validate()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
