"""A ground station's MAVLink connection to one vehicle, on the vehicle's clock.

The vehicle sends telemetry to our UDP port (like QGroundControl's 14550); we learn its address from
its first datagram and answer there, with a GCS HEARTBEAT (MAV_TYPE_GCS) at once and then every second
of vehicle time, as QGC and MAVProxy do (the vehicle streams only to configured remotes and to senders
of a HEARTBEAT, quav_autopilot/gcs_endpoint.py; its GCS link-loss failsafe watches these heartbeats).
``heartbeat_period_s=None`` sends none: a watcher such as quav-sitl's flight monitor is not a ground
station whose silence should count as a lost link. Every wait is bounded in the vehicle's time (time_boot_ms of its
messages: simulated time in lockstep), so a test or a script behaves the same at any speed factor; a
wall-clock cap only guards against a vehicle that has stopped talking altogether.

Signing (`signing_key`, 32 bytes): pymavlink's own signing signs what we send (link id 0, timestamps
from UTC now, then +1 per frame and never behind the vehicle's) and checks what we receive; unsigned
or badly signed frames from the vehicle are dropped and counted (`signing_refused`). Without a key,
`vehicle_signs` tells that the vehicle signs (it then refuses what we send unsigned).
"""
from __future__ import annotations

import os
import socket
import time
from typing import Callable, Iterable

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from quav_autopilot.api import MissionItem, Mode, modes  # noqa: E402

from quav_wire.codec import pymavlink_crc_table  # noqa: E402
from quav_wire.framing import FrameParser  # noqa: E402

from .mission_client import MissionClient  # noqa: E402
from .param_client import ParamClient, ParamValue, decode_value, encode_set  # noqa: E402

GCS_SYSID, GCS_COMPID = 255, 190


#: s of vehicle time a refused parameter set waits for the vehicle's STATUSTEXT saying why.
REFUSAL_TEXT_WAIT_S = 1.0


class LinkLost(RuntimeError):
    """The vehicle sent nothing for the wall-clock cap."""


class CommandFailed(RuntimeError):
    """No (final) answer, or `result`; `in_progress`: it had answered IN_PROGRESS, then went quiet."""

    def __init__(self, command: int, result: int | None, text: str = "", in_progress: bool = False):
        self.command, self.result, self.in_progress = command, result, in_progress
        from quav_autopilot.api import RESULT_NAMES
        name = "no answer" if result is None else RESULT_NAMES.get(result, str(result))
        super().__init__(f"command {command}: {name}" + (f" ({text})" if text else ""))


