"""A structure-aware MAVLink fuzzer: deterministic from a seed, no I/O.

    fz = Fuzzer(seed=1, vehicle_sysid=1, allowed_sysid=255)
    kind, data = fz.gcs_datagram()      # for a vehicle's GCS port
    kind, data = fz.hil_datagram()      # for either end of the HIL link

Every datagram is one of these kinds (`KINDS`), drawn with fixed weights:

* ``foreign``: a CRC-valid MAVLink 2 frame of ANY message of pymavlink's common dialect (all of
  `pymavlink.dialects.v20.common.mavlink_map`, uniformly) from a system id that is neither the vehicle's
  nor the allowed GCS's, its fields filled field by field (`Fuzzer.payload`): per scalar one of 0, the
  type's min and max, a random value, and for floats NaN, +-inf, -0.0, +-FLT_MAX, the smallest
  subnormal; arrays element by element; char arrays random bytes (printable, NUL-padded or raw);
  sometimes MAVLink 2 trailing-zero truncation, sometimes MAVLink 1 framing (for ids < 256), sometimes
  a 13-byte (unverifiable) signature block;
* ``allowed``: the same from the allowed GCS's system id, but only of messages outside `ORDERS`,
  the explicit list of what may legitimately change the flight (commands, mode, mission / fence /
  rally protocol, parameter writes, setpoints, home and origin, the link-loss failsafe's HEARTBEAT,
  signing set-up, injected GPS / RTCM / HIL input, files and logs; `NEVER`: none);
* ``hil``: a HIL message (`HIL_MESSAGES`: what either end of the HIL link reads, and neighbours) with
  extreme fields, from the vehicle's own sysid and the plant's or autopilot's compid (what a stranger
  on the HIL link would forge) or from a foreign sysid;
* ``inject_failure``: COMMAND_LONG MAV_CMD_INJECT_FAILURE (420) with random / extreme params, from a
  foreign system id (GCS) or with the vehicle's sysid to the plant (HIL);
* ``bitflip``: one of the above with 1-8 random bits flipped;
* ``truncated``: one of the above cut at a random length;
* ``random``: 1-300 random bytes (with a MAVLink magic byte at a random place half of the time);
* ``multi``: 2-4 valid frames in one datagram (as the plant sends its sample).

Nothing here knows what the receivers do with a frame: the tests and `benchmarks/fuzz_long.py` check
that (every datagram accounted once, no crash, the lockstep flight unchanged).
"""
from __future__ import annotations

import os
import random
import struct

from .codec import crc16_mcrf4xx

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as _common  # noqa: E402

#: messages that may legitimately change the flight (or the link that commands it): never sent from
#: the allowed GCS's system id, only from foreign ones (where the allowed-GCS list refuses them)
ORDERS = frozenset({
    "COMMAND_LONG", "COMMAND_INT", "COMMAND_CANCEL", "SET_MODE", "HEARTBEAT",
    "PARAM_SET", "PARAM_EXT_SET", "PARAM_MAP_RC",
    "SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT", "SET_ATTITUDE_TARGET",
    "SET_ACTUATOR_CONTROL_TARGET", "SET_HOME_POSITION", "SET_GPS_GLOBAL_ORIGIN",
    "MANUAL_CONTROL", "MANUAL_SETPOINT", "RC_CHANNELS_OVERRIDE", "LANDING_TARGET", "FOLLOW_TARGET",
    "SETUP_SIGNING", "GPS_INJECT_DATA", "GPS_RTCM_DATA", "FILE_TRANSFER_PROTOCOL",
    "LOG_ERASE", "LOG_REQUEST_END", "SAFETY_SET_ALLOWED_AREA", "CHANGE_OPERATOR_CONTROL",
    "V2_EXTENSION", "TUNNEL", "ATT_POS_MOCAP", "VISION_POSITION_ESTIMATE", "GLOBAL_VISION_POSITION_ESTIMATE",
    "VISION_SPEED_ESTIMATE", "VICON_POSITION_ESTIMATE", "ODOMETRY", "DISTANCE_SENSOR", "OPTICAL_FLOW",
    "OPTICAL_FLOW_RAD",
}) | {n for n in (m.msgname for m in _common.mavlink_map.values())
      if n.startswith(("MISSION_", "HIL_", "SET_", "GIMBAL_", "CAMERA_", "PARAM_EXT_", "DEBUG"))}
