"""Scenario files: what the plant changes (mass, external wrench, start) and the autopilot settings a
scenario calls for (applied by whoever starts the autopilot, as parameter overrides).

    name = "S5"
    description = "..."
    start = "paper"                  # "paper": held at the mission start until released; "ground"
    [plant]
    mass = 0.975                     # optional: the plant's mass differs from the nominal vehicle
    [plant.wrench]                   # optional: a step of external wrench (see wrench.py)
    force_world = [0.0, 0.0, 2.0]
    torque_euler = [0.05, 0.05, 0.05]
    [autopilot]                      # dotted controller settings, e.g. "estimator.feedback" = true
    "estimator.feedback" = true
    [outcome]                        # optional: thresholds of the run-outcome monitor (quav_config.outcomes)
    position_error_m = 1.0
    [[faults]]                       # optional, any number: the fault timeline (faults/catalogue.py)
    kind = "rotor_loss"
    target = "rotor1"
    onset_s = 60.0                   # from the release
    params = { loss = 0.25 }
"""
from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

from quav_config import ConfigError, Field, load_toml, parse
from quav_config.outcomes import OUTCOME_SCHEMA, OutcomeLimits

from .faults import Fault, parse_fault
from .wrench import NO_WRENCH, WRENCH_SCHEMA, ExternalWrench

MAX_TIMELINE = 64

SCHEMA = {
    "name": Field("str"),
    "description": Field("str", default=""),
    "start": Field("str", default="paper", choices=("paper", "ground")),
    "plant": {
        "mass": Field("float", default=None, lo=1e-3, hi=1e3, doc="kg; absent = the vehicle file's"),
        "wrench": WRENCH_SCHEMA,
    },
    "autopilot": Field("table", default={}),
    "outcome": OUTCOME_SCHEMA,
}


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    start: str
    mass: float | None
    wrench: ExternalWrench
    autopilot: Mapping[str, Any] = field(default_factory=dict)
    source: str = ""
    outcome: OutcomeLimits = field(default_factory=OutcomeLimits)
    faults: tuple[Fault, ...] = ()

    def vehicle_overrides(self) -> dict:
        return {} if self.mass is None else {"mass": self.mass}


def _timeline(entries: Any, source: str) -> tuple[Fault, ...]:
    if not isinstance(entries, list):
        raise ConfigError(source, "faults", "expected an array of tables ([[faults]])")
    if len(entries) > MAX_TIMELINE:
        raise ConfigError(source, "faults", f"{len(entries)} faults; at most {MAX_TIMELINE}")
    faults = tuple(parse_fault(e, f"{source}: faults[{i}]") for i, e in enumerate(entries))
    ids = [f.id for f in faults if f.id]
    if len(ids) != len(set(ids)):
        raise ConfigError(source, "faults", "two faults have the same id")
    return faults


def scenario_from_table(data: Mapping[str, Any], source: str) -> Scenario:
    data = dict(data) if isinstance(data, Mapping) else data
    faults = _timeline(data.pop("faults"), source) if isinstance(data, dict) and "faults" in data else ()
    c = parse(data, SCHEMA, source)
    w = c["plant"]["wrench"]
    wrench = ExternalWrench(**w)
    return Scenario(c["name"], c["description"], c["start"], c["plant"]["mass"],
                    NO_WRENCH if wrench.is_zero else wrench, dict(c["autopilot"]), source,
                    OutcomeLimits(**c["outcome"]), faults)


def builtin_scenarios() -> list[str]:
    root = resources.files("quav_sitl_plant") / "data" / "scenarios"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def load_scenario(name_or_path: str) -> Scenario:
    """A built-in scenario by name (S1..S5, ground) or a scenario file by path."""
    if name_or_path in builtin_scenarios():
        ref = resources.files("quav_sitl_plant") / "data" / "scenarios" / f"{name_or_path}.toml"
        return scenario_from_table(load_toml(ref), f"scenarios/{name_or_path}.toml")
    path = Path(name_or_path)
    if not path.exists():
        raise ConfigError(name_or_path, "", f"no such scenario (built-in: {', '.join(builtin_scenarios())})")
    return scenario_from_table(load_toml(path), str(path))
