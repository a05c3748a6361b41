"""Rotor failure detection and isolation from the wrench estimator's residual.

The estimator (control/wrench_estimator.py) returns what acts on the vehicle beyond its model: f_hat
(world NED) and tau_hat (generalised Euler torque). A rotor that lost a fraction k of its effectiveness
delivers dT = k c_t w_i^2 less thrust and k c_q w_i^2 less drag torque than commanded, so in body axes
(FRD, "+" layout of control/mixer.py) the residual has a fixed shape per rotor, scaled by dT:

    force_x, force_y = 0, 0;  force_z = +dT (thrust along -z is missing)
    rotor 1 (+x):  tau = (0, -l, +kappa) dT      rotor 2 (+y):  tau = (+l, 0, -kappa) dT
    rotor 3 (-x):  tau = (0, +l, +kappa) dT      rotor 4 (-y):  tau = (-l, 0, -kappa) dT

with l the arm and kappa = c_q / c_t. Each step the residual, as y = (F_x, F_y, F_z, tau/l) in body axes
(torques over the arm, so force and torque weigh alike), is fitted by each rotor's shape with dT >= 0 by
least squares. A rotor is named when its fit explains the residual (misfit, |y - dT s| / |dT s|, at most
`max_misfit`), its loss dT / (c_t w_i^2) is at least `min_loss`, the other rotors fit clearly worse, and
all of this has held for `persist_s` of vehicle time. A vertical force alone (a payload, the paper's S4/S5
f_e), a horizontal one (wind) or torques without the matching thrust loss fit no rotor: no alarm. Once
named, the diagnosis is latched (the estimator compensates the loss, but the residual stays).
"""
from __future__ import annotations

from dataclasses import dataclass
from math import cos, sin, sqrt

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class RotorFaultConfig:
    min_loss: float = 0.2        # smallest loss fraction to name a rotor
    max_misfit: float = 0.3      # residual left by the rotor's shape, relative to the shape fitted
    separation: float = 2.0      # the next rotor's misfit must be this many times the best's
    persist_s: float = 0.02      # s of vehicle time the diagnosis must hold before it is announced
    min_thrust_n: float = 0.05   # below this commanded rotor thrust [N] a loss fraction means nothing


@dataclass(frozen=True)
class RotorDiagnosis:
    rotor: int                   # 1..4
    loss: float                  # fraction of effectiveness lost, as estimated
    misfit: float
    t: float                     # vehicle time it was announced


def body_residual(f_hat: Vec3, tau_e: Vec3, eta: Vec3) -> tuple[Vec3, Vec3]:
    """(body force [N], body torque [N m]) from the estimator's world force and generalised Euler torque:
    F_b = R^T f, and tau_b solving Q(eta)^T tau_b = tau_e (Q maps Euler rates to body rates)."""
    phi, theta, psi = eta
    cph, sph, cth, sth, cps, sps = cos(phi), sin(phi), cos(theta), sin(theta), cos(psi), sin(psi)
    # rows of R (body -> world, ZYX); R^T f is the columns dotted with f
    r00, r01, r02 = cth * cps, sph * sth * cps - cph * sps, cph * sth * cps + sph * sps
    r10, r11, r12 = cth * sps, sph * sth * sps + cph * cps, cph * sth * sps - sph * cps
    r20, r21, r22 = -sth, sph * cth, cph * cth
    fx, fy, fz = f_hat
    f_b = (r00 * fx + r10 * fy + r20 * fz, r01 * fx + r11 * fy + r21 * fz, r02 * fx + r12 * fy + r22 * fz)
    t0, t1, t2 = tau_e
    x = (t2 + sth * t0) / (cth if abs(cth) > 1e-6 else 1e-6)
    return f_b, (t0, cph * t1 + sph * x, -sph * t1 + cph * x)


class RotorFaultDetector:
    """Per control step, `update(t, f_hat, tau_hat, eta, omega_cmd)`; returns the RotorDiagnosis the step
    it is announced (once), else None. `candidate` is the current best fit, for telemetry."""

    def __init__(self, c_t: float, c_q: float, arm: float, config: RotorFaultConfig = RotorFaultConfig()):
        self.c_t, self.arm, self.cfg = c_t, arm, config
        k = c_q / c_t / arm
        # shapes over (F_x, F_y, F_z, tau_x/l, tau_y/l, tau_z/l)
        self.shapes = ((0.0, 0.0, 1.0, 0.0, -1.0, k), (0.0, 0.0, 1.0, 1.0, 0.0, -k),
                       (0.0, 0.0, 1.0, 0.0, 1.0, k), (0.0, 0.0, 1.0, -1.0, 0.0, -k))
        self._norm2 = tuple(sum(v * v for v in s) for s in self.shapes)
        self.reset()

    def reset(self) -> None:
        self.diagnosis: RotorDiagnosis | None = None
        self.candidate: tuple[int, float, float] | None = None    # (rotor 1..4, loss, misfit)
        self._since: float | None = None
        self._rotor: int | None = None

    def fit(self, f_b: Vec3, tau_b: Vec3, omega_cmd) -> list[tuple[float, float, float]]:
        """Per rotor: (thrust lost dT [N], loss fraction, misfit)."""
        inv_l = 1.0 / self.arm
        y = (f_b[0], f_b[1], f_b[2], tau_b[0] * inv_l, tau_b[1] * inv_l, tau_b[2] * inv_l)
        out = []
        for i, s in enumerate(self.shapes):
            dt = max(0.0, sum(a * b for a, b in zip(y, s)) / self._norm2[i])
            fitted = dt * sqrt(self._norm2[i])
            left = sqrt(sum((a - dt * b) ** 2 for a, b in zip(y, s)))
            misfit = left / fitted if fitted > 0.0 else float("inf")
            thrust = self.c_t * omega_cmd[i] * omega_cmd[i]
            loss = dt / thrust if thrust > self.cfg.min_thrust_n else 0.0
            out.append((dt, loss, misfit))
        return out

    def update(self, t: float, f_hat: Vec3, tau_hat: Vec3, eta: Vec3, omega_cmd) -> RotorDiagnosis | None:
        if self.diagnosis is not None:
            return None
        f_b, tau_b = body_residual(f_hat, tau_hat, eta)
        fits = self.fit(f_b, tau_b, omega_cmd)
        order = sorted(range(4), key=lambda i: fits[i][2])
        best, second = order[0], order[1]
        _, loss, misfit = fits[best]
        cfg = self.cfg
        ok = (loss >= cfg.min_loss and misfit <= cfg.max_misfit
              and fits[second][2] >= cfg.separation * max(misfit, 1e-12))
        self.candidate = (best + 1, loss, misfit) if ok else None
        if not ok:
            self._since = self._rotor = None
            return None
        if self._rotor != best + 1:
            self._rotor, self._since = best + 1, t
        if t - self._since + 1e-9 < cfg.persist_s:
            return None
        self.diagnosis = RotorDiagnosis(best + 1, min(loss, 1.0), misfit, t)
        return self.diagnosis
