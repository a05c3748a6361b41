"""What `quav-gcs` does, as functions over a connected VehicleConnection (no argument parsing, no exit).

Every wait is in the vehicle's time (time_boot_ms of its telemetry), so a script runs the same at any
speed factor of the simulation; wall clock only guards against a vehicle that went quiet or whose
clock stopped (then `LinkLost`). Failures raise:

* `Refused`: the vehicle answered no (COMMAND_ACK result, mission ACK error), did not answer, or a
  condition was not reached in time; the message carries the vehicle's STATUSTEXT reason;
* `LinkLost` (from `connection`): the vehicle is not heard (no heartbeat, silence, a frozen clock);
* `MissionFileError` / `ConfigError` / `OSError`: a bad mission file or an unwritable output file.
"""
from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass
from typing import Callable

from quav_autopilot.api import RESULT_NAMES, MissionItem, Mode, modes

from .connection import CommandFailed, LinkLost, VehicleConnection

# MAV_MISSION_RESULT
MISSION_RESULT_NAMES = {0: "ACCEPTED", 1: "ERROR", 2: "UNSUPPORTED_FRAME", 3: "UNSUPPORTED", 4: "NO_SPACE",
                        5: "INVALID", 6: "INVALID_PARAM1", 7: "INVALID_PARAM2", 8: "INVALID_PARAM3",
                        9: "INVALID_PARAM4", 10: "INVALID_PARAM5_X", 11: "INVALID_PARAM6_Y",
                        12: "INVALID_PARAM7", 13: "INVALID_SEQUENCE", 14: "DENIED", 15: "OPERATION_CANCELLED"}
LANDED_NAMES = {0: "UNDEFINED", 1: "ON_GROUND", 2: "IN_AIR", 3: "TAKEOFF", 4: "LANDING"}
MISSION_STATE_NAMES = {0: "UNKNOWN", 1: "NO_MISSION", 2: "NOT_STARTED", 3: "ACTIVE", 4: "PAUSED", 5: "COMPLETE"}
MISSION_MODE_NAMES = {0: "UNKNOWN", 1: "IN_MISSION", 2: "SUSPENDED"}
SYSTEM_STATUS_NAMES = {0: "UNINIT", 1: "BOOT", 2: "CALIBRATING", 3: "STANDBY", 4: "ACTIVE", 5: "CRITICAL",
                       6: "EMERGENCY", 7: "POWEROFF", 8: "FLIGHT_TERMINATION"}
UINT16_MAX = 0xFFFF

MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_PREFLIGHT_CALIBRATION = 241
MAV_CMD_MISSION_START = 300
MAV_CMD_COMPONENT_ARM_DISARM = 400
FORCE_MAGIC = 21196

#: Default bounds [vehicle s] per kind of operation, when --timeout is not given.
DEFAULT_TIMEOUTS = {"command": 5.0, "transfer": 30.0, "status": 3.0, "wait": 600.0}

#: `wait --for` conditions.
WAIT_CONDITIONS = ("complete", "disarmed", "landed", "hold")


class Refused(RuntimeError):
    """The vehicle refused (or did not answer, or did not get there in time)."""


# ---------------------------------------------------------------------------------------- connecting

@dataclass
class Link:
    """A VehicleConnection that has heard the vehicle, with a guard on its clock."""

    v: VehicleConnection
    clock_running: bool


