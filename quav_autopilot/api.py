"""What the ground tools (``gcs_tools``) may use of the vehicle: the one module they import it through.

The vehicle's packages can then be reorganised without breaking the tools; the tools' view of the vehicle
is this list (``tests/unit/test_import_hygiene.py`` fails on any other import of ``quav_autopilot`` in
``gcs_tools``). It has four parts:

* offline flight (one process, ``gcs_tools/offline.py``): the flight controller, its configuration and
  gain profiles, the state it reads, the missions it flies, the run statistics, the control log and the
  rotor failure detection;
* missions on the wire (``gcs_tools/mission_files.py``, ``plan_files.py``, ``mission_client.py``): the
  item record, its validation and conversion to and from missions, and ``mission_items``, the module of
  MAVLink mission constants and message conversions;
* flight modes (``gcs_tools/commands.py``, ``connection.py``, ``cli.py``): the supervisor's ``Mode`` and
  ``modes``, the module of its PX4 encoding and names;
* parameters (``gcs_tools/param_client.py``, ``cli.py``): the byte-wise INT32 value helpers and the
  parameter-file reader.

Each name is imported from its module on first use (a module ``__getattr__``, PEP 562): ``quav-gcs``
needs the mode table, not the flight controller, and importing everything at start-up would triple its
start-up time (pymavlink for the parameter helpers, numpy and mcap for the control log).
"""
from __future__ import annotations

import importlib
from typing import Any

#: module -> the names re-exported from it ("" re-exports the module itself under its last name)
_EXPORTS: dict[str, tuple[str, ...]] = {
    # offline flight
    "quav_autopilot.control.cascade": ("FlightController",),
    "quav_autopilot.control.config": ("ControllerConfig", "controller_config", "load_profile"),
    "quav_autopilot.estimation.state": ("VehicleState",),
    "quav_autopilot.guidance": ("Mission", "paper_mission"),
    "quav_autopilot.guidance.mission": ("MIN_DURATION", "load_mission"),
    "quav_autopilot.telemetry.tracking_stats": ("TrackingStats",),
    "quav_autopilot.telemetry.recorder": ("ControlRecorder",),
    "quav_autopilot.runtime.rotor_fdi": ("FdiConfig", "RotorFdi"),
    # missions on the wire
    "quav_autopilot.link.mission_items": ("", "MissionItem", "MissionItemError", "position_scale"),
    "quav_autopilot.link.mission_encoding": (
        "ANGLE_SCALE", "AXIS_CODES", "AXIS_NUMBERS", "DEG_E7", "LINE_ABSOLUTE", "LINE_RELATIVE",
        "MAV_CMD_QUAV_HELIX", "MAV_CMD_QUAV_LINE", "POSITION_SCALE", "check_item", "items_from_mission",
        "mission_from_items"),
    # flight modes
    "quav_autopilot.runtime.supervisor": ("Mode",),
    "quav_autopilot.link.modes": ("",),
    # command results
    "quav_autopilot.link.mavlink_ids": ("RESULT_NAMES",),
    # parameters
    "quav_autopilot.params.wire": ("bits_int", "int_bits", "param_set_message", "value_bits"),
    "quav_autopilot.params.store": ("ParamFileError", "read_param_file"),
}

_ORIGIN: dict[str, tuple[str, str]] = {
    (name or module.rpartition(".")[2]): (module, name) for module, names in _EXPORTS.items() for name in names
}

__all__ = sorted(_ORIGIN)


def __getattr__(name: str) -> Any:
    try:
        module, attribute = _ORIGIN[name]
    except KeyError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
    loaded = importlib.import_module(module)
    value = getattr(loaded, attribute) if attribute else loaded
    globals()[name] = value          # later look-ups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