#: never sent. (SETUP_SIGNING goes from foreign ids only, as an order: with the allowed-GCS list set the
#: vehicle refuses it, quav_autopilot/link/gcs.py; without the list it would provision a key, and then,
#: correctly, shut the unsigned ground station out: set the list when fuzzing a vehicle.)
NEVER: frozenset = frozenset()
HIL_MESSAGES = ("HIL_SENSOR", "HIL_GPS", "HIL_STATE_QUATERNION", "HIL_STATE", "ODOMETRY", "HIL_ACTUATOR_CONTROLS",
                "HIL_CONTROLS", "HIL_RC_INPUTS_RAW", "HIL_OPTICAL_FLOW", "BATTERY_STATUS", "HEARTBEAT",
                "COMMAND_LONG", "COMMAND_ACK", "STATUSTEXT", "TIMESYNC", "SYSTEM_TIME")
MAV_CMD_INJECT_FAILURE = 420
KINDS = ("foreign", "allowed", "hil", "inject_failure", "bitflip", "truncated", "random", "multi")

_F32_MAX = 3.4028234663852886e38
_FLOATS = (float("nan"), float("inf"), float("-inf"), 0.0, -0.0, _F32_MAX, -_F32_MAX, 1.401298464324817e-45,
           1e-30, -1.0, 1.0, 1e9)
_DOUBLES = (float("nan"), float("inf"), float("-inf"), 0.0, -0.0, 1.7976931348623157e308, -1.7976931348623157e308,
            5e-324, 1e300)
_INT_RANGE = {"int8_t": (-128, 127), "uint8_t": (0, 255), "int16_t": (-32768, 32767), "uint16_t": (0, 65535),
              "int32_t": (-2**31, 2**31 - 1), "uint32_t": (0, 2**32 - 1), "int64_t": (-2**63, 2**63 - 1),
              "uint64_t": (0, 2**64 - 1), "uint8_t_mavlink_version": (0, 255)}


class _Spec:
    """What is needed to fill and frame one message: wire-order (type, array length), format, crc_extra."""

    __slots__ = ("name", "msgid", "crc_extra", "fmt", "fields", "size")

    def __init__(self, cls) -> None:
        self.name, self.msgid, self.crc_extra = cls.msgname, cls.id, cls.crc_extra
        types = dict(zip(cls.fieldnames, cls.fieldtypes))
        self.fields = [(types[n], ln) for n, ln in zip(cls.ordered_fieldnames, cls.array_lengths)]
        self.fmt = struct.Struct(cls.unpacker.format)
        self.size = self.fmt.size


SPECS: dict[str, _Spec] = {cls.msgname: _Spec(cls) for cls in _common.mavlink_map.values()}