def connect(listen: tuple[str, int], sysid: int, connect_timeout: float = 10.0,
            signing_key: bytes | None = None) -> Link:
    """Listen on `listen`, wait (wall clock) for system `sysid`'s heartbeat, then for its clock.

    Raises OSError if the port cannot be bound, LinkLost if the vehicle is not heard within
    `connect_timeout` wall seconds. The vehicle's clock is the time_boot_ms of its telemetry; a
    vehicle that sends heartbeats but no timed telemetry (e.g. no state estimate yet because the plant
    is not running) is still connected, with `clock_running` False."""
    v = VehicleConnection(listen, target_system=sysid, silence_cap_s=max(connect_timeout, 1.0),
                          signing_key=signing_key)
    try:
        if not v.wait_heartbeat(connect_timeout):
            why = (f"; {v.signing_refused} of its frames failed the signature check (wrong --signing-key, or "
                   f"the vehicle does not sign)" if v.signing_refused else "")
            raise LinkLost(f"no heartbeat from system {sysid} on {listen[0]}:{listen[1]} within "
                           f"{connect_timeout:g} s (is the autopilot running and sending its telemetry "
                           f"to this port?){why}")
        end = time.monotonic() + min(connect_timeout, 2.0)
        while v.vehicle_time <= 0.0 and time.monotonic() < end:
            v.pump(0.05)
        v.check = _clock_guard(v, stall_s=max(connect_timeout, 1.0))
        return Link(v, v.vehicle_time > 0.0)
    except BaseException:
        v.close()
        raise


def _clock_guard(v: VehicleConnection, stall_s: float) -> Callable[[], str | None]:
    """A VehicleConnection.check that gives up when the vehicle's clock has not moved for stall_s wall
    seconds (heartbeats alone do not count: every wait here is on the vehicle's clock)."""
    last = [v.vehicle_time, time.monotonic()]

    def check() -> str | None:
        now = time.monotonic()
        if v.vehicle_time != last[0]:
            last[0], last[1] = v.vehicle_time, now
        elif now - last[1] > stall_s and now - v._last_rx < 1.0:   # still talking, clock stopped
            return (f"the vehicle's clock has not advanced for {stall_s:g} s (wall) at "
                    f"{v.vehicle_time:.3f} s: is the simulation paused or the plant gone?")
        return None
    return check


# ---------------------------------------------------------------------------------------- commands

def _texts_since(v: VehicleConnection, before: int) -> list[str]:
    return [t for _, _, t in v.texts[before:]]


def _unsigned_hint(v: VehicleConnection) -> str:
    if v.vehicle_signs and v.mav.signing.secret_key is None:
        return ("; the vehicle signs its messages (MAVLink 2 signing) and drops unsigned ones: "
                "give its key with --signing-key FILE")
    if v.signing_refused:
        return f"; {v.signing_refused} of its frames failed our signature check: is --signing-key the vehicle's key?"
    return ""


def command(v: VehicleConnection, cmd: int, params, what: str, timeout_s: float,
            on_progress: Callable[[int], None] | None = None) -> list[str]:
    """COMMAND_LONG with retransmissions within timeout_s vehicle seconds; returns the STATUSTEXTs
    that came with the answer; raises Refused (with the vehicle's reason) unless ACCEPTED. A
    long-running command's IN_PROGRESS reports go to on_progress(percent) while its result is awaited."""
    before = len(v.texts)
    try:
        result = v.command(cmd, params, timeout_s=timeout_s / 4.0, retries=3, on_progress=on_progress)
    except CommandFailed as exc:
        if exc.in_progress:
            raise Refused(f"{what}: the vehicle stopped reporting progress for {timeout_s:g} s "
                          f"(vehicle time)") from None
        raise Refused(f"{what}: no COMMAND_ACK from the vehicle within {timeout_s:g} s "
                      f"(vehicle time){_unsigned_hint(v)}") from None
    if result != 0:
        # the reason is a STATUSTEXT sent right after the ACK (its own datagram): collect it
        v.wait(lambda: len(v.texts) > before, 0.5)
        texts = _texts_since(v, before)
        reason = f" ({'; '.join(texts)})" if texts else ""
        raise Refused(f"{what} refused: {RESULT_NAMES.get(result, str(result))}{reason}")
    v.wait(lambda: len(v.texts) > before, 0.1)      # what the vehicle says about it, if anything
    return _texts_since(v, before)


def arm(v: VehicleConnection, force: bool, timeout_s: float) -> list[str]:
    return command(v, MAV_CMD_COMPONENT_ARM_DISARM, (1.0, FORCE_MAGIC if force else 0.0), "arm", timeout_s)


def disarm(v: VehicleConnection, force: bool, timeout_s: float) -> list[str]:
    return command(v, MAV_CMD_COMPONENT_ARM_DISARM, (0.0, FORCE_MAGIC if force else 0.0), "disarm",
                   timeout_s)


