"""The flight controller: outer ISMC -> reference filter -> inner ISMC -> mixer, with the wrench
estimator feeding both loops. One `step` per control period; no I/O, no clock of its own."""
from __future__ import annotations

from math import isfinite

from ..estimation.state import VehicleState
from ..guidance.reference import Reference
from .config import ControllerConfig
from .euler_model import euler_from_quaternion, euler_rates
from .ismc import InnerISMC, OuterISMC
from .mixer import Mixer
from .reference_filter import AttitudeReferenceFilter, FeedforwardAttitudeReference, ShapedAttitudeReference
from .wrench_estimator import WrenchEstimator

Vec3 = tuple[float, float, float]
_ZERO3: Vec3 = (0.0, 0.0, 0.0)


class NonFiniteInput(ValueError):
    """A state or reference with NaN/inf reached the controller; the step is refused."""


class FlightController:
    """Runs the cascade at the control rate. After `step`, the attributes hold the values of that
    step (eta_d, eta_dot_d, thrust, tau (delivered), tau_demand, omega_cmd, f_hat, ...) for telemetry."""

    def __init__(self, cfg: ControllerConfig):
        self.cfg = cfg
        dt = cfg.dt
        self.outer = OuterISMC(cfg.outer, cfg.mass, cfg.g, dt * cfg.outer_divider, cfg.max_tilt,
                               cfg.max_feedback_acc)
        self.anti_windup = cfg.anti_windup
        self.inner = InnerISMC(cfg.inner, cfg.inertia, dt)
        if cfg.filter_kind == "feedforward":
            self.filter = FeedforwardAttitudeReference(dt, cfg.mass, cfg.g, cfg.filter_omega_n, cfg.filter_zeta)
        elif cfg.filter_kind == "shaped":
            self.filter = ShapedAttitudeReference(dt, cfg.filter_omega_n, cfg.filter_max_rate,
                                                  attitude_authority(cfg, cfg.filter_authority), cfg.mass, cfg.g)
        else:
            self.filter = AttitudeReferenceFilter(cfg.filter_kind, dt, cfg.filter_omega_n, cfg.filter_zeta,
                                                  cfg.filter_max_rate, cfg.filter_max_acc)
        self._shaped = cfg.filter_kind == "shaped"
        self._ff = cfg.filter_kind == "feedforward"
        self.estimator = WrenchEstimator(cfg.mass, cfg.inertia, cfg.g, dt, cfg.estimator_coefficients,
                                         cfg.torque_model, cfg.estimator_force_scale)
        self.mixer = Mixer(cfg.c_t, cfg.c_q, cfg.arm, cfg.omega_min, cfg.omega_max)
        self.feedback = cfg.estimator_feedback
        self.span = 1
        self.reset()

    #: the most control periods one step is let to cover (a longer gap is flown slowed down; the state-loss
    #: failsafe acts at FS_STATE_TO, 0.1 s by default)
    MAX_SPAN = 100

    def set_span(self, periods: int) -> None:
        """How many control periods the next steps cover (real time: the states of the periods in between
        were passed over, quav_autopilot/runner.py). The integrals and the reference advance by that
        much; the estimator takes each interval's real length from the states' own times. 1 is the
        fixed-rate cascade, arithmetic unchanged."""
        k = max(1, min(self.MAX_SPAN, int(periods)))
        if k == self.span:
            return
        self.span = k
        dt = k * self.cfg.dt
        self.outer.dt = dt * self.cfg.outer_divider
        self.inner.dt = dt
        self.filter.set_dt(dt)

    def retune(self, cfg: ControllerConfig) -> None:
        """Take cfg's live-tunable values (ISMC gains, the estimator feedback switch, the reference
        limits) from the next step on, keeping every integral, filter and estimator state. Anything
        else in cfg needs a new controller (the parameter store only allows that while disarmed)."""
        self.cfg = cfg
        self.outer.gains = cfg.outer
        self.inner.gains = cfg.inner
        self.feedback = cfg.estimator_feedback
        if isinstance(self.filter, AttitudeReferenceFilter):
            self.filter.max_rate, self.filter.max_acc = cfg.filter_max_rate, cfg.filter_max_acc
        elif self._shaped:
            self.filter.max_rate = cfg.filter_max_rate
            self.filter.acc = attitude_authority(cfg, cfg.filter_authority)

    def reset(self) -> None:
        """Forget integrals, filter and estimator state (on arming, or a new start)."""
        self.outer.reset()
        self.inner.reset()
        self.filter.reset()
        self.estimator.reset()
        self._count = 0
        self.thrust = self.cfg.mass * self.cfg.g
        self.phi_d = self.theta_d = 0.0
        self.eta = self.eta_d = self.eta_dot_d = self.eta_dd_d = _ZERO3
        self.tau: Vec3 = _ZERO3
        self.tau_demand: Vec3 = _ZERO3
        self.omega_cmd = (0.0, 0.0, 0.0, 0.0)
        self.commands = (0.0, 0.0, 0.0, 0.0)
        self.f_hat: Vec3 = _ZERO3
        self.tau_hat: Vec3 = _ZERO3

    def step(self, s: VehicleState, ref: Reference) -> tuple[float, float, float, float]:
        """One control period: returns the normalised rotor commands (u1..u4 in [0, 1])."""
        if not s.is_finite() or not _finite_ref(ref):
            raise NonFiniteInput("state or reference is not finite")
        w, x, y, z = s.q
        eta = euler_from_quaternion(w, x, y, z)
        eta_dot = euler_rates(eta[0], eta[1], s.omega[0], s.omega[1], s.omega[2])
        est = self.estimator
        f_hat, tau_hat = est.estimate(s.v, eta, eta_dot, s.omega, s.t)
        if not self.feedback:
            f_fb, tau_fb = _ZERO3, _ZERO3
        else:
            f_fb, tau_fb = f_hat, tau_hat
        if self._count % self.cfg.outer_divider == 0:
            self.thrust, self.phi_d, self.theta_d = self.outer.update(
                s.p, s.v, ref.p, ref.v, ref.a, ref.yaw, f_fb)
        self._count += 1
        if self._ff:
            (fp, ft), (rp, rt), (ap, at) = self.filter.update(self.phi_d, self.theta_d, ref.a, ref.j, ref.yaw,
                                                              ref.yaw_rate, f_fb)
        elif self._shaped:
            (fp, ft), (rp, rt), (ap, at) = self.filter.update_planned(self.phi_d, self.theta_d, ref.a, ref.j,
                                                                      ref.yaw, ref.yaw_rate)
        else:
            (fp, ft), (rp, rt), (ap, at) = self.filter.update(self.phi_d, self.theta_d)
        eta_d = (fp, ft, ref.yaw)
        eta_dot_d = (rp, rt, ref.yaw_rate)
        eta_dd_d = (ap, at, ref.yaw_acc)
        tau = self.inner.update(eta, eta_dot, s.omega, eta_d, eta_dot_d, eta_dd_d, tau_fb)
        mixer = self.mixer
        w2 = mixer.squared_speeds(self.thrust, tau)
        thrust, tau_applied = mixer.delivered
        if mixer.saturated and self.anti_windup:
            self._hold_integrals(self.thrust - thrust, tau, tau_applied)
        if self.anti_windup and (self.outer.tilt_limited or (self._shaped and self.filter.limiting)):
            self.outer.hold_integrals((True, True, False))
        est.integrate(thrust, tau_applied)
        inv = 1.0 / mixer.w_max
        om = (w2[0] ** 0.5, w2[1] ** 0.5, w2[2] ** 0.5, w2[3] ** 0.5)
        self.eta, self.eta_d, self.eta_dot_d, self.eta_dd_d = eta, eta_d, eta_dot_d, eta_dd_d
        self.tau, self.tau_demand, self.f_hat, self.tau_hat = tau_applied, tau, f_hat, tau_hat
        self.omega_cmd = om
        self.commands = (om[0] * inv, om[1] * inv, om[2] * inv, om[3] * inv)
        return self.commands


    def _hold_integrals(self, thrust_short: float, tau: Vec3, tau_applied: Vec3) -> None:
        """Conditional integration (anti-windup) after a saturated allocation.

        An integral that the saturated vehicle cannot act on only winds up: each is frozen for the step
        when its axis was not delivered *and* its growth would push the demand further out of reach
        (the integral of e enters the law with a negative sign, so integrating e moves the demand
        against e). Attitude axes: body torque delivered vs demanded (small-angle pairing of Euler
        and body axes). Position: z when the collective fell short (or over) in the direction e_z
        asks for; x and y while roll or pitch torque was not delivered (the tilt that acts on them is
        out of reach). Axes that were delivered keep integrating, so a step without saturation is
        computed exactly as without anti-windup."""
        inner, outer = self.inner, self.outer
        e = inner.error
        held = [False, False, False]
        for i in range(3):
            short = tau[i] - tau_applied[i]
            if (short > 1e-9 or short < -1e-9) and short * e[i] < 0.0:
                held[i] = True
        if held[0] or held[1] or held[2]:
            inner.hold_integrals((held[0], held[1], held[2]))
        tilt = abs(tau[0] - tau_applied[0]) > 1e-9 or abs(tau[1] - tau_applied[1]) > 1e-9
        z = (thrust_short > 1e-9 or thrust_short < -1e-9) and thrust_short * outer.error[2] > 0.0
        if tilt or z:
            outer.hold_integrals((tilt, tilt, z))


def attitude_authority(cfg: ControllerConfig, fraction: float) -> tuple[float, float]:
    """fraction of the largest roll and pitch angular accelerations [rad/s^2] the rotors give at the hover
    collective: torque l u_T / 2 (one rotor of the pair at 0, the other at twice its share), over the
    axis inertia of the controller's model."""
    tau = 0.5 * cfg.arm * cfg.mass * cfg.g
    return fraction * tau / cfg.inertia[0], fraction * tau / cfg.inertia[1]


def _finite_ref(r: Reference) -> bool:
    p, v, a = r.p, r.v, r.a
    return isfinite(p[0] + p[1] + p[2] + v[0] + v[1] + v[2] + a[0] + a[1] + a[2] + r.yaw + r.yaw_rate + r.yaw_acc)
