"""Flight modes on the GCS link: the Supervisor's modes in PX4's HEARTBEAT/DO_SET_MODE encoding.

Why the vehicle says it is PX4 (``HEARTBEAT.autopilot = MAV_AUTOPILOT_PX4``) and encodes its modes the way
PX4 does: a ground station picks its firmware plugin from ``HEARTBEAT.autopilot`` and only shows and sets
modes of stacks it knows. A generic autopilot (MAV_AUTOPILOT_GENERIC) gets no mode names in
QGroundControl or MAVProxy and no flight-mode telemetry in MAVSDK. Our five modes are, by meaning, five of
PX4's AUTO sub-modes, so borrowing PX4's table costs nothing and buys, unchanged:

* MAVSDK: ``telemetry.flight_mode()`` decodes PX4's custom_mode natively; ``action.hold()``,
  ``mission_raw.start_mission()`` / ``mission.start_mission()`` send DO_SET_MODE with PX4's main/sub modes
  (Hold = AUTO.LOITER, Mission = AUTO.MISSION); the PX4 test suite (``AutopilotTester``) works as is.
* QGroundControl: its PX4 plugin shows and sets Hold, Mission, Return, Land and Takeoff (it sends the
  legacy SET_MODE message with the packed custom_mode).
* MAVProxy / pymavlink: ``mavutil.mode_string_v10`` names the mode through ``interpret_px4_mode``, and
  ``mavutil.px4_map`` is the table ``mode NAME`` looks names up in. Its names carry no ``AUTO.`` prefix:
  pymavlink 2.4.50 knows "LOITER", "MISSION", "RTL", "LAND", "TAKEOFF" (plus manual/offboard modes we do
  not implement), and ``mavfile.set_mode("LOITER")`` sends DO_SET_MODE(p1 = 29, p2 = 4, p3 = 3).
  Caveat found while checking: MAVProxy's ``mode`` command passes ``px4_map[NAME]`` (a (base, main, sub)
  tuple) to ``mavfile.set_mode``, which in pymavlink 2.4.50 puts the tuple into param1 and fails to pack
  (``struct.error``) before anything is sent. The vehicle side is right either way; from MAVProxy use
  ``long DO_SET_MODE 29 4 3`` (or ``rtl``/``takeoff``/``arm throttle``, which are plain commands).

PX4's encoding (``px4_custom_mode.h``): ``custom_mode = main_mode << 16 | sub_mode << 24`` (bytes 2 and 3;
bytes 0-1 reserved, ignored on decode); main AUTO = 4 with sub-modes READY 1, TAKEOFF 2, LOITER 3,
MISSION 4, RTL 5, LAND 6. ``HEARTBEAT.base_mode`` = CUSTOM_MODE_ENABLED | AUTO | GUIDED | STABILIZE (= 29)
for every AUTO mode, as PX4's commander and ``mavutil.px4_map`` do, plus SAFETY_ARMED (128) when armed.
Mode identity is in custom_mode only (pymavlink ignores base_mode for PX4, as does PX4 itself).

| Supervisor mode | PX4 / MAVSDK     | pymavlink, MAVProxy | QGC     | main | sub | custom_mode |
|-----------------|------------------|---------------------|---------|------|-----|-------------|
| HOLD            | AUTO.LOITER      | LOITER              | Hold    | 4    | 3   | 0x03040000  |
| TAKEOFF         | AUTO.TAKEOFF     | TAKEOFF             | Takeoff | 4    | 2   | 0x02040000  |
| MISSION         | AUTO.MISSION     | MISSION             | Mission | 4    | 4   | 0x04040000  |
| LAND            | AUTO.LAND        | LAND                | Land    | 4    | 6   | 0x06040000  |
| RTL             | AUTO.RTL         | RTL                 | Return  | 4    | 5   | 0x05040000  |

Incoming DO_SET_MODE / SET_MODE: the SAFETY_ARMED and other base flags are ignored (arming goes through
COMPONENT_ARM_DISARM, as in PX4); CUSTOM_MODE_ENABLED must be set, otherwise the request is not a mode we
can name. Any other PX4 mode (MANUAL, POSCTL, OFFBOARD, AUTO.READY, ...) decodes to None.
"""
from __future__ import annotations

from pymavlink.dialects.v20 import common as _mavlink

from ..runtime.supervisor import Mode

# MAV_MODE_FLAG (common.xml, from pymavlink)
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = _mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
MAV_MODE_FLAG_TEST_ENABLED = _mavlink.MAV_MODE_FLAG_TEST_ENABLED
MAV_MODE_FLAG_AUTO_ENABLED = _mavlink.MAV_MODE_FLAG_AUTO_ENABLED
MAV_MODE_FLAG_GUIDED_ENABLED = _mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
MAV_MODE_FLAG_STABILIZE_ENABLED = _mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
MAV_MODE_FLAG_HIL_ENABLED = _mavlink.MAV_MODE_FLAG_HIL_ENABLED
MAV_MODE_FLAG_MANUAL_INPUT_ENABLED = _mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
MAV_MODE_FLAG_SAFETY_ARMED = _mavlink.MAV_MODE_FLAG_SAFETY_ARMED

