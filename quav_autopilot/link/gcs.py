"""The vehicle's GCS-facing MAVLink endpoint, as a sans-IO router over the GCS-side services.

`GcsLink.handle(msg, now, sender_sysid, sender_compid)` takes one decoded pymavlink message and
`GcsLink.tick(now)` drives the services; both return the pymavlink messages to send (replies are
addressed to their requester, telemetry is broadcast). `now` is the run's simulated time [s]; nothing here
reads a clock or a socket. The runner packs what comes out with `encode(msg)` (our sysid/compid and
sequence numbers) and sends it to every GCS endpoint.

The link sees the vehicle only through `vehicle` (link/snapshot.py `Orders`): one `Snapshot`, taken
at each handle/tick and again after an order, and the orders it passes on.

Identity: sysid (default 1), compid 1 (MAV_COMP_ID_AUTOPILOT1), HEARTBEAT type QUADROTOR and autopilot PX4,
modes in PX4's custom_mode encoding (`modes.py` says why and gives the table).

Incoming (messages whose target_system is neither ours nor 0, or whose target_component is neither ours
nor 0, are dropped and counted as `not_for_us`; once the allowed-GCS list MAV_GCS_ALLOW1..4 is set, the
commands, mode changes, mission/fence writes and parameter sets of other system ids are refused and
counted, `authority.py` says which and how each is answered):

* mission microservice messages -> `MissionServer` (mission_protocol.py; plan replacement becomes the
  load_plan / load_fence order, MISSION_SET_CURRENT set_current);
* COMMAND_LONG / COMMAND_INT -> `CommandServer` (commands.py: retransmissions, long-running jobs) with
  the handlers of vehicle_commands.py (arm, takeoff, modes, mission, calibration, parameter storage) and
  telemetry.py (message requests and intervals); anything else UNSUPPORTED;
* legacy SET_MODE (QGC's PX4 plugin uses it) -> like DO_SET_MODE; acknowledged as DO_SET_MODE, as PX4 does;
* PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET -> the parameter service (the seam: any object with
  `handle(msg, now, sender)` and `tick(now)`, and optionally `storage(op, now)` for PREFLIGHT_STORAGE; by
  default a read-only `ParamTable`, params.py);
* REQUEST_DATA_STREAM -> telemetry.py;
* PING requests (target 0/0) are answered to their sender, as PX4 does;
* SETUP_SIGNING (with `signing`, the link's quav_wire.signing.LinkSigning) -> `_on_setup_signing`: the
  key is taken while none is set, and once one is, only from a frame signed with it (the GCS endpoint
  has verified it; an unsigned one never gets here); from a system that may command only; all-zero key
  and timestamp 0 turn signing off (ArduPilot's and PX4's rule). It has no answer in the protocol: one
  STATUSTEXT says signing on/off/refused, never the key. Without `signing`, it is an unknown type;
* HEARTBEAT (GCS presence, `peers`; a MAV_TYPE_GCS one from a system that may command is the link-loss
  failsafe's `gcs_heartbeat`), TIMESYNC (answered as PX4 does), SYSTEM_TIME, RADIO_STATUS,
  COMMAND_ACK, STATUSTEXT: accepted without reply; anything else is counted by type as unknown.

Outgoing: the telemetry streams (streams.py gives the messages and their default rates). Supervisor
events go out as they happen: texts as STATUSTEXT, reached items as MISSION_ITEM_REACHED, current-item,
mission-state and plan changes as MISSION_CURRENT, mode and arming changes as an extra HEARTBEAT,
landed-state changes as an extra EXTENDED_SYS_STATE. What a finishing job said goes out before its
final COMMAND_ACK.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from pymavlink.dialects.v20 import common as mavlink
from quav_wire.ints import time_ns

from . import mission_items as mi
from . import modes
from .authority import ALLOW_PARAMS, Authority, param_name
from .commands import Command, CommandServer, Peer
from .fence_encoding import check_fence
from .mavlink_ids import *  # noqa: F401,F403  (the MAVLink numbers, re-exported for this module's callers)
from .mavlink_ids import (DEFAULT_CAPABILITIES, DEFAULT_SENSORS, MAV_CMD_DO_SET_MODE, MAV_COMP_ID_AUTOPILOT1, MAV_TYPE_GCS,
                          message_id,
                          MAV_RESULT_ACCEPTED, MAV_RESULT_DENIED, MAV_SEVERITY_WARNING, MSG_EXTENDED_SYS_STATE, MSG_HEARTBEAT,
                          MSG_MISSION_CURRENT)
from .mission_protocol import MissionServer
from .params import MESSAGE_TYPES as _PARAM_TYPES, ParamTable
from .snapshot import Orders, Snapshot
from .statustext import StatusText
from .streams import lla_to_ned, ned_to_lla  # noqa: F401  (re-exported)
from .telemetry import QUERY_COMMANDS, Telemetry
from .vehicle_commands import VehicleCommands

_MISSION_TYPES = MissionServer.MESSAGE_TYPES
_SILENT_TYPES = frozenset({"SYSTEM_TIME", "RADIO_STATUS", "COMMAND_ACK",
                           "STATUSTEXT", "HEARTBEAT", "TIMESYNC"})


@dataclass
class GcsConfig:
    """rates_hz: message id or name -> Hz (0 = off), merged over streams.DEFAULT_RATES_HZ.
    sensors: SYS_STATUS present/enabled bits. capabilities: AUTOPILOT_VERSION bits.
    sw_version: (major, minor, patch) in AUTOPILOT_VERSION (PX4's packing, release type).
    max_takeoff_alt: NAV_TAKEOFF above this [m above home] is DENIED.
    confirm_window_s: how long a COMMAND_LONG retransmission is answered from the first answer.
    progress_period_s: how often a long-running command repeats IN_PROGRESS [s]."""

    rates_hz: Mapping[int | str, float] = field(default_factory=dict)
    sensors: int = DEFAULT_SENSORS
    capabilities: int = DEFAULT_CAPABILITIES
    sw_version: tuple[int, int, int] = (0, 1, 0)
    max_takeoff_alt: float = 100.0
    confirm_window_s: float = 5.0
    progress_period_s: float = 0.5


class GcsLink:
    """Vehicle side of the GCS link. See the module docstring for the protocol.

    vehicle: the snapshot source and order taker (quav_autopilot.vehicle.Vehicle).
    params: the parameter service (object with handle/tick), or a table for `ParamTable` (Mapping, or
    object with `values()`), or None (empty table).
    mission: a MissionServer to use (default: one built here, checking plans with the vehicle's encoding).
    allowed_gcs: a callable giving MAV_GCS_ALLOW1..4 now (default: the parameter service's values when it
    has them, else none: any system may command).
    """

    def __init__(self, vehicle: Orders, *, sysid: int = 1, compid: int = MAV_COMP_ID_AUTOPILOT1,
                 config: GcsConfig | None = None, params: Any = None,
                 mission: MissionServer | None = None, allowed_gcs: Callable[[], Sequence[int]] | None = None,
                 signing: Any = None) -> None:
        self.orders = vehicle
        self.sysid, self.compid = sysid, compid
        self.cfg = config or GcsConfig()
        self._mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.say = StatusText(self._mav)
        self.snap: Snapshot = vehicle.snapshot()
        self._now: float | None = None     # time of the message being handled (for the mission hooks)
        if mission is None:
            # the vehicle's own mission encoding decides what it accepts (helix, line, waypoint, ...)
            from .mission_encoding import MAX_MISSION_ITEMS, validate_item
            mission = MissionServer(sysid, compid, mav=self._mav, validate=validate_item,
                                    validate_plan=self._validate_plan, capacity=MAX_MISSION_ITEMS)
        mission.on_plan_replaced = self._on_plan_replaced
        mission.on_set_current = self._on_mission_set_current
        mission.current_seq = lambda: self._refresh().status.current_seq
        self.mission = mission
        if params is not None and hasattr(params, "handle") and hasattr(params, "tick"):
            self.params = params
        else:
            self.params = ParamTable(params, mav=self._mav)
        self.telemetry = Telemetry(self._mav, self, self.cfg.rates_hz)
        self.vehicle_commands = VehicleCommands(self, storage=getattr(self.params, "storage", None))
        self.commands = CommandServer(self._mav, {**self.vehicle_commands.handlers(), **self.telemetry.handlers()},
                                      QUERY_COMMANDS, self.say, confirm_window_s=self.cfg.confirm_window_s,
                                      progress_period_s=self.cfg.progress_period_s)
        self.authority = Authority(allowed_gcs or self._allowed_from_params(), QUERY_COMMANDS)
        self._current_dirty = False        # a MISSION_CURRENT is owed (plan or current item changed)
        self.signing = signing              # quav_wire.signing.LinkSigning shared with the endpoint, or None
        self.signing_setup = {"accepted": 0, "refused": 0}
        self.peers: dict[Peer, tuple[float, int]] = {}   # HEARTBEAT senders -> (last time, MAV_TYPE)
        self._last_seq: dict[Peer, int] = {}
        # counters
        self.received = 0
        self.not_for_us = 0
        self.own_echo = 0
        self.unknown = 0
        self.unknown_types: dict[str, int] = {}
        self.silent = 0
        self.bad_packets = 0
        self.lost = 0
        self.handler_errors = 0
        self.last_error: str | None = None
        self.sent = 0
        self.sent_types: dict[str, int] = {}

    def _allowed_from_params(self) -> Callable[[], Sequence[int]]:
        store = getattr(self.params, "store", None)
        if store is None or not all(n in getattr(store, "by_name", {}) for n in ALLOW_PARAMS):
            return lambda: ()
        return lambda: [store.values[n] for n in ALLOW_PARAMS]

    # ------------------------------------------------------------------ facts the services read

    def _refresh(self) -> Snapshot:
        self.snap = self.orders.snapshot()
        return self.snap

    def mission_count(self) -> int:
        return len(self.mission.plan())

    def drop_rate(self) -> int:
        """Lost / (received + lost) in 1e-4 (SYS_STATUS.drop_rate_comm)."""
        total = self.received + self.lost
        return int(round(10000 * self.lost / total)) if total else 0

    def current_changed(self) -> None:
        """A MISSION_CURRENT is owed (it goes out with the next events, even if the seq is unchanged)."""
        self._current_dirty = True

    # ------------------------------------------------------------------ runner-facing API

    def encode(self, msg) -> bytes:
        """One outgoing message as MAVLink 2 bytes, from our sysid/compid, with our sequence number."""
        buf = msg.pack(self._mav)
        self._mav.seq = (self._mav.seq + 1) % 256
        return buf

    def count_bad_packet(self, n: int = 1) -> None:
        """Count datagrams or frames that could not be parsed (SYS_STATUS.errors_comm)."""
        self.bad_packets += n

    def message(self, msgid: int | str, now: float):
        """One message (a stream's or an on-request one) built from a fresh snapshot, or None."""
        self._refresh()
        return self.telemetry.build(message_id(msgid), now)

    def interval_us(self, msgid: int | str) -> int | None:
        """Current interval of a stream [us]; None when disabled; KeyError when not a stream."""
        return self.telemetry.table.interval_us(msgid)

    def set_interval(self, msgid: int | str, interval_us: float) -> bool:
        """Set a stream's interval: > 0 us, -1 disable, 0 back to the default. False if not a stream."""
        return self.telemetry.table.set_interval(msgid, interval_us)

    @property
    def commands_by_result(self) -> dict[str, int]:
        return self.commands.by_result

    @property
    def commands_repeated(self) -> int:
        return self.commands.repeated

    @property
    def link_stats(self) -> dict:
        """Counters for logging (plain JSON-able values)."""
        return {
            "received": self.received,
            "not_for_us": self.not_for_us,
            "own_echo": self.own_echo,
            "unknown": self.unknown,
            "unknown_types": dict(self.unknown_types),
            "silent": self.silent,
            "bad_packets": self.bad_packets,
            "lost": self.lost,
            "drop_rate_comm": self.drop_rate(),
            "handler_errors": self.handler_errors,
            "last_error": self.last_error,
            "commands": dict(self.commands.by_result),
            "commands_repeated": self.commands.repeated,
            "sent": self.sent,
            "sent_types": dict(self.sent_types),
            "peers": {f"{s}/{c}": t for (s, c), (t, _) in self.peers.items()},
            "refused_not_allowed": dict(self.authority.refused),
            "setup_signing": dict(self.signing_setup),
        }

    # ------------------------------------------------------------------ input

    def handle(self, msg, now: float, sender_sysid: int | None = None,
               sender_compid: int | None = None) -> list:
        """Process one decoded message; the sender defaults to the message header's ids."""
        self.received += 1
        name = msg.get_type()
        if name == "BAD_DATA":
            self.bad_packets += 1
            return []
        hdr = (msg.get_srcSystem(), msg.get_srcComponent())
        src = (hdr[0] if sender_sysid is None else sender_sysid,
               hdr[1] if sender_compid is None else sender_compid)
        self._track_loss(hdr, msg)
        if src == (self.sysid, self.compid):
            self.own_echo += 1
            return []
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        if ts not in (0, self.sysid) or tc not in (0, self.compid):
            self.not_for_us += 1
            return []
        self._now = now
        self._refresh()
        why = self.authority.refuses(name, msg, src[0])
        if why is not None:
            return self._sending(self._refuse(name, msg, src, why))
        try:
            out = self._dispatch(name, msg, now, src)
        except Exception as exc:   # untrusted input must never take the vehicle down
            self.handler_errors += 1
            self.last_error = f"{name}: {exc!r}"
            out = []
            if name in ("COMMAND_LONG", "COMMAND_INT"):
                out = self.commands.failed(msg.command, src)
        # what the vehicle said while handling it (a refusal's reason) goes out before the answer, so a GCS
        # that stops listening at the answer has it (as a finishing job's text precedes its final ACK)
        out[:0] = self._events_out(now, True)
        return self._sending(out)

    def _dispatch(self, name: str, msg, now: float, src: Peer) -> list:
        if name in ("COMMAND_LONG", "COMMAND_INT"):
            return self.commands.handle(Command.from_message(msg), now, src)
        if name in _MISSION_TYPES:
            return self.mission.handle(msg, now, src)
        if name in _PARAM_TYPES:
            return self.params.handle(msg, now, src)
        if name == "SET_MODE":
            return self._on_set_mode(msg, now, src)
        if name == "REQUEST_DATA_STREAM":
            return self.telemetry.data_streams(msg)
        if name == "PING":
            self.silent += 1
            if msg.target_system == 0 and msg.target_component == 0:    # a request: answer the sender
                return [self._mav.ping_encode(msg.time_usec, msg.seq, src[0], src[1])]
            return []
        if name in _SILENT_TYPES:
            self.silent += 1
            if name == "HEARTBEAT":
                self.peers[src] = (now, msg.type)
                if msg.type == MAV_TYPE_GCS and self.authority.may_command(src[0]):
                    self.orders.gcs_heartbeat(now)      # only an allowed GCS keeps the link "up" (ArduPilot's rule)
            elif name == "TIMESYNC" and msg.tc1 == 0:   # a request: answer with our time [ns]
                return [self._mav.timesync_encode(time_ns(now), msg.ts1)]
            return []
        if name == "SETUP_SIGNING" and self.signing is not None:
            return self._on_setup_signing(msg, src)
        self.unknown += 1
        self.unknown_types[name] = self.unknown_types.get(name, 0) + 1
        return []

    def _on_setup_signing(self, msg, src: Peer) -> list:
        """A key from a GCS (see the module docstring for who may give one); answered by one STATUSTEXT."""
        sig = self.signing
        if not self.authority.may_command(src[0]):
            self.signing_setup["refused"] += 1
            first = self.authority.count("SETUP_SIGNING", src[0])      # said once per system id
            return self.say(f"signing setup refused: system {src[0]} is not an allowed GCS",
                            MAV_SEVERITY_WARNING) if first else []
        if sig.key is not None and not msg.get_signed():
            self.signing_setup["refused"] += 1
            return self.say("signing setup refused: a key is set, send it signed with that key", MAV_SEVERITY_WARNING)
        try:
            on = sig.set_key(bytes(msg.secret_key), int(msg.initial_timestamp))
        except ValueError:
            self.signing_setup["refused"] += 1
            return self.say("signing setup refused: not a 32-byte key", MAV_SEVERITY_WARNING)
        self.signing_setup["accepted"] += 1
        return self.say(f"signing {'on' if on else 'off'} (key from system {src[0]})", MAV_SEVERITY_INFO)

    def _refuse(self, name: str, msg, src: Peer, why: str) -> list:
        """A guarded message the sender may not send (authority.py): counted, answered as its protocol
        answers a refusal; the reason said once per system id."""
        out: list = []
        if name in ("COMMAND_LONG", "COMMAND_INT"):
            self.commands.count(MAV_RESULT_DENIED)
            out.append(self.commands.ack(msg.command, MAV_RESULT_DENIED, src))
        elif name == "SET_MODE":
            self.commands.count(MAV_RESULT_DENIED)
            out.append(self.commands.ack(MAV_CMD_DO_SET_MODE, MAV_RESULT_DENIED, src))
        elif name == "PARAM_SET":
            index = self._param_index(msg.param_id)
            if index is not None:
                out.append(self.params.value_message(index))
        elif name != "MISSION_SET_CURRENT":
            out.append(self._mav.mission_ack_encode(src[0], src[1], mi.MAV_MISSION_DENIED,
                                                    getattr(msg, "mission_type", 0)))
        first = self.authority.count(name, src[0])
        allowed = self.authority.allowed
        if first or not allowed or src[0] in allowed:      # a stranger's flood is said once; a lock-out each time
            out.extend(self.say(why, MAV_SEVERITY_WARNING))
        return out

    def _param_index(self, raw) -> int | None:
        store = getattr(self.params, "store", None)
        name = param_name(raw)
        if store is None or not hasattr(self.params, "value_message") or name not in store.by_name:
            return None
        return store.index(name)

    def _on_set_mode(self, msg, now: float, src: Peer) -> list:
        main, sub = modes.unpack(msg.custom_mode)
        result, reason, _ = self.vehicle_commands.mode_request(msg.base_mode, main, sub, now)
        self.commands.count(result)
        out = [self.commands.ack(MAV_CMD_DO_SET_MODE, result, src)]
        if result != MAV_RESULT_ACCEPTED and reason:
            out.extend(self.say(reason, MAV_SEVERITY_WARNING))
        return out

    def _track_loss(self, hdr: Peer, msg) -> None:
        if hdr[0] == 0:            # never packed (built in-process): no sequence number
            return
        seq = msg.get_seq()
        last = self._last_seq.get(hdr)
        self._last_seq[hdr] = seq
        if last is not None:
            gap = (seq - last - 1) % 256
            if gap < 128:          # larger gaps are duplicates or reordering, not loss
                self.lost += gap

    # ------------------------------------------------------------------ mission server hooks

    def _validate_plan(self, mission_type: int, items) -> int:
        if mission_type == mi.MAV_MISSION_TYPE_FENCE:
            problem = check_fence(items, self.snap.home.lla[:2])
            if problem is not None:
                self.orders.say(f"fence refused: {problem[1]}", MAV_SEVERITY_WARNING)
                return problem[0]
            return mi.MAV_MISSION_ACCEPTED
        from .mission_encoding import server_validate_plan
        return server_validate_plan(mission_type, items)

    def _on_plan_replaced(self, mission_type: int, items) -> None:
        if mission_type == mi.MAV_MISSION_TYPE_FENCE:
            self.orders.load_fence(list(items))
        elif mission_type == mi.MAV_MISSION_TYPE_MISSION:
            self.orders.load_plan(list(items))
            self._current_dirty = True

    def _on_mission_set_current(self, seq: int) -> bool:
        ok = self.orders.set_current(seq, self._now)
        if ok:
            self._current_dirty = True     # MISSION_CURRENT goes out even if seq was current already
        return ok

    # ------------------------------------------------------------------ output

    def tick(self, now: float) -> list:
        """Messages due at `now`: protocol retries, supervisor events, then the streams that are due."""
        self._refresh()
        out = self.mission.tick(now)
        jobs = bool(self.commands.jobs)
        answers = self.commands.tick(now) if jobs else []
        out.extend(self.params.tick(now))
        # what a job said while finishing (its result text) goes out before the job's final ACK
        out.extend(self._events_out(now, jobs))
        out.extend(answers)
        out.extend(self.telemetry.due(now, {m.get_msgId() for m in out}))
        return self._sending(out)

    def _sending(self, out: list) -> list:
        for m in out:
            name = m.get_type()
            self.sent_types[name] = self.sent_types.get(name, 0) + 1
        self.sent += len(out)
        return out

    def _events_out(self, now: float, acted: bool) -> list:
        """The supervisor's events since the last call, as messages, on a fresh snapshot when there are
        any or the link `acted` (passed orders on: they may change the status without an event)."""
        events = self.orders.take_events()
        if events or acted:
            self._refresh()
        out: list = []
        heartbeat = ext_state = False
        current, self._current_dirty = self._current_dirty, False
        for ev in events:
            kind = ev.kind
            if kind == "text":
                out.extend(self.say(str(ev.value), ev.severity))
            elif kind == "reached":
                out.append(self._mav.mission_item_reached_encode(int(ev.value)))
            elif kind in ("current", "mission_done"):
                current = True
            elif kind == "mode":
                heartbeat = current = True
            elif kind == "armed":
                heartbeat = True
            elif kind == "landed":
                ext_state = True
        for due, msgid in ((heartbeat, MSG_HEARTBEAT), (ext_state, MSG_EXTENDED_SYS_STATE),
                           (current, MSG_MISSION_CURRENT)):
            if due:
                out.append(self.telemetry.build(msgid, now))
        return out