def set_mode(v: VehicleConnection, mode: Mode, timeout_s: float) -> list[str]:
    """DO_SET_MODE(base 29, PX4 main, sub), then wait for the HEARTBEAT to show the mode."""
    base, custom = modes.encode(mode)
    main, sub = modes.unpack(custom)
    shown = [current_mode(v) == mode]

    def on_message(m) -> None:          # any heartbeat in the mode counts (it may move on at once)
        if m.get_type() == "HEARTBEAT" and modes.decode(m.custom_mode) == mode:
            shown[0] = True
    v._listeners.append(on_message)
    try:
        texts = command(v, MAV_CMD_DO_SET_MODE, (float(base), float(main), float(sub)),
                        f"mode {modes.name(mode)}", timeout_s)
        if not v.wait(lambda: shown[0], timeout_s):
            raise Refused(f"mode {modes.name(mode)}: accepted, but the heartbeat still says "
                          f"{mode_text(v)} after {timeout_s:g} s")
    finally:
        v._listeners.remove(on_message)
    return texts


def takeoff(v: VehicleConnection, altitude: float | None, timeout_s: float) -> list[str]:
    nan = float("nan")
    return command(v, MAV_CMD_NAV_TAKEOFF, (0.0, 0.0, 0.0, nan, nan, nan,
                                            nan if altitude is None else float(altitude)),
                   "takeoff", timeout_s)


def start_mission(v: VehicleConnection, first: int | None, timeout_s: float) -> list[str]:
    """MISSION_START from item `first` (None: resume from the current item)."""
    return command(v, MAV_CMD_MISSION_START, (-1.0 if first is None else float(first), 0.0),
                   "mission start", timeout_s)


def land(v: VehicleConnection, timeout_s: float) -> list[str]:
    return command(v, MAV_CMD_NAV_LAND, (), "land", timeout_s)


def rtl(v: VehicleConnection, timeout_s: float) -> list[str]:
    return command(v, MAV_CMD_NAV_RETURN_TO_LAUNCH, (), "return to launch", timeout_s)


#: MAV_CMD_PREFLIGHT_CALIBRATION parameters per `calibrate` kind (all zero cancels the running one)
CALIBRATIONS = {"gyro": (1.0,), "accel": (0.0, 0.0, 0.0, 0.0, 4.0), "cancel": ()}


def calibrate(v: VehicleConnection, kind: str, timeout_s: float,
              on_progress: Callable[[int], None] | None = None) -> list[str]:
    """Calibrate the gyro or (simple: still and level) the accelerometer, or cancel the calibration
    running; waits through the progress reports for the result. Returns the vehicle's texts."""
    if kind not in CALIBRATIONS:
        raise ValueError(f"calibration must be one of {', '.join(CALIBRATIONS)}, got {kind!r}")
    what = "cancel calibration" if kind == "cancel" else f"{kind} calibration"
    before = len(v.texts)
    command(v, MAV_CMD_PREFLIGHT_CALIBRATION, CALIBRATIONS[kind], what, timeout_s, on_progress)
    texts = _texts_since(v, before)
    if any(t.startswith(_CAL_STARTED) for t in texts):
        # a vehicle speaking PX4's [cal] protocol ends a run with its result line; the ACK is no
        # promise that the line (and the offsets before it) arrived first, so wait for it
        v.wait(lambda: any(t.startswith(_CAL_ENDED) for t in _texts_since(v, before)), timeout_s)
        texts = _texts_since(v, before)
    return [t for t in texts if not t.startswith("[cal] progress")]


_CAL_STARTED = "[cal] calibration started"
_CAL_ENDED = ("[cal] calibration done", "[cal] calibration failed", "[cal] calibration cancelled")


# ---------------------------------------------------------------------------------------- missions