class Fuzzer:
    """Datagrams for a vehicle of system id `vehicle_sysid` whose allowed GCS is `allowed_sysid`
    (None: no ``allowed`` datagrams); `plant_compid` / `autopilot_compid`: the HIL link's compids."""

    def __init__(self, seed: int = 0, *, vehicle_sysid: int = 1, allowed_sysid: int | None = 255,
                 plant_compid: int = 200, autopilot_compid: int = 1, weights: dict | None = None) -> None:
        self.rng = random.Random(seed)
        self.vehicle_sysid, self.allowed_sysid = vehicle_sysid, allowed_sysid
        self.hil_compids = (plant_compid, autopilot_compid)
        self.foreign_ids = [s for s in range(1, 256) if s not in (vehicle_sysid, allowed_sysid)]
        every = [s for n, s in sorted(SPECS.items()) if n not in NEVER]
        self.all_specs = every
        self.harmless = [s for s in every if s.name not in ORDERS]
        self.hil_specs = [SPECS[n] for n in HIL_MESSAGES if n in SPECS]
        w = {"foreign": 30, "allowed": 15, "hil": 0, "inject_failure": 5, "bitflip": 15, "truncated": 10,
             "random": 10, "multi": 5}
        if weights:
            w.update(weights)
        if allowed_sysid is None:
            w["allowed"] = 0
        self._kinds = [k for k in KINDS if w.get(k, 0) > 0]
        self._weights = [w[k] for k in self._kinds]
        self._seq = 0
        self.counts: dict[str, int] = {k: 0 for k in KINDS}
        self.by_message: dict[str, int] = {}

    # ------------------------------------------------------------------ fields

    def value(self, ftype: str):
        r = self.rng
        if ftype == "float":
            return r.choice(_FLOATS) if r.random() < 0.5 else r.uniform(-1e6, 1e6)
        if ftype == "double":
            return r.choice(_DOUBLES) if r.random() < 0.5 else r.uniform(-1e12, 1e12)
        if ftype == "char":
            return bytes((r.randrange(256),))
        lo, hi = _INT_RANGE[ftype]
        x = r.random()
        if x < 0.2:
            return 0
        if x < 0.4:
            return lo
        if x < 0.6:
            return hi
        if x < 0.7:
            return r.choice((1, hi // 2, lo + 1 if lo else 2, hi - 1))
        return r.randint(lo, hi)

    def _chars(self, n: int) -> bytes:
        r = self.rng
        x = r.random()
        if x < 0.4:
            k = r.randint(0, n)
            return bytes(r.randint(32, 126) for _ in range(k)).ljust(n, b"\0")
        if x < 0.5:
            return b"\0" * n
        return bytes(r.getrandbits(8) for _ in range(n))

    def payload(self, spec: _Spec) -> bytes:
        """A packed payload of `spec` with random / extreme values in every field (wire order)."""
        vals: list = []
        for ftype, n in spec.fields:
            if ftype == "char":
                vals.append(self._chars(n) if n else self.value("char"))
            elif n:
                if self.rng.random() < 0.3:      # the whole array one extreme (e.g. all NaN)
                    vals.extend([self.value(ftype)] * n)
                else:
                    vals.extend(self.value(ftype) for _ in range(n))
            else:
                vals.append(self.value(ftype))
        return spec.fmt.pack(*vals)

    # ------------------------------------------------------------------ frames

    def frame(self, msgid: int, crc_extra: int, payload: bytes, sysid: int, compid: int, *,
              v1: bool = False, signed: bool = False, truncate_zeros: bool = True) -> bytes:
        """A CRC-valid frame (MAVLink 2 unless v1; signed: a 13-byte signature block, not a valid one)."""
        seq = self._seq
        self._seq = (seq + 1) & 0xFF
        if v1:
            body = struct.pack("<BBBBBB", 0xFE, len(payload), seq, sysid, compid, msgid) + payload
        else:
            if truncate_zeros:
                payload = payload.rstrip(b"\0") or b"\0"
            body = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 1 if signed else 0, 0, seq, sysid, compid,
                               msgid & 0xFFFF, msgid >> 16) + payload
        crc = crc16_mcrf4xx(bytes((crc_extra,)), crc16_mcrf4xx(body[1:]))
        out = body + struct.pack("<H", crc)
        if signed and not v1:
            out += bytes(self.rng.getrandbits(8) for _ in range(13))
        return out

    def message(self, spec: _Spec, sysid: int, compid: int | None = None) -> bytes:
        r = self.rng
        self.by_message[spec.name] = self.by_message.get(spec.name, 0) + 1
        x = r.random()
        return self.frame(spec.msgid, spec.crc_extra, self.payload(spec), sysid,
                          r.randrange(256) if compid is None else compid,
                          v1=x < 0.1 and spec.msgid < 256, signed=0.1 <= x < 0.15, truncate_zeros=r.random() < 0.7)

    def inject_failure(self, sysid: int, compid: int, target: tuple[int, int]) -> bytes:
        """COMMAND_LONG MAV_CMD_INJECT_FAILURE with random / extreme params (fault unit, type, instance...)."""
        r = self.rng
        params = [float(r.choice((0, 1, 2, 3, 100, 255, -1))) if r.random() < 0.5 else self.value("float")
                  for _ in range(7)]
        spec = SPECS["COMMAND_LONG"]
        # wire order: param1..7, command, target_system, target_component, confirmation
        payload = spec.fmt.pack(*params, MAV_CMD_INJECT_FAILURE, target[0], target[1], r.randrange(256))
        self.by_message["INJECT_FAILURE"] = self.by_message.get("INJECT_FAILURE", 0) + 1
        return self.frame(spec.msgid, spec.crc_extra, payload, sysid, compid)

    def _foreign(self) -> int:
        return self.rng.choice(self.foreign_ids)

    def _hil(self) -> bytes:
        r = self.rng
        spec = r.choice(self.hil_specs)
        if r.random() < 0.7:       # what a stranger on the HIL link would forge: the vehicle's ids
            return self.message(spec, self.vehicle_sysid, r.choice(self.hil_compids))
        return self.message(spec, self._foreign())

    def _valid(self, hil: bool) -> tuple[str, bytes]:
        r = self.rng
        if hil:
            if r.random() < 0.1:
                return "inject_failure", self.inject_failure(self.vehicle_sysid, self.hil_compids[1],
                                                             (self.vehicle_sysid, self.hil_compids[0]))
            return "hil", self._hil()
        k = r.choices(("foreign", "allowed", "inject_failure"), (self._w("foreign"), self._w("allowed"),
                                                                  self._w("inject_failure")))[0]
        if k == "allowed":
            return k, self.message(r.choice(self.harmless), self.allowed_sysid, r.randrange(256))
        if k == "inject_failure":
            return k, self.inject_failure(self._foreign(), r.randrange(256),
                                          (r.choice((0, self.vehicle_sysid)), r.choice((0, 1))))
        return "foreign", self.message(r.choice(self.all_specs), self._foreign())

    def _w(self, kind: str) -> float:
        return self._weights[self._kinds.index(kind)] if kind in self._kinds else 0.0

    def datagram(self, hil: bool) -> tuple[str, bytes]:
        """(kind, bytes) of the next datagram for a HIL end (hil=True) or a GCS port."""
        r = self.rng
        kind = r.choices(self._kinds, self._weights)[0]
        if kind in ("foreign", "allowed", "hil", "inject_failure"):
            kind, data = self._valid(hil or kind == "hil")
        elif kind == "bitflip":
            raw = bytearray(self._valid(hil)[1])
            for _ in range(r.randint(1, 8)):
                raw[r.randrange(len(raw))] ^= 1 << r.randrange(8)
            data = bytes(raw)
        elif kind == "truncated":
            raw = self._valid(hil)[1]
            data = raw[:r.randrange(1, len(raw))]
        elif kind == "random":
            n = r.randint(1, 300)
            raw = bytearray(r.getrandbits(8) for _ in range(n))
            if r.random() < 0.5:
                raw[r.randrange(n)] = r.choice((0xFD, 0xFE))
            data = bytes(raw)
        else:   # multi
            data = b"".join(self._valid(hil)[1] for _ in range(r.randint(2, 4)))
        self.counts[kind] += 1
        return kind, data

    def gcs_datagram(self) -> tuple[str, bytes]:
        return self.datagram(False)

    def hil_datagram(self) -> tuple[str, bytes]:
        return self.datagram(True)

    def fault_payload(self) -> bytes:
        """A malformed (or extreme) request for the plant's fault service (`quav/<sysid>/fault/request`)."""
        r = self.rng
        nan = r.choice(("NaN", "Infinity", "-Infinity", "1e999", "-1e999", "1e308"))
        choices = (
            lambda: bytes(r.getrandbits(8) for _ in range(r.randint(0, 200))),
            lambda: b"",
            lambda: b"[]", lambda: b"null", lambda: b"42", lambda: b'"inject"',
            lambda: b'{"op": "inject"}', lambda: b'{"op": "inject", "fault": null}',
            lambda: b'{"op": "inject", "fault": {"kind": "rotor_loss", "target": "rotor9"}}',
            lambda: ('{"op": "inject", "fault": {"kind": "rotor_loss", "target": "rotor1", "params": {"loss": %s}}}'
                     % nan).encode(),
            lambda: ('{"op": "inject", "fault": {"kind": "rotor_loss", "target": "rotor1", "onset_s": %s}}'
                     % nan).encode(),
            lambda: b'{"op": "clear", "id": 7}', lambda: b'{"op": "clear", "id": "nope"}',
            lambda: b'{"op": "' + bytes(r.getrandbits(8) for _ in range(8)) + b'"}',
            lambda: b'{"op": "list", "extra": ' + b"[" * r.randint(1, 3000) + b"]" * r.randint(0, 3000) + b"}",
            lambda: b'{"op": "inject", "fault": {"kind": "' + "x".encode() * r.randint(0, 70000) + b'"}}',
            lambda: b"\xef\xbb\xbf{\"op\": \"kinds\"}",
            lambda: '{"op": "inject", "fault": {"kind": "wind", "target": "body", "params": {"speed": %s, "dir": %s}}}'
            .encode() % (nan.encode(), str(r.uniform(-1e9, 1e9)).encode()),
        )
        return r.choice(choices)()