class VehicleConnection:
    def __init__(self, listen: tuple[str, int] = ("127.0.0.1", 14550), target_system: int = 1,
                 target_component: int = 1, sysid: int = GCS_SYSID, compid: int = GCS_COMPID,
                 silence_cap_s: float = 30.0, heartbeat_period_s: float | None = 1.0,
                 signing_key: bytes | None = None):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(listen)
        self.sock.settimeout(0.05)
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.signing_refused = 0         # frames of the vehicle refused by the signature check
        self.vehicle_signs = False       # a signed frame from the vehicle was heard
        if signing_key is not None:
            from quav_wire.signing import timestamp_of_unix
            sig = self.mav.signing
            sig.secret_key, sig.sign_outgoing, sig.link_id = bytes(signing_key), True, 0
            sig.timestamp = timestamp_of_unix(time.time())
        self.frames = FrameParser(decode=False, extra_messages=pymavlink_crc_table(), pass_unknown=False)
        self.target = (target_system, target_component)
        self.vehicle_addr: tuple[str, int] | None = None
        self.silence_cap_s = silence_cap_s
        self.vehicle_time = 0.0          # s, from the vehicle's time_boot_ms
        self.heartbeat = None
        self.latest: dict[str, object] = {}
        self.texts: list[tuple[float, int, str]] = []
        self._chunks: dict[int, list[str]] = {}      # STATUSTEXT chunks of texts not yet complete, by id
        self.reached: list[int] = []
        self.acks: list = []
        self.debug: dict[str, tuple[float, float, float]] = {}   # DEBUG_VECT by name (POS_ERR, F_HAT, ...)
        self._listeners: list[Callable] = []
        self._last_rx = time.monotonic()
        self.heartbeat_period_s = heartbeat_period_s   # None: send none (a watcher, not a ground station)
        self._next_heartbeat: float | None = None   # vehicle time of our next HEARTBEAT (None: none sent)
        self.check: Callable[[], str | None] | None = None   # returns a reason to give up (e.g. a dead process)

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    def close(self) -> None:
        self.sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ------------------------------------------------------------------ receive

    def pump(self, wall_timeout: float = 0.05) -> list:
        """Receive what is waiting (up to wall_timeout for the first datagram); returns the messages."""
        out = []
        self.sock.settimeout(wall_timeout)
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (socket.timeout, BlockingIOError):
                break
            self.sock.settimeout(0.0)
            self._last_rx = time.monotonic()
            for frame in self.frames.feed(data):       # per datagram: garbage never swallows the next
                if frame.sysid != self.target[0]:
                    continue
                if frame.signed:
                    self.vehicle_signs = True
                try:
                    m = self.mav.decode(bytearray(frame.raw))
                except mavlink.MAVError as exc:
                    if "signature" in str(exc):
                        self.signing_refused += 1
                    continue
                except Exception:  # noqa: BLE001 - pymavlink raises assorted errors on bad payloads
                    continue
                if self.vehicle_addr is None or m.get_type() == "HEARTBEAT":
                    self.vehicle_addr = addr
                self._take(m)
                out.append(m)
        if self.vehicle_addr is not None and self.heartbeat_period_s is not None and (
                self._next_heartbeat is None or self.vehicle_time >= self._next_heartbeat):
            self._heartbeat()
        if self.check is not None:
            reason = self.check()
            if reason:
                raise LinkLost(reason)
        if time.monotonic() - self._last_rx > self.silence_cap_s:
            raise LinkLost(f"no MAVLink from system {self.target[0]} for {self.silence_cap_s:.0f} s")
        return out

    def _take(self, m) -> None:
        kind = m.get_type()
        tb = getattr(m, "time_boot_ms", None)
        if tb is not None:
            self.vehicle_time = max(self.vehicle_time, tb * 1e-3)
        self.latest[kind] = m
        if kind == "HEARTBEAT":
            self.heartbeat = m
        elif kind == "STATUSTEXT":
            self._statustext(m)
        elif kind == "MISSION_ITEM_REACHED":
            self.reached.append(m.seq)
        elif kind == "COMMAND_ACK":
            self.acks.append(m)
        elif kind == "DEBUG_VECT":
            name = m.name if isinstance(m.name, str) else m.name.decode("ascii", "replace")
            self.debug[name.split("\x00", 1)[0]] = (m.x, m.y, m.z)
        for fn in self._listeners:
            fn(m)

    def _statustext(self, m) -> None:
        """A text, or one 50-byte chunk of a longer one (MAVLink 2: id != 0, chunk_seq counting up; the
        last chunk is shorter): kept whole, when its last chunk has come (at most 8 pending texts)."""
        text_id = getattr(m, "id", 0)
        if not text_id:
            self.texts.append((self.vehicle_time, m.severity, m.text))
            return
        parts = self._chunks.setdefault(text_id, [])
        parts.append(m.text)
        if len(m.text) < 50 or len(parts) >= 20:
            del self._chunks[text_id]
            self.texts.append((self.vehicle_time, m.severity, "".join(parts)))
        elif len(self._chunks) > 8:
            self._chunks.pop(next(iter(self._chunks)))

    def wait(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        """Pump until predicate() holds or timeout_s of vehicle time passes."""
        self.pump(0.0)
        deadline = self.vehicle_time + timeout_s
        while not predicate():
            if self.vehicle_time > deadline:
                return False
            self.pump(0.05)
        return True

    def wait_heartbeat(self, wall_timeout: float = 30.0) -> bool:
        """The first heartbeat (the vehicle's clock may not run yet, so this one waits on wall time)."""
        end = time.monotonic() + wall_timeout
        while self.heartbeat is None and time.monotonic() < end:
            try:
                self.pump(0.1)
            except LinkLost:
                return False
        return self.heartbeat is not None

    # ------------------------------------------------------------------ send

    def _heartbeat(self) -> None:
        """Our presence (MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID), 1 Hz on the vehicle's clock."""
        self._next_heartbeat = self.vehicle_time + self.heartbeat_period_s
        try:
            self.send(self.mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                                mavlink.MAV_STATE_ACTIVE))
        except OSError:
            pass                        # the vehicle's port is gone: pump reports the silence

    def send(self, msg) -> None:
        if self.vehicle_addr is None:
            raise LinkLost("the vehicle has not been heard yet")
        self.sock.sendto(msg.pack(self.mav), self.vehicle_addr)
        self.mav.seq = (self.mav.seq + 1) % 256

    def command(self, command: int, params: Iterable[float] = (), timeout_s: float = 1.0, retries: int = 3,
                on_progress: Callable[[int], None] | None = None) -> int:
        """COMMAND_LONG, retransmitted (confirmation counts up) until it is answered; returns the MAV_RESULT.

        A long-running command answers IN_PROGRESS first: retransmission stops, `on_progress(percent)`
        sees each progress report, and the final answer is awaited for as long as progress keeps coming
        (each report allows another (retries + 1) * timeout_s of vehicle time, as MAVSDK does)."""
        p = (list(params) + [0.0] * 7)[:7]
        self.acks.clear()
        confirmation = 0
        self.send(self.mav.command_long_encode(*self.target, command, confirmation, *p))
        patience = timeout_s
        in_progress = False
        while True:
            if not self.wait(lambda: any(a.command == command for a in self.acks), patience):
                if in_progress:
                    raise CommandFailed(command, None, "progress reports stopped", in_progress=True)
                confirmation += 1
                if confirmation > retries:
                    raise CommandFailed(command, None)
                self.send(self.mav.command_long_encode(*self.target, command, confirmation, *p))
                continue
            ack = next(a for a in self.acks if a.command == command)
            self.acks.remove(ack)
            if ack.result != 5:                      # anything but IN_PROGRESS is the answer
                return ack.result
            in_progress = True
            patience = timeout_s * (retries + 1)
            if on_progress is not None:
                on_progress(ack.progress)

    def _require(self, command: int, params, what: str) -> None:
        before = len(self.texts)
        result = self.command(command, params)
        if result != 0:
            text = "; ".join(t for _, _, t in self.texts[before:])
            raise CommandFailed(command, result, text or what)

    # ------------------------------------------------------------------ vehicle actions

    def arm(self, force: bool = False) -> None:
        self._require(400, (1.0, 21196.0 if force else 0.0), "arm")

    def disarm(self, force: bool = False) -> None:
        self._require(400, (0.0, 21196.0 if force else 0.0), "disarm")

    def takeoff(self, altitude: float | None = None) -> None:
        self._require(22, (0, 0, 0, float("nan"), float("nan"), float("nan"),
                           float("nan") if altitude is None else altitude), "takeoff")

    def set_mode(self, mode: Mode) -> None:
        base, custom = modes.encode(mode)
        main, sub = (custom >> 16) & 0xFF, (custom >> 24) & 0xFF
        self._require(176, (float(base), float(main), float(sub)), f"mode {mode.name}")

    def start_mission(self, first: int = 0) -> None:
        self._require(300, (float(first), 0.0), "mission start")

    def land(self) -> None:
        self._require(21, (), "land")

    def rtl(self) -> None:
        self._require(20, (), "return to launch")

    @property
    def armed(self) -> bool:
        return bool(self.heartbeat and self.heartbeat.base_mode & 128)

    # ------------------------------------------------------------------ missions

    def _transfer(self, client: MissionClient, start: Callable[[float], list], timeout_s: float) -> MissionClient:
        self.pump(0.0)
        for m in start(self.vehicle_time):
            self.send(m)
        deadline = self.vehicle_time + timeout_s
        while not client.done:
            for m in self.pump(0.02):
                for out in client.handle(m, self.vehicle_time):
                    self.send(out)
            for out in client.tick(self.vehicle_time):
                self.send(out)
            if self.vehicle_time > deadline and not client.done:
                client.cancel()
                break
        return client

    def upload_mission(self, items: list[MissionItem], mission_type: int = 0, timeout_s: float = 30.0) -> None:
        client = MissionClient(self.mav.srcSystem, self.mav.srcComponent, mav=self.mav)
        self._transfer(client, lambda now: client.start_upload(items, self.target, now, mission_type), timeout_s)
        if not client.ok:
            raise RuntimeError(f"mission upload failed: {client.error or client.code}")

    def download_mission(self, mission_type: int = 0, timeout_s: float = 30.0) -> list[MissionItem]:
        client = MissionClient(self.mav.srcSystem, self.mav.srcComponent, mav=self.mav)
        self._transfer(client, lambda now: client.start_download(self.target, now, mission_type), timeout_s)
        if not client.ok:
            raise RuntimeError(f"mission download failed: {client.error or client.code}")
        return list(client.items)

    def clear_mission(self, mission_type: int = 0, timeout_s: float = 10.0) -> None:
        client = MissionClient(self.mav.srcSystem, self.mav.srcComponent, mav=self.mav)
        self._transfer(client, lambda now: client.start_clear(self.target, now, mission_type), timeout_s)
        if not client.ok:
            raise RuntimeError(f"mission clear failed: {client.error or client.code}")

    def mission_complete(self) -> bool:
        """MISSION_CURRENT says COMPLETE (mission_state 5), or the vehicle said so in a STATUSTEXT."""
        mc = self.latest.get("MISSION_CURRENT")
        if mc is not None and getattr(mc, "mission_state", 0) == 5:
            return True
        return any("mission complete" in t for _, _, t in self.texts)

    # ------------------------------------------------------------------ parameters

    def fetch_params(self, timeout_s: float = 20.0) -> dict[str, ParamValue]:
        """Every parameter, by name (missing indices re-read, as QGC does)."""
        client = ParamClient(self.mav, self.target)
        self._transfer(client, client.start_list, timeout_s)
        if not client.ok:
            raise RuntimeError(f"parameter download failed: {client.error or 'timed out'}")
        return client.by_name()

    def _echo_of(self, name: str, send, timeout_s: float, retries: int) -> ParamValue | None:
        """Send (and re-send) a request until a PARAM_VALUE named `name` comes back."""
        got: list[ParamValue] = []

        def take(m):
            if m.get_type() == "PARAM_VALUE":
                p = decode_value(m)
                if p.name == name:
                    got.append(p)
        self._listeners.append(take)
        try:
            for _ in range(retries + 1):
                send()
                if self.wait(lambda: bool(got), timeout_s):
                    return got[0]
        finally:
            self._listeners.remove(take)
        return None

    def read_param(self, name: str, timeout_s: float = 3.0, retries: int = 3) -> ParamValue | None:
        """One parameter by name; None when the vehicle has no such parameter."""
        return self._echo_of(name, lambda: self.send(
            self.mav.param_request_read_encode(*self.target, name.encode(), -1)), timeout_s, retries)

    def set_param(self, name: str, value: float, timeout_s: float = 3.0) -> tuple[bool, ParamValue, str]:
        """PARAM_SET in the parameter's own type; (taken, the value in force, the vehicle's reason)."""
        current = self.read_param(name, timeout_s)
        if current is None:
            raise KeyError(f"the vehicle has no parameter {name!r}")
        before = len(self.texts)
        msg = encode_set(self.mav, self.target, name, value, current.type)
        seen: list[ParamValue] = []        # every PARAM_VALUE of `name` from the set on

        def take(m):
            if m.get_type() == "PARAM_VALUE":
                p = decode_value(m)
                if p.name == name:
                    seen.append(p)

        def answered() -> bool:
            return any(ParamClient.set_result(p, value) for p in seen) or any(
                t.startswith("param set refused") and name in t for _, _, t in self.texts[before:])

        self._listeners.append(take)
        try:
            echo = self._echo_of(name, lambda: self.send(msg), timeout_s, 2)
            if echo is None:
                raise RuntimeError(f"no answer to the set of {name}")
            # A refusal is the PARAM_VALUE in force and then a STATUSTEXT saying why; the first value seen
            # may also be one sent before the vehicle took our set (a late answer to the read). Until the
            # set is seen taken or its reason has come, wait (vehicle time).
            self.wait(answered, REFUSAL_TEXT_WAIT_S)
        finally:
            self._listeners.remove(take)
        taken = next((p for p in seen if ParamClient.set_result(p, value)), None)
        if taken is not None:
            echo = taken
        text = "; ".join(t for _, _, t in self.texts[before:])
        return taken is not None, echo, text