def _transfer_failed(v: VehicleConnection, before: int, exc: RuntimeError) -> Refused:
    texts = _texts_since(v, before)
    # "... MAV_MISSION_RESULT 8" / "...: 8" -> "... MAV_MISSION_RESULT 8 (INVALID_PARAM3)"
    text = re.sub(r"(\b\d+)$", lambda m: f"{m.group(1)} ({MISSION_RESULT_NAMES.get(int(m.group(1)), '?')})",
                  str(exc))
    return Refused(text + (f"; vehicle: {'; '.join(texts)}" if texts else ""))


def upload(v: VehicleConnection, items: list[MissionItem], timeout_s: float, mission_type: int = 0) -> None:
    """Upload a plan: the mission (mission_type 0) or the fence (1)."""
    before = len(v.texts)
    try:
        v.upload_mission(items, mission_type, timeout_s=timeout_s)
    except LinkLost:
        raise
    except RuntimeError as exc:
        raise _transfer_failed(v, before, exc) from None


def download(v: VehicleConnection, timeout_s: float, mission_type: int = 0) -> list[MissionItem]:
    before = len(v.texts)
    try:
        return v.download_mission(mission_type, timeout_s=timeout_s)
    except LinkLost:
        raise
    except RuntimeError as exc:
        raise _transfer_failed(v, before, exc) from None


def clear(v: VehicleConnection, timeout_s: float, mission_type: int = 0) -> None:
    before = len(v.texts)
    try:
        v.clear_mission(mission_type, timeout_s=timeout_s)
    except LinkLost:
        raise
    except RuntimeError as exc:
        raise _transfer_failed(v, before, exc) from None


# ---------------------------------------------------------------------------------------- state

def current_mode(v: VehicleConnection) -> Mode | None:
    hb = v.heartbeat
    return None if hb is None else modes.decode(hb.custom_mode)


def mode_text(v: VehicleConnection) -> str:
    hb = v.heartbeat
    if hb is None:
        return "unknown"
    mode = modes.decode(hb.custom_mode)
    if mode is None:
        main, sub = modes.unpack(hb.custom_mode)
        return f"custom_mode 0x{hb.custom_mode:08x} (PX4 main {main}, sub {sub})"
    return modes.name(mode)


def landed_state(v: VehicleConnection) -> int | None:
    m = v.latest.get("EXTENDED_SYS_STATE")
    return None if m is None else int(m.landed_state)


def condition(v: VehicleConnection, what: str) -> Callable[[], bool]:
    """The predicate of `wait --for what`."""
    if what == "complete":
        return v.mission_complete
    if what == "disarmed":
        return lambda: v.heartbeat is not None and not v.armed
    if what == "landed":
        return lambda: landed_state(v) == 1
    if what == "hold":
        return lambda: current_mode(v) == Mode.HOLD
    raise ValueError(f"unknown condition {what!r} (one of {', '.join(WAIT_CONDITIONS)})")


def wait_for(v: VehicleConnection, what: str, timeout_s: float) -> float:
    """Wait until the condition holds; returns the vehicle time [s]; Refused on timeout."""
    pred = condition(v, what)
    t0 = v.vehicle_time
    if not v.wait(pred, timeout_s):
        raise Refused(f"wait --for {what}: not reached within {timeout_s:g} s of vehicle time "
                      f"({v.vehicle_time - t0:.1f} s waited; now {describe_brief(v)})")
    return v.vehicle_time


STATUS_MESSAGES = ("HEARTBEAT", "MISSION_CURRENT", "LOCAL_POSITION_NED", "EXTENDED_SYS_STATE")
#: the DEBUG_VECTs a flying vehicle sends together (quav_autopilot/link/streams.py), one datagram each
DEBUG_GROUP = ("POS_ERR", "F_HAT", "TAU_HAT", "PROGRESS")


