"""External wrench on the plant: the paper's disturbance (scenarios S4, S5) and more general ones.

Three parts, each constant once active (SI units):

- ``force_world`` f_e [N], world NED, applied at the centre of mass (S4: (0, 0, 2), adds to weight).
- ``torque_body`` [N m], body FRD.
- ``torque_euler`` tau_e [N m], the paper's *generalised* torque on the Euler coordinates
  eta = (phi, theta, psi) (S4: (0.05, 0.05, 0.05)): it is added to the right-hand side of
  M(eta) eta_dd = -C eta_d + Q^T tau_b + tau_e. Since tau_e . eta_d must equal tau . omega and
  omega = Q(eta) eta_d, the equivalent body torque is tau = Q(eta)^-T tau_e, with Q the map from
  Euler rates to body rates (rows [1, 0, -s_theta], [0, c_phi, c_theta s_phi], [0, -s_phi,
  c_theta c_phi]). It depends on the attitude, so the plant re-evaluates it at every RK4 stage.
  It is singular at theta = ±90° (gimbal lock), as the paper's model is; the plant limits
  |cos theta| to >= 1e-6 there.

Timing: the wrench is a step. It is off before ``t_start`` [s] and on from then on. With
``from_release`` (default) t_start counts from the plant's release (the paper's start: the
scenario's t = 0 is the moment the held vehicle is let go; for a plant that is never held, the
release is its initial time); otherwise t_start is plant time. It acts on the step that begins at
or after the start instant (zero-order hold over steps).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

from quav_config import ConfigError, Field, parse

__all__ = ["ExternalWrench", "NO_WRENCH", "body_torque_from_euler_torque", "body_torque_from_euler_torque_sc",
           "euler_rate_matrix", "wrench_from_table", "WRENCH_SCHEMA"]

Vec3 = tuple[float, float, float]


def _vec3(value: Sequence[float], name: str) -> Vec3:
    out = tuple(float(x) for x in value)
    if len(out) != 3 or not all(math.isfinite(x) for x in out):
        raise ValueError(f"{name} must be 3 finite numbers, got {value!r}")
    return out  # type: ignore[return-value]


@dataclass(frozen=True, slots=True)
class ExternalWrench:
    """A constant external wrench switched on at a start time (see the module doc).

    force_world [N] NED; torque_body [N m] FRD; torque_euler [N m] generalised Euler torque;
    t_start [s]; from_release: t_start is measured from the plant's release (True) or plant time.
    """

    force_world: Vec3 = (0.0, 0.0, 0.0)
    torque_body: Vec3 = (0.0, 0.0, 0.0)
    torque_euler: Vec3 = (0.0, 0.0, 0.0)
    t_start: float = 0.0
    from_release: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "force_world", _vec3(self.force_world, "force_world"))
        object.__setattr__(self, "torque_body", _vec3(self.torque_body, "torque_body"))
        object.__setattr__(self, "torque_euler", _vec3(self.torque_euler, "torque_euler"))
        if not math.isfinite(self.t_start):
            raise ValueError(f"t_start must be finite, got {self.t_start!r}")
        object.__setattr__(self, "t_start", float(self.t_start))

    @property
    def is_zero(self) -> bool:
        return not (any(self.force_world) or any(self.torque_body) or any(self.torque_euler))

    @classmethod
    def paper_s4(cls) -> "ExternalWrench":
        """Scenarios S4/S5: f_e = (0, 0, 2) N world, tau_e = (0.05, 0.05, 0.05) N m, from release."""
        return cls(force_world=(0.0, 0.0, 2.0), torque_euler=(0.05, 0.05, 0.05))


NO_WRENCH = ExternalWrench()

#: schema of a [wrench] table in a scenario file
WRENCH_SCHEMA = {
    "force_world": Field("floats", (0.0, 0.0, 0.0), length=3, doc="N, world NED, at the centre of mass"),
    "torque_body": Field("floats", (0.0, 0.0, 0.0), length=3, doc="N m, body FRD"),
    "torque_euler": Field("floats", (0.0, 0.0, 0.0), length=3,
                          doc="N m, generalised torque on (phi, theta, psi), added to M eta_dd = ..."),
    "t_start": Field("float", 0.0, doc="s, start of the step"),
    "from_release": Field("bool", True, doc="t_start counts from the release of the held vehicle"),
}


def wrench_from_table(data: Mapping[str, Any], source: str = "", prefix: str = "wrench.") -> ExternalWrench:
    """ExternalWrench from a raw TOML table; errors are ConfigError naming source and field."""
    values = parse(data, WRENCH_SCHEMA, source, prefix)
    return ExternalWrench(**values)


def euler_rate_matrix(phi: float, theta: float) -> tuple[Vec3, Vec3, Vec3]:
    """Q(eta): body rates = Q · Euler rates (ZYX). Rows [1,0,-sθ], [0,cφ,cθsφ], [0,-sφ,cθcφ]."""
    sp, cp = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    return ((1.0, 0.0, -st), (0.0, cp, ct * sp), (0.0, -sp, ct * cp))


def body_torque_from_euler_torque(tau_e: Sequence[float], phi: float, theta: float) -> Vec3:
    """Equivalent body torque Q(eta)^-T tau_e [N m] of the generalised torque tau_e."""
    return body_torque_from_euler_torque_sc(tau_e, math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta))


def body_torque_from_euler_torque_sc(tau_e: Sequence[float], sp: float, cp: float, st: float, ct: float) -> Vec3:
    """Q(eta)^-T tau_e from sin/cos of phi (sp, cp) and theta (st, ct), as read off a rotation matrix."""
    e1, e2, e3 = tau_e
    # Q^T = [[1, 0, 0], [0, cφ, -sφ], [-sθ, cθ sφ, cθ cφ]]; solve Q^T tau = tau_e.
    r = (e3 + st * e1) / ct
    return (e1, cp * e2 + sp * r, -sp * e2 + cp * r)
