"""Who may command the vehicle: the allowed-GCS list (MAV_GCS_ALLOW1..4), sans-IO.

ArduPilot's idea (SYSID_MYGCS with SYSID_ENFORCE) as a list of up to four system ids, parameters of the
vehicle (params.toml, field gcs.allowed_sysids). All 0 (the default): any system may command, as before.
Once one is set, these from any other system id are refused and counted (`refused`, by message type):

* COMMAND_LONG / COMMAND_INT, except the read-only queries (REQUEST_MESSAGE, GET_MESSAGE_INTERVAL,
  REQUEST_AUTOPILOT_CAPABILITIES, GET_HOME_POSITION: an observer may still connect and read)
  -> COMMAND_ACK DENIED;
* SET_MODE -> COMMAND_ACK DENIED (as DO_SET_MODE, how SET_MODE is acknowledged here and on PX4);
* mission, fence and rally writes (MISSION_COUNT, MISSION_ITEM(_INT), MISSION_CLEAR_ALL,
  MISSION_WRITE_PARTIAL_LIST) -> MISSION_ACK MAV_MISSION_DENIED; MISSION_SET_CURRENT (no answer in the
  protocol) is dropped; downloads stay open to all;
* PARAM_SET -> PARAM_VALUE with the value in force (the protocol's answer to a refused set); reads and
  the _HASH_CHECK cache handshake stay open to all.

With the list set, only a listed system's GCS HEARTBEAT keeps the link-loss failsafe (COM_DL_LOSS_T)
from firing, as ArduPilot's GCS failsafe listens to SYSID_MYGCS only: a stranger cannot hold it off.
The first refusal of each system id also goes out as one STATUSTEXT (never one per message: a
stranger's flood must not flood the ground stations' screens). A PARAM_SET of the list itself that
would leave it non-empty without the sender's own id is refused too, so an allowed GCS cannot lock
itself out in flight. The list names system ids, which any sender can claim while MAVLink signing is
off: it keeps a second ground station or a mistake from commanding, not an attacker.
"""
from __future__ import annotations

import math
import struct
from collections.abc import Callable, Iterable, Sequence

from ..params.wire import bits_int, value_bits

MAV_PARAM_TYPE_REAL32 = 9

ALLOW_PARAMS = ("MAV_GCS_ALLOW1", "MAV_GCS_ALLOW2", "MAV_GCS_ALLOW3", "MAV_GCS_ALLOW4")
COMMANDS = frozenset({"COMMAND_LONG", "COMMAND_INT"})
MISSION_WRITES = frozenset({"MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_CLEAR_ALL",
                            "MISSION_WRITE_PARTIAL_LIST", "MISSION_SET_CURRENT"})
GUARDED = COMMANDS | MISSION_WRITES | {"SET_MODE", "PARAM_SET"}
HASH_PARAM = "_HASH_CHECK"


def param_name(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0]


class Authority:
    """slots(): the values of MAV_GCS_ALLOW1..4 now (0 = unused; all 0: any system may command);
    queries: the read-only command ids."""

    def __init__(self, slots: Callable[[], Sequence[int]], queries: Iterable[int] = ()) -> None:
        self.slots = slots
        self.queries = frozenset(queries)
        self.refused: dict[str, int] = {}
        self.told: set[int] = set()         # system ids whose refusal was said once

    @property
    def allowed(self) -> frozenset:
        return frozenset(int(v) for v in self.slots() if v)

    def may_command(self, sysid: int) -> bool:
        allowed = self.allowed
        return not allowed or sysid in allowed

    @property
    def refused_total(self) -> int:
        return sum(self.refused.values())

    def refuses(self, name: str, msg, sysid: int) -> str | None:
        """Why `msg` (type `name`) from system `sysid` is refused, or None if it may act."""
        if name not in GUARDED:
            return None
        allowed = self.allowed
        if name == "PARAM_SET":
            pname = param_name(msg.param_id)
            if pname == HASH_PARAM:
                return None
            if pname in ALLOW_PARAMS and (not allowed or sysid in allowed):
                return self._lockout(pname, msg, sysid)
        if not allowed or sysid in allowed:
            return None
        if name in COMMANDS and msg.command in self.queries:
            return None
        return f"system {sysid} is not an allowed GCS (MAV_GCS_ALLOW1..4: {', '.join(map(str, sorted(allowed)))})"

    def _lockout(self, pname: str, msg, sysid: int) -> str | None:
        """A set of the list itself by a system that may command: refused if it would shut that system out."""
        value = set_value(msg)
        if value is None:
            return None                     # not a usable number: the parameter service refuses it
        after = dict(zip(ALLOW_PARAMS, self.slots()))
        after[pname] = value
        ids = {v for v in after.values() if v}
        if ids and sysid not in ids:
            return f"{pname}: refused, it would shut the sender (system {sysid}) out"
        return None

    def count(self, name: str, sysid: int) -> bool:
        """Count a refusal; True if it is this system's first (say it once)."""
        self.refused[name] = self.refused.get(name, 0) + 1
        if sysid in self.told:
            return False
        if len(self.told) < 256:
            self.told.add(sysid)
        return True


def set_value(msg) -> int | None:
    """The integer a PARAM_SET of an INT32 parameter means (byte-wise, as PX4, or C-cast: params/service.py)."""
    raw = value_bits(msg)
    bits = bits_int(raw)
    as_float = struct.unpack("<f", raw)[0]
    if msg.param_type == MAV_PARAM_TYPE_REAL32 or not 0 <= bits <= 255:
        return int(as_float) if math.isfinite(as_float) and as_float == int(as_float) else None
    return bits