def snapshot(v: VehicleConnection, timeout_s: float) -> dict:
    """One status snapshot: waits (vehicle time, at most timeout_s) until HEARTBEAT, MISSION_CURRENT,
    LOCAL_POSITION_NED and EXTENDED_SYS_STATE have all been heard once; missing ones are None."""
    got: set[str] = set(v.latest)        # what came in while connecting counts

    def seen(m) -> None:
        got.add(m.get_type())
    v._listeners.append(seen)
    try:
        if v.vehicle_time > 0.0:
            v.wait(lambda: all(k in got for k in STATUS_MESSAGES), timeout_s)
        else:       # the vehicle's clock is not running: what is there is all there will be
            end = time.monotonic() + min(timeout_s, 1.5)
            while time.monotonic() < end and not all(k in got for k in STATUS_MESSAGES):
                v.pump(0.05)
        # a flying vehicle streams its tracking error, wrench estimate and plan progress (DEBUG_VECT, 5 Hz):
        # wait for the whole group, not its first: the rest may still be on its way when the first is read
        hb = v.heartbeat
        dbg = v.debug
        if v.vehicle_time > 0.0 and hb is not None and hb.base_mode & 128 and not all(k in dbg for k in DEBUG_GROUP):
            v.wait(lambda: all(k in dbg for k in DEBUG_GROUP), min(timeout_s, 0.5))
    finally:
        v._listeners.remove(seen)
    return status_dict(v)


def status_dict(v: VehicleConnection) -> dict:
    """What the latest messages say, as plain JSON-able values (SI units, NED)."""
    hb = v.heartbeat
    out: dict = {"sysid": v.target[0], "vehicle_time_s": round(v.vehicle_time, 3)}
    if hb is not None:
        mode = modes.decode(hb.custom_mode)
        out.update(mode=None if mode is None else mode.name.lower(),
                   mode_px4=None if mode is None else modes.name(mode),
                   custom_mode=int(hb.custom_mode), base_mode=int(hb.base_mode),
                   armed=bool(hb.base_mode & 128),
                   system_status=SYSTEM_STATUS_NAMES.get(hb.system_status, str(hb.system_status)))
    else:
        out.update(mode=None, mode_px4=None, custom_mode=None, base_mode=None, armed=None, system_status=None)
    ls = landed_state(v)
    out["landed_state"] = None if ls is None else LANDED_NAMES.get(ls, str(ls))
    mc = v.latest.get("MISSION_CURRENT")
    if mc is None:
        out["mission"] = None
    else:
        total = int(mc.total)
        out["mission"] = {"seq": int(mc.seq), "total": 0 if total == UINT16_MAX else total,
                          "state": MISSION_STATE_NAMES.get(mc.mission_state, str(mc.mission_state)),
                          "mode": MISSION_MODE_NAMES.get(mc.mission_mode, str(mc.mission_mode))}
    lp = v.latest.get("LOCAL_POSITION_NED")
    if lp is None:
        out["position_ned_m"] = out["velocity_ned_m_s"] = None
    else:
        out["position_ned_m"] = [round(float(c), 4) for c in (lp.x, lp.y, lp.z)]
        out["velocity_ned_m_s"] = [round(float(c), 4) for c in (lp.vx, lp.vy, lp.vz)]
    gp = v.latest.get("GLOBAL_POSITION_INT")
    out["global"] = None if gp is None else {
        "lat_deg": gp.lat * 1e-7, "lon_deg": gp.lon * 1e-7, "alt_m": gp.alt * 1e-3,
        "relative_alt_m": gp.relative_alt * 1e-3}
    dbg = v.debug
    err, f, tau, prog = (dbg.get(k) for k in ("POS_ERR", "F_HAT", "TAU_HAT", "PROGRESS"))
    out["tracking"] = None if err is None else {
        "position_error_m": [float(c) for c in err], "position_error_norm_m": math.sqrt(sum(c * c for c in err)),
        "f_hat_n": None if f is None else [float(c) for c in f],
        "tau_hat_nm": None if tau is None else [float(c) for c in tau]}
    out["plan_progress"] = None if prog is None else {
        "elapsed_s": round(float(prog[0]), 3), "duration_s": round(float(prog[1]), 3), "fraction": float(prog[2])}
    b = v.latest.get("BATTERY_STATUS")
    out["battery"] = None if b is None else {"remaining_pct": int(b.battery_remaining),
                                             "current_a": b.current_battery / 100.0}
    out["texts"] = [{"t": round(t, 3), "severity": s, "text": x} for t, s, x in v.texts]
    return out


