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
"""
from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

from quav_config import ConfigError, Field, load_toml, parse
from quav_config.outcomes import OUTCOME_SCHEMA, OutcomeLimits

from .wrench import NO_WRENCH, WRENCH_SCHEMA, ExternalWrench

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

    def vehicle_overrides(self) -> dict:
        return {} if self.mass is None else {"mass": self.mass}


def scenario_from_table(data: Mapping[str, Any], source: str) -> Scenario:
    c = parse(data, SCHEMA, source)
    w = c["plant"]["wrench"]
    wrench = ExternalWrench(**w)
    return Scenario(c["name"], c["description"], c["start"], c["plant"]["mass"],
                    NO_WRENCH if wrench.is_zero else wrench, dict(c["autopilot"]), source,
                    OutcomeLimits(**c["outcome"]))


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