#: base_mode flags of PX4's AUTO modes (pymavlink's ``auto_mode_flags`` | CUSTOM_MODE_ENABLED = 29).
AUTO_FLAGS = (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MAV_MODE_FLAG_AUTO_ENABLED
              | MAV_MODE_FLAG_GUIDED_ENABLED | MAV_MODE_FLAG_STABILIZE_ENABLED)

# px4_custom_mode.h
PX4_MAIN_MODE_MANUAL = 1
PX4_MAIN_MODE_ALTCTL = 2
PX4_MAIN_MODE_POSCTL = 3
PX4_MAIN_MODE_AUTO = 4
PX4_MAIN_MODE_ACRO = 5
PX4_MAIN_MODE_OFFBOARD = 6
PX4_MAIN_MODE_STABILIZED = 7

PX4_SUB_MODE_AUTO_READY = 1
PX4_SUB_MODE_AUTO_TAKEOFF = 2
PX4_SUB_MODE_AUTO_LOITER = 3
PX4_SUB_MODE_AUTO_MISSION = 4
PX4_SUB_MODE_AUTO_RTL = 5
PX4_SUB_MODE_AUTO_LAND = 6

#: Supervisor mode -> (PX4 main mode, PX4 sub-mode)
PX4_MODES: dict[Mode, tuple[int, int]] = {
    Mode.HOLD: (PX4_MAIN_MODE_AUTO, PX4_SUB_MODE_AUTO_LOITER),
    Mode.TAKEOFF: (PX4_MAIN_MODE_AUTO, PX4_SUB_MODE_AUTO_TAKEOFF),
    Mode.MISSION: (PX4_MAIN_MODE_AUTO, PX4_SUB_MODE_AUTO_MISSION),
    Mode.LAND: (PX4_MAIN_MODE_AUTO, PX4_SUB_MODE_AUTO_LAND),
    Mode.RTL: (PX4_MAIN_MODE_AUTO, PX4_SUB_MODE_AUTO_RTL),
}
_BY_MAIN_SUB = {v: k for k, v in PX4_MODES.items()}

#: PX4's own names (MAVSDK's flight modes, PX4 logs and console).
PX4_NAMES: dict[Mode, str] = {
    Mode.HOLD: "AUTO.LOITER", Mode.TAKEOFF: "AUTO.TAKEOFF", Mode.MISSION: "AUTO.MISSION",
    Mode.LAND: "AUTO.LAND", Mode.RTL: "AUTO.RTL",
}
#: The keys of pymavlink's ``mavutil.px4_map`` (what ``interpret_px4_mode`` returns, MAVProxy's names).
MAVUTIL_NAMES: dict[Mode, str] = {
    Mode.HOLD: "LOITER", Mode.TAKEOFF: "TAKEOFF", Mode.MISSION: "MISSION",
    Mode.LAND: "LAND", Mode.RTL: "RTL",
}
#: What QGroundControl's PX4 plugin shows.
QGC_NAMES: dict[Mode, str] = {
    Mode.HOLD: "Hold", Mode.TAKEOFF: "Takeoff", Mode.MISSION: "Mission",
    Mode.LAND: "Land", Mode.RTL: "Return",
}
_BY_NAME = {name.upper(): mode for table in (PX4_NAMES, MAVUTIL_NAMES, QGC_NAMES)
            for mode, name in table.items()}
_BY_NAME.update({m.name: m for m in Mode})      # HOLD, TAKEOFF, MISSION, LAND, RTL


def pack(main_mode: int, sub_mode: int = 0) -> int:
    """PX4 custom_mode of (main, sub): main in byte 2, sub in byte 3."""
    return ((int(main_mode) & 0xFF) << 16) | ((int(sub_mode) & 0xFF) << 24)


def unpack(custom_mode: int) -> tuple[int, int]:
    """(main, sub) of a PX4 custom_mode (bytes 0-1 are ignored)."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def encode(mode: Mode, armed: bool = False) -> tuple[int, int]:
    """(HEARTBEAT base_mode flags, custom_mode) of a Supervisor mode."""
    main, sub = PX4_MODES[Mode(mode)]
    base = AUTO_FLAGS if main == PX4_MAIN_MODE_AUTO else MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if armed:
        base |= MAV_MODE_FLAG_SAFETY_ARMED
    return base, pack(main, sub)


def decode(custom_mode: int) -> Mode | None:
    """The Supervisor mode a PX4 custom_mode names, or None if it is not one of ours."""
    return from_main_sub(*unpack(int(custom_mode)))


def from_main_sub(main_mode: int, sub_mode: int) -> Mode | None:
    """The Supervisor mode of PX4 (main, sub) as DO_SET_MODE param2/param3 carry them, or None."""
    return _BY_MAIN_SUB.get((int(main_mode), int(sub_mode)))


def name(mode: Mode) -> str:
    """PX4's name of a mode ("AUTO.LOITER")."""
    return PX4_NAMES[Mode(mode)]


def from_name(text: str) -> Mode | None:
    """A mode by any of its names (PX4, pymavlink/MAVProxy, QGC, ours), case-insensitive."""
    return _BY_NAME.get(text.strip().upper())
