"""Wind: a mean wind plus Dryden turbulence (MIL-F-8785C, low altitude), and the drag it makes.

Turbulence. The low-altitude Dryden model gives, at height h (the specification works in feet; converted
here), the scale lengths L_w = h and L_u = L_v = h / (0.177 + 0.000823 h)^1.2, and the intensities
sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4. The user gives the horizontal intensity
``gust_sigma``; the vertical one follows from that ratio. Components are along the mean wind (u), across it
(v, horizontal) and down (w); for no mean wind, u is north. The spectra are those of the shaping filters

    H_u(s) = sigma_u sqrt(2 L_u / (pi V)) / (1 + (L_u/V) s)
    H_v(s) = sigma_v sqrt(L_v / (pi V)) (1 + sqrt(3) (L_v/V) s) / (1 + (L_v/V) s)^2      (w likewise)

driven by unit white noise. Each is discretised exactly for the plant step (matrix exponential, and the
noise covariance by Van Loan's method) at construction, so a step costs a few multiplications and three
Gaussian draws, and the stationary variance is sigma^2 whatever the step. V, the speed that carries the
frozen turbulence past the vehicle, is taken as the mean wind speed (at least 1 m/s): the paper mission
flies at well under 1 m/s, small beside the winds of interest, and a V that changed with the vehicle's
speed would need a new discretisation every step.

Drag. The paper's model has no aerodynamic drag, so the plant has none either until a wind fault is
active (S1-S5 are untouched). Then the air-relative velocity v_r = R^T (v - w) in body axes gives the body
force  F = -c_lin * v_r - c_quad * |v_r| * v_r  (per-axis coefficients from the vehicle file's [drag]
table, which cites their source). A wind of zero mean and zero gust is still air with drag on.
"""
from __future__ import annotations

import math
import random

FT = 0.3048
GUST_BLOCK = 32             # gusts made this many steps at a time (Wind._gusts)
_TWOPI = 2.0 * math.pi


def gauss_stream(rng: random.Random):
    """The numbers rng.gauss(0.0, 1.0) would return, in the same order, as an iterator: the same pairs of
    rng.random() through the same Box-Muller formula (random.Random.gauss's own), without the method call
    and the argument handling each number costs there (the plant draws several a step). It takes over rng's
    normal draws: rng.gauss must not be called while the stream is in use."""
    z = rng.gauss_next
    rng.gauss_next = None
    if z is not None:
        yield z
    rand = rng.random
    cos, sin, log, sqrt = math.cos, math.sin, math.log, math.sqrt
    while True:
        x2pi = rand() * _TWOPI
        g2rad = sqrt(-2.0 * log(1.0 - rand()))
        yield cos(x2pi) * g2rad
        yield sin(x2pi) * g2rad


def dryden_scales(altitude_m: float, sigma_h: float) -> tuple[float, float, float, float]:
    """(L_u = L_v, L_w, sigma_u = sigma_v, sigma_w) [m, m, m/s, m/s] at altitude_m, from the horizontal
    intensity (MIL-F-8785C low-altitude model; h limited to the specification's 10..1000 ft)."""
    h = min(max(altitude_m / FT, 10.0), 1000.0)
    k = 0.177 + 0.000823 * h
    l_uv = h / k ** 1.2 * FT
    l_w = h * FT
    return l_uv, l_w, sigma_h, sigma_h * k ** 0.4


