"""The controller's configuration: schema, defaults (package data controller.toml) and loading."""
from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from typing import Any, Mapping

from quav_config import ConfigError, Field, apply_overrides, load_toml, parse

from .ismc import SlidingGains

_POS = dict(lo=0.0)


def _vec(doc: str, lo: float | None = 0.0, hi: float | None = None) -> Field:
    return Field("floats", length=3, lo=lo, hi=hi, doc=doc)


def _loop(axes: str) -> dict:
    return {
        "lambda1": _vec(f"tanh gain, {axes}", lo=0.0, hi=1e6),
        "lambda2": _vec(f"linear reaching gain, {axes}", lo=0.0, hi=1e6),
        "k1": _vec(f"proportional surface gain, {axes}", lo=0.0, hi=1e6),
        "k2": _vec(f"integral surface gain, {axes}", lo=0.0, hi=1e6),
        "epsilon": Field("floats", default=(1.0, 1.0, 1.0), length=3, lo=1e-9, hi=1e6,
                         doc=f"tanh boundary-layer width, {axes}"),
    }


SCHEMA = {
    "model": {
        "mass": Field("float", lo=1e-3, hi=1e3, doc="kg"),
        "g": Field("float", default=9.81, lo=0.0, hi=100.0, doc="m/s^2"),
        "inertia": Field("str", default="as-simulated", choices=("table", "as-simulated")),
        "inertia_sets": {
            "table": Field("floats", length=3, lo=1e-9, hi=1e3, doc="kg m^2"),
            "as-simulated": Field("floats", length=3, lo=1e-9, hi=1e3, doc="kg m^2"),
        },
        "c_t": Field("float", lo=1e-12, hi=1.0, doc="N s^2/rad^2"),
        "c_q": Field("float", lo=1e-12, hi=1.0, doc="N m s^2/rad^2"),
        "arm": Field("float", lo=1e-3, hi=10.0, doc="m"),
    },
    "rates": {
        "control_hz": Field("float", default=1000.0, lo=50.0, hi=10000.0, doc="Hz"),
        "outer_divider": Field("int", default=1, lo=1, hi=100),
    },
    "outer": {**_loop("x y z"),
              "max_tilt": Field("float", default=3.2, lo=0.05, hi=3.2,
                                doc="rad, largest tilt the position loop may ask for (>= 1.5: no limit)"),
              "max_feedback_acc": Field("float", default=1e9, lo=0.01, hi=1e9,
                                        doc="m/s^2, bound of the horizontal feedback acceleration (>= 1e6: none)")},
    "inner": _loop("roll pitch yaw"),
    "reference_filter": {
        "kind": Field("str", default="difference", choices=("difference", "filter", "feedforward", "shaped")),
        "omega_n": Field("float", default=300.0, lo=1.0, hi=1e5, doc="rad/s"),
        "zeta": Field("float", default=1.0, lo=0.05, hi=10.0),
        "max_rate": Field("float", default=3.0, lo=0.01, hi=1e6, doc="rad/s, limit of phi_d/theta_d rates"),
        "max_acc": Field("float", default=30.0, lo=0.01, hi=1e9, doc="rad/s^2, limit of their accelerations"),
        "authority": Field("float", default=0.5, lo=0.01, hi=1.0,
                           doc='"shaped": acceleration limits as this fraction of the hover roll/pitch authority'),
    },
    "estimator": {
        "coefficients": Field("floats", default=(100.0,), lo=1e-9, hi=1e12, doc="c0..c_{r-1}"),
        "force_scale": Field("float", default=1.0, lo=0.01, hi=100.0,
                             doc="the force channel's filter is G(s/k): its poles k times the torque's"),
        "feedback": Field("bool", default=False),
        "torque_model": Field("str", default="corrected", choices=("corrected", "paper")),
    },
    "mixer": {
        "omega_min": Field("float", default=0.0, lo=0.0, hi=1e4, doc="rad/s"),
        "omega_max": Field("float", default=1000.0, lo=1.0, hi=1e4, doc="rad/s"),
        "anti_windup": Field("bool", default=True,
                             doc="freeze the ISMC integrals an unreachable demand would wind up"),
    },
    "fault_detection": {     # runtime/rotor_fdi.py: read from the raw table by the autopilot
        "enabled": Field("bool", default=True, doc="run the rotor failure detector in flight"),
        "action": Field("int", default=0, lo=0, hi=3,
                        doc="on a rotor failure: 0 announce, 1 continue with the estimator fed back, 2 land, "
                            "3 terminate"),
        "rate_hz": Field("float", default=100.0, lo=10.0, hi=10000.0, doc="Hz of vehicle time"),
    },
}


