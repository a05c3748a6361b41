"""Momentum-based external-wrench estimator of order r (paper eq. 33-37), with the mass estimate.

Generalised momentum q = [m v; M(eta) eta_dot] with M eta_dot = Q^T I omega, nominal m and I.
Its model rate is  q_dot = w + [m g e3 - u_T R e3;  (Mdot - C) eta_dot + Q^T tau_b],  w = [f_e; tau_e].
gamma_1 = K_1 (q - q(0) - int(w_hat + model rate)),  gamma_i = K_i int(gamma_{i-1} - w_hat),  w_hat = gamma_r,
so w_hat = G(s) w with G(s) = c0 / (s^r + c_{r-1} s^{r-1} + ... + c0) and prod_{i>j} K_i = c_j.

The force channel may run faster than the torque channel: with force_scale k its filter is G(s/k) (every
K_i times k, so its poles are k times the torque's; order 1: c0 k). The force reaches the position through
the collective alone, while the torque acts through the attitude loop and sets the tightest delay margin
(docs/robustness.md), so a rotor loss's thrust drop can be carried faster without cutting that margin.
The mass estimate, filtered like f_hat, uses the force channel's gains.

torque_model "corrected" uses (Mdot - C) eta_dot = Qdot^T I omega - Q^T (omega x I omega), which holds for
the paper's C. The paper's own form, C^T eta_dot (= Qdot^T I omega), assumes Mdot = C + C^T, which is false
for this C and biases tau_hat by -Q^T (omega x I omega); it is kept as torque_model "paper".

Discretisation at the control period: each step, `estimate` reads the measured state, closes the interval
since the last sample (trapezoid of the model rate under the command that acted over it: second order in
dt, which matters on a fast-rotating body; forward Euler for w_hat) and returns w_hat; `integrate` then
opens the next interval with the command that will act over it.
"""
from __future__ import annotations

from math import cos, sin

from .euler_model import qdot_t_times, qt_times

Vec3 = tuple[float, float, float]


def chain_gains(coefficients: tuple[float, ...]) -> tuple[float, ...]:
    """K_1..K_r from c_0..c_{r-1}: K_r = c_{r-1}, K_i = c_{i-1} / c_i."""
    r = len(coefficients)
    if r < 1 or any(c <= 0.0 for c in coefficients):
        raise ValueError("estimator coefficients must be positive, at least one")
    return tuple(coefficients[i - 1] / coefficients[i] for i in range(1, r)) + (coefficients[-1],)