def progress_bar(fraction: float, width: int = 30) -> str:
    """[#########.........]  31 %"""
    f = min(1.0, max(0.0, fraction))
    n = int(round(f * width))
    return "[" + "#" * n + "." * (width - n) + f"] {100 * f:3.0f} %"


def describe_brief(v: VehicleConnection) -> str:
    d = status_dict(v)
    parts = [d["mode_px4"] or "mode ?", "armed" if d["armed"] else "disarmed"]
    if d["landed_state"]:
        parts.append(d["landed_state"])
    m = d["mission"]
    if m:
        parts.append(f"mission {m['state']}" + (f" seq {m['seq']} of {m['total']}" if m["total"] else ""))
    return ", ".join(parts)


def format_status(d: dict) -> str:
    """The snapshot as a few aligned lines."""
    lines = [f"system     {d['sysid']}   vehicle time {d['vehicle_time_s']:.3f} s"]
    if d["mode_px4"] is not None:
        mode = f"{d['mode_px4']} ({d['mode']})"
    elif d["custom_mode"] is not None:
        main, sub = modes.unpack(d["custom_mode"])
        mode = f"custom_mode 0x{d['custom_mode']:08x} (PX4 main {main}, sub {sub})"
    else:
        mode = "unknown (no heartbeat)"
    armed = "?" if d["armed"] is None else ("ARMED" if d["armed"] else "disarmed")
    lines.append(f"mode       {mode}   {armed}   {d['system_status'] or ''}".rstrip())
    lines.append(f"landed     {d['landed_state'] or 'unknown'}")
    m = d["mission"]
    if m is None:
        lines.append("mission    unknown (no MISSION_CURRENT)")
    elif not m["total"]:
        lines.append(f"mission    none ({m['state']})")
    else:
        lines.append(f"mission    item {m['seq'] + 1} of {m['total']} (seq {m['seq']}), {m['state']}, "
                     f"{m['mode']}")
        lines.append(f"           {progress_bar(min(m['seq'], m['total']) / m['total'])} of the items")
    pp = d.get("plan_progress")
    if pp is not None and pp["duration_s"] > 0:
        lines.append(f"plan       {progress_bar(pp['fraction'])}  {pp['elapsed_s']:.1f} of {pp['duration_s']:.1f} s")
    tr = d.get("tracking")
    if tr is not None:
        e = tr["position_error_m"]
        lines.append(f"error      |e| {tr['position_error_norm_m']:.2e} m  (N {e[0]:+.2e} E {e[1]:+.2e} D {e[2]:+.2e})")
        if tr["f_hat_n"] is not None:
            f = tr["f_hat_n"]
            lines.append(f"wrench     f_hat {f[0]:+.3f} {f[1]:+.3f} {f[2]:+.3f} N" + (
                "" if tr["tau_hat_nm"] is None else "   tau_hat " + " ".join(f"{c:+.4f}" for c in tr["tau_hat_nm"]) + " N m"))
    bat = d.get("battery")
    if bat is not None:
        lines.append(f"battery    {bat['remaining_pct']} %  {bat['current_a']:.1f} A")
    p, vel = d["position_ned_m"], d["velocity_ned_m_s"]
    if p is None:
        lines.append("position   unknown (no LOCAL_POSITION_NED)")
    else:
        lines.append(f"position   N {p[0]:+.3f}  E {p[1]:+.3f}  D {p[2]:+.3f} m")
        lines.append(f"velocity   N {vel[0]:+.3f}  E {vel[1]:+.3f}  D {vel[2]:+.3f} m/s   "
                     f"|v| {math.sqrt(sum(c * c for c in vel)):.3f} m/s")
    g = d["global"]
    if g is not None:
        lines.append(f"global     {g['lat_deg']:.7f} {g['lon_deg']:.7f}  alt {g['alt_m']:.2f} m AMSL, "
                     f"{g['relative_alt_m']:.2f} m above home")
    for t in d["texts"][-5:]:
        lines.append(f"text       [{t['t']:.3f} s] {t['text']}")
    return "\n".join(lines)