@dataclass(frozen=True)
class ControllerConfig:
    mass: float
    g: float
    inertia_name: str
    inertia: tuple[float, float, float]
    c_t: float
    c_q: float
    arm: float
    control_hz: float
    outer_divider: int
    outer: SlidingGains
    inner: SlidingGains
    filter_kind: str
    filter_omega_n: float
    filter_zeta: float
    filter_max_rate: float
    filter_max_acc: float
    filter_authority: float
    estimator_coefficients: tuple[float, ...]
    estimator_force_scale: float
    estimator_feedback: bool
    torque_model: str
    omega_min: float
    omega_max: float
    max_tilt: float
    max_feedback_acc: float
    anti_windup: bool
    raw: Mapping[str, Any]

    @property
    def dt(self) -> float:
        return 1.0 / self.control_hz


def default_table() -> dict:
    return load_toml(resources.files("quav_autopilot.data").joinpath("controller.toml"))


def controller_config(data: Mapping[str, Any] | None = None, source: str = "controller.toml",
                      overrides: Mapping[str, Any] | None = None) -> ControllerConfig:
    """Build the configuration from a raw table (default: the packaged controller.toml) and
    dotted overrides such as {"estimator.feedback": True, "model.inertia": "table"}."""
    raw = default_table() if data is None else dict(data)
    if overrides:
        raw = apply_overrides(raw, overrides)
    c = parse(raw, SCHEMA, source)
    raw = _with_defaults(raw, SCHEMA)
    m = c["model"]
    if c["mixer"]["omega_min"] >= c["mixer"]["omega_max"]:
        raise ConfigError(source, "mixer.omega_min", "must be below mixer.omega_max")
    gains = lambda t: SlidingGains(t["lambda1"], t["lambda2"], t["k1"], t["k2"], t["epsilon"])  # noqa: E731
    return ControllerConfig(
        mass=m["mass"], g=m["g"], inertia_name=m["inertia"], inertia=m["inertia_sets"][m["inertia"]],
        c_t=m["c_t"], c_q=m["c_q"], arm=m["arm"],
        control_hz=c["rates"]["control_hz"], outer_divider=c["rates"]["outer_divider"],
        outer=gains(c["outer"]), inner=gains(c["inner"]),
        filter_kind=c["reference_filter"]["kind"], filter_omega_n=c["reference_filter"]["omega_n"],
        filter_zeta=c["reference_filter"]["zeta"], filter_max_rate=c["reference_filter"]["max_rate"],
        filter_max_acc=c["reference_filter"]["max_acc"], filter_authority=c["reference_filter"]["authority"],
        estimator_coefficients=c["estimator"]["coefficients"], estimator_force_scale=c["estimator"]["force_scale"],
        estimator_feedback=c["estimator"]["feedback"], torque_model=c["estimator"]["torque_model"],
        omega_min=c["mixer"]["omega_min"], omega_max=c["mixer"]["omega_max"],
        max_tilt=c["outer"]["max_tilt"], max_feedback_acc=c["outer"]["max_feedback_acc"], anti_windup=c["mixer"]["anti_windup"], raw=raw,
    )


def _with_defaults(raw: Mapping[str, Any], schema: Mapping[str, Any]) -> dict:
    """raw with every optional field it leaves out set to its schema default (lists as lists), so the
    table logged and served as parameters is the effective configuration."""
    out = dict(raw)
    for key, spec in schema.items():
        if isinstance(spec, Field):
            if key not in out and not spec.required and spec.default is not None:
                d = spec.default
                out[key] = list(d) if isinstance(d, tuple) else (dict(d) if isinstance(d, dict) else d)
        elif isinstance(out.get(key, {}), Mapping):
            out[key] = _with_defaults(out.get(key, {}), spec)
    return out


def load_controller_config(path: str, overrides: Mapping[str, Any] | None = None) -> ControllerConfig:
    return controller_config(load_toml(path), str(path), overrides)


PROFILE_SCHEMA = {"description": Field("str", default=""), "overrides": Field("table", default={})}


def profile_names() -> list[str]:
    root = resources.files("quav_autopilot.data").joinpath("profiles")
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def load_profile(name_or_path: str) -> dict:
    """Dotted controller overrides of a gain profile: a packaged one (paper, robust) or a TOML file
    with [overrides]; checked when applied (a bad field names the profile file)."""
    from pathlib import Path

    if name_or_path in profile_names():
        ref = resources.files("quav_autopilot.data").joinpath("profiles", f"{name_or_path}.toml")
        source = f"profiles/{name_or_path}.toml"
        data = load_toml(ref)
    else:
        if not Path(name_or_path).exists():
            raise ConfigError(name_or_path, "", f"no such profile (packaged: {', '.join(profile_names())})")
        source, data = name_or_path, load_toml(name_or_path)
    c = parse(data, PROFILE_SCHEMA, source)
    over = dict(c["overrides"])
    controller_config(overrides=over, source=source)      # fail early, naming the profile
    return over