def _discrete(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order discretisation of x' = A x + B w (w unit white noise): (Phi, chol(Qd))."""
    import numpy as np                         # here, not at import: the plant starts without them
    from scipy.linalg import expm
    n = a.shape[0]
    van_loan = np.zeros((2 * n, 2 * n))
    van_loan[:n, :n] = -a
    van_loan[:n, n:] = b @ b.T
    van_loan[n:, n:] = a.T
    e = expm(van_loan * dt)
    phi = e[n:, n:].T
    qd = phi @ e[:n, n:]
    qd = 0.5 * (qd + qd.T)
    return phi, np.linalg.cholesky(qd + 1e-300 * np.eye(n))


class DrydenAxis:
    """One turbulence component: a first-order (longitudinal) or second-order (lateral, vertical)
    shaping filter, discretised exactly for the step dt; the step itself is plain float arithmetic."""

    __slots__ = ("phi", "chol", "c", "x1", "x2", "order")

    def __init__(self, sigma: float, scale_m: float, speed: float, dt: float, order: int):
        import numpy as np
        tau = scale_m / speed
        if order == 1:
            # H = sigma sqrt(2 tau / pi) / (1 + tau s): state x, output x
            a = np.array([[-1.0 / tau]])
            b = np.array([[sigma * math.sqrt(2.0 * tau / math.pi) / tau]])
            c = np.array([1.0])
        else:
            # H = sigma sqrt(tau / pi) (1 + sqrt3 tau s) / (1 + tau s)^2, controllable canonical form
            g = sigma * math.sqrt(tau / math.pi) / tau ** 2
            a = np.array([[0.0, 1.0], [-1.0 / tau ** 2, -2.0 / tau]])
            b = np.array([[0.0], [1.0]])
            c = g * np.array([1.0, math.sqrt(3.0) * tau])
        # the specification's spectra are one-sided in rad/s: the integral of |H|^2 over [0, inf) is
        # sigma^2. White noise of intensity q through H has variance (q / pi) times that integral: q = pi
        phi, chol = _discrete(a, b * math.sqrt(math.pi), dt)
        self.order = order
        self.phi = tuple(float(v) for v in phi.ravel())
        self.chol = tuple(float(v) for v in chol.ravel())
        self.c = tuple(float(v) for v in c)
        self.x1 = self.x2 = 0.0

    def _matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        import numpy as np
        n = self.order
        return (np.array(self.phi).reshape(n, n), np.array(self.chol).reshape(n, n), np.array(self.c))

    def stationary_covariance(self) -> np.ndarray:
        from scipy.linalg import solve_discrete_lyapunov
        phi, chol, _ = self._matrices()
        return solve_discrete_lyapunov(phi, chol @ chol.T)

    def variance(self) -> float:
        """The stationary output variance of the discretised filter."""
        _, _, c = self._matrices()
        return float(c @ self.stationary_covariance() @ c)

    def start_stationary(self, rng: random.Random) -> None:
        """Draw the state from the stationary distribution (no start-up transient)."""
        import numpy as np
        p = self.stationary_covariance()
        lc = np.linalg.cholesky(p + 1e-300 * np.eye(self.order))
        x = lc @ np.array([rng.gauss(0.0, 1.0) for _ in range(self.order)])
        self.x1 = float(x[0])
        self.x2 = float(x[1]) if self.order == 2 else 0.0

    def step(self, rng: random.Random) -> float:
        """One step driven by rng.gauss(0.0, 1.0)."""
        return self.advance(lambda: rng.gauss(0.0, 1.0))

    def advance(self, normal) -> float:
        """One step driven by normal(), a standard normal draw per call (see gauss_stream)."""
        if self.order == 1:
            self.x1 = self.phi[0] * self.x1 + self.chol[0] * normal()
            return self.x1
        p00, p01, p10, p11 = self.phi
        l00, _, l10, l11 = self.chol
        n1 = normal()
        n2 = normal()
        x1, x2 = self.x1, self.x2
        self.x1 = p00 * x1 + p01 * x2 + l00 * n1
        self.x2 = p10 * x1 + p11 * x2 + l10 * n1 + l11 * n2
        return self.c[0] * self.x1 + self.c[1] * self.x2


class Wind:
    """The wind vector [m/s, NED] at each plant step: mean plus Dryden gusts (module doc)."""

    def __init__(self, mean_ned, gust_sigma: float, altitude_m: float, dt: float, seed: int, fault_id: str = ""):
        self.fault_id = fault_id
        self.mean = tuple(float(v) for v in mean_ned)
        horizontal = math.hypot(self.mean[0], self.mean[1])
        speed = max(math.sqrt(sum(v * v for v in self.mean)), 1.0)
        # u along the horizontal mean wind, v to its right, w down
        self.cu, self.su = (self.mean[0] / horizontal, self.mean[1] / horizontal) if horizontal > 1e-9 else (1.0, 0.0)
        self.rng = random.Random(seed)
        self.axes = None
        if gust_sigma > 0.0:
            l_uv, l_w, s_uv, s_w = dryden_scales(altitude_m, gust_sigma)
            self.axes = (DrydenAxis(s_uv, l_uv, speed, dt, 1), DrydenAxis(s_uv, l_uv, speed, dt, 2),
                         DrydenAxis(s_w, l_w, speed, dt, 2))
            for ax in self.axes:
                ax.start_stationary(self.rng)
        self._normal = gauss_stream(self.rng).__next__     # the same draws as rng.gauss, cheaper
        self.gust = (0.0, 0.0, 0.0)
        self._ahead: list = []                              # the next steps' gusts, latest first

    def step(self) -> tuple[float, float, float]:
        """Advance one plant step; the wind (NED) for that step."""
        m = self.mean
        if self.axes is None:
            return m
        ahead = self._ahead
        if not ahead:
            ahead = self._ahead = self._gusts(GUST_BLOCK)
        g = self.gust = ahead.pop()
        return (m[0] + g[0], m[1] + g[1], m[2] + g[2])

    def _gusts(self, n: int) -> list:
        """The gusts (NED) of the next n steps, the last one first. They depend on nothing but the filters
        and their draws, so they are made n at a time, off the step that uses them."""
        normal = self._normal
        au, av, aw = self.axes
        cu, su = self.cu, self.su
        out = []
        for _ in range(n):
            u, v, w = au.advance(normal), av.advance(normal), aw.advance(normal)
            out.append((cu * u - su * v, su * u + cu * v, w))
        out.reverse()
        return out


def drag_force_body(v_rel_body, c_lin, c_quad) -> tuple[float, float, float]:
    """Body-axis drag [N] on the air-relative velocity v_rel_body [m/s] (module doc)."""
    x, y, z = v_rel_body
    speed = math.sqrt(x * x + y * y + z * z)
    return (-(c_lin[0] + c_quad[0] * speed) * x, -(c_lin[1] + c_quad[1] * speed) * y,
            -(c_lin[2] + c_quad[2] * speed) * z)