class WrenchEstimator:
    """Estimates [f_e (world NED, N); tau_e (generalised Euler coordinates, N m)] and the vehicle mass."""

    __slots__ = ("mass", "inertia", "g", "dt", "gains", "force_gains", "corrected", "_integral", "_stages", "_q0",
                 "_pending", "_opened", "_chain", "_t", "_span", "_eta", "_vel_prev", "_mass_started", "_mass_den", "f_hat", "tau_hat", "mass_hat")

    def __init__(self, mass: float, inertia: Vec3, g: float, dt: float, coefficients: tuple[float, ...],
                 torque_model: str = "corrected", force_scale: float = 1.0):
        if torque_model not in ("corrected", "paper"):
            raise ValueError(f"unknown torque_model {torque_model!r}")
        if not force_scale > 0.0:
            raise ValueError("estimator force_scale must be positive")
        self.mass, self.inertia, self.g, self.dt = mass, inertia, g, dt
        self.gains = chain_gains(tuple(coefficients))
        self.force_gains = tuple(force_scale * k for k in self.gains)
        self.corrected = torque_model == "corrected"
        self.reset()

    def reset(self) -> None:
        r = len(self.gains)
        self._integral = [0.0] * 6
        self._stages = [[0.0] * 6 for _ in range(r - 1)]  # integrator states of gamma_2..gamma_r
        self._q0: list[float] | None = None
        self._pending: tuple | None = None
        self._opened: tuple | None = None
        self._t: float | None = None
        self._span = self.dt
        self._vel_prev: Vec3 | None = None
        self._chain: list[list[float]] = []
        self._mass_started = False
        self._mass_den = [0.0] * r
        self.f_hat: Vec3 = (0.0, 0.0, 0.0)
        self.tau_hat: Vec3 = (0.0, 0.0, 0.0)
        self.mass_hat = self.mass

    def _model_rate(self, thrust: float, tau_b: Vec3) -> tuple[float, ...]:
        """The model rate of q at the current sample under the command (thrust, tau_b)."""
        m, g = self.mass, self.g
        phi, theta, psi = self._eta
        cph, sph, cth, sth, cps, sps = cos(phi), sin(phi), cos(theta), sin(theta), cos(psi), sin(psi)
        gt = qt_times(phi, theta, tau_b[0], tau_b[1], tau_b[2])
        cd = self._pending
        return (
            -thrust * (cph * sth * cps + sph * sps), -thrust * (cph * sth * sps - sph * cps),
            m * g - thrust * cph * cth,
            cd[0] + gt[0], cd[1] + gt[1], cd[2] + gt[2],
        )

    def estimate(self, v: Vec3, eta: Vec3, eta_dot: Vec3, omega: Vec3, t: float | None = None) -> tuple[Vec3, Vec3]:
        """w_hat at the current sample; returns (f_hat, tau_hat).

        t [s]: the time of the measurement. With it, the interval since the last sample is its real
        length (a free-running link delivers samples with jitter), and a sample seen before (no new
        measurement since the last step) leaves the estimate as it is. Without it, samples are taken
        to be one control period apart."""
        if t is not None:
            last = self._t
            if last is not None and t <= last:
                return self.f_hat, self.tau_hat
            self._span = self.dt if last is None else t - last
            self._t = t
        else:
            self._span = self.dt
        m = self.mass
        ixx, iyy, izz = self.inertia
        phi, theta, psi = eta
        w1, w2, w3 = omega
        h1, h2, h3 = ixx * w1, iyy * w2, izz * w3
        qa = qt_times(phi, theta, h1, h2, h3)
        q = (m * v[0], m * v[1], m * v[2], qa[0], qa[1], qa[2])
        if self._q0 is None:
            self._q0 = list(q)
        # the state-dependent part of the model rate at this sample
        cd = qdot_t_times(phi, theta, eta_dot[0], eta_dot[1], h1, h2, h3)
        if self.corrected:
            gx = qt_times(phi, theta, w2 * h3 - w3 * h2, w3 * h1 - w1 * h3, w1 * h2 - w2 * h1)
            cd = (cd[0] - gx[0], cd[1] - gx[1], cd[2] - gx[2])
        self._eta = eta
        self._pending = cd
        integral = self._integral
        if self._opened is not None:
            # close the interval since the last sample: trapezoid of the model rate under the command
            # that acted over it, forward Euler for w_hat (whose new value is not known yet)
            start, cmd, w_prev = self._opened
            end = self._model_rate(*cmd)
            dt = self._span
            for i in range(6):
                integral[i] += dt * (w_prev[i] + 0.5 * (start[i] + end[i]))
            chain = self._chain
            for j, stage in enumerate(self._stages):
                src = chain[j]
                for i in range(6):
                    stage[i] += dt * (src[i] - w_prev[i])
            self._opened = None
        k, kf = self.gains, self.force_gains
        q0 = self._q0
        k1, kf1 = k[0], kf[0]
        d = [q[i] - q0[i] - integral[i] for i in range(6)]
        gamma = [kf1 * d[0], kf1 * d[1], kf1 * d[2], k1 * d[3], k1 * d[4], k1 * d[5]]
        chain = [gamma]
        for j, stage in enumerate(self._stages):
            a, b = kf[j + 1], k[j + 1]
            gamma = [a * stage[0], a * stage[1], a * stage[2], b * stage[3], b * stage[4], b * stage[5]]
            chain.append(gamma)
        self._chain = chain
        self.f_hat = (gamma[0], gamma[1], gamma[2])
        self.tau_hat = (gamma[3], gamma[4], gamma[5])
        self._update_mass(v)
        return self.f_hat, self.tau_hat

    def integrate(self, thrust: float, tau_b: Vec3) -> None:
        """Open the interval to the next sample with the command (u_T [N], tau_b [N m]) that acts over it
        (called again before a new sample arrives, the latest command stands for the interval)."""
        if self._pending is None:
            return
        self._opened = (self._model_rate(thrust, tau_b), (thrust, tau_b), self.f_hat + self.tau_hat)

    def _update_mass(self, v: Vec3) -> None:
        """m_hat = m + f_hat_z / (g - a_z) in NED (the paper's eq. 39 has the sign of a_z wrong);
        a_z from velocity differences, filtered by the same G(s) as f_hat so the two stay in step."""
        vp = self._vel_prev
        self._vel_prev = v
        if vp is None:
            return
        x = self.g - (v[2] - vp[2]) / self._span
        den = self._mass_den
        if not self._mass_started:
            self._mass_started = True
            den[:] = [x] * len(den)
        k, dt = self.force_gains, self._span
        # the same chain as the estimator, applied to a scalar: y_1' = K_1 (x - y_r), y_i' = K_i (y_{i-1} - y_r)
        y_r = den[-1]
        prev = x
        for i in range(len(den)):
            cur = den[i]
            den[i] = cur + dt * k[i] * (prev - y_r)
            prev = cur
        if den[-1] > 1e-6:
            self.mass_hat = self.mass + self.f_hat[2] / den[-1]
