"""MAVSDK (the C++ library, through its `mavsdk` 4.x ctypes binding) flies our vehicle over loopback.

One real-time flight (plant + autopilot as processes, --speed 1 since MAVSDK's timeouts are wall clock,
scenario "ground"): MAVSDK connects with `udpin://` and discovers system 1 as a PX4 multicopter; reads a
parameter; uploads a three-item MissionRaw plan (NAV_TAKEOFF; NAV_WAYPOINT 1 m north in LOCAL_NED;
NAV_WAYPOINT back over the start in GLOBAL_RELATIVE_ALT_INT, at the lat/lon MAVSDK reported) and
downloads it back; arms, takes off, starts the mission and lands (the vehicle disarms on touchdown).

Throughout, MAVSDK's telemetry (position, home, attitude, armed, flight mode, landed state, health,
mission progress, status texts) is checked for values that make sense and against what the test's own
VehicleConnection sees on the vehicle's clock: the same items stored, the same modes and arming, the
same landed-state sequence ON_GROUND -> TAKING_OFF -> IN_AIR -> LANDING -> ON_GROUND, and a track that
really went 1 m north and came back.

Two more tests (one vehicle each) check PX4 interfaces MAVSDK's API builds on beyond that flight: the
takeoff/RTL altitude settings (PX4's parameters MIS_TAKEOFF_ALT, RTL_RETURN_ALT: set from MAVSDK, the
takeoff climbs to it) and GPS_GLOBAL_ORIGIN on request. They failed on the first vehicle this ran
against; the messages say what MAVSDK asked for and what it got.

Skipped when MAVSDK 4.x is not installed: `scripts/install-interop.sh` installs it (pinned).
"""
from __future__ import annotations

import importlib.util
import math
import struct
import time
from contextlib import contextmanager

import pytest

from quav_autopilot.link import mission_items as mi
from quav_autopilot.link import modes
from quav_autopilot.runtime.supervisor import Mode
from quav_wire.geodesy import ned_from_global
from quav_wire.transport import free_port

pytestmark = pytest.mark.e2e


def _mavsdk_4():
    if importlib.util.find_spec("mavsdk") is None:
        return None
    import mavsdk
    # mavsdk < 4 is the gRPC wrapper (another API, needs mavsdk_server): not what this test drives
    return mavsdk if hasattr(mavsdk, "Configuration") else None


mavsdk = _mavsdk_4()
if mavsdk is None:
    pytest.skip("MAVSDK 4.x (the native ctypes binding) is not installed in this venv "
                "(run scripts/install-interop.sh: pip install mavsdk==4.1.0)", allow_module_level=True)

from mavsdk import Autopilot, ComponentType, Configuration, ConnectionResult, Mavsdk, Vehicle  # noqa: E402
from mavsdk.plugins.action.action import Action, ActionResult  # noqa: E402
from mavsdk.plugins.mission_raw.mission_raw import MissionRaw, MissionRawResult  # noqa: E402
from mavsdk.plugins.mission_raw.mission_raw import MissionItem as RawItem  # noqa: E402
from mavsdk.plugins.param.param import Param  # noqa: E402
from mavsdk.plugins.telemetry.telemetry import FlightMode, LandedState, StatusTextType, Telemetry  # noqa: E402,E501

ALT = 2.0                  # m above home: the takeoff altitude (the vehicle's default, MIS_TAKEOFF_ALT)
LEG = 1.0                  # m north: the waypoint leg


def f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def same_f32(a: float, b: float) -> bool:
    a, b = f32(a), f32(b)
    return (math.isnan(a) and math.isnan(b)) or a == b


def wire(it) -> tuple:
    """An item (ours or MAVSDK's) as MISSION_ITEM_INT carries it (floats as float32)."""
    return (it.seq, it.frame, it.command, it.current, it.autocontinue, it.x, it.y,
            *(f32(getattr(it, k)) for k in ("param1", "param2", "param3", "param4", "z")))


def same_items(a, b) -> bool:
    wa, wb = wire(a), wire(b)
    return wa[:7] == wb[:7] and all(same_f32(x, y) for x, y in zip(wa[7:], wb[7:]))


def dedup(seq) -> list:
    out = []
    for x in seq:
        if not out or out[-1] != x:
            out.append(x)
    return out


def angle_diff_deg(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


class Recorder:
    """MAVSDK's telemetry as it arrives (callbacks run on MAVSDK's thread; list appends are atomic)."""

    def __init__(self, telemetry: Telemetry):
        self.armed: list[bool] = []
        self.modes: list[FlightMode] = []
        self.landed: list[LandedState] = []
        self.positions: list = []
        self.attitude = None
        self.home = None
        self.health = None
        self.texts: list[str] = []
        self.warnings: list[str] = []     # texts of severity WARNING or worse
        telemetry.subscribe_armed(lambda x, _: self.armed.append(bool(x)))
        telemetry.subscribe_flight_mode(lambda x, _: self.modes.append(x))
        telemetry.subscribe_landed_state(lambda x, _: self.landed.append(x))
        telemetry.subscribe_position(lambda x, _: self.positions.append(x))
        telemetry.subscribe_attitude_euler(lambda x, _: setattr(self, "attitude", x))
        telemetry.subscribe_home(lambda x, _: setattr(self, "home", x))
        telemetry.subscribe_health(lambda x, _: setattr(self, "health", x))
        telemetry.subscribe_status_text(self._text)

    def _text(self, x, _) -> None:
        self.texts.append(x.text)
        if x.type >= StatusTextType.WARNING:
            self.warnings.append(x.text)

    @property
    def position(self):
        return self.positions[-1] if self.positions else None

    def last(self, name: str):
        seq = getattr(self, name)
        return seq[-1] if seq else None


class Session:
    """Our VehicleConnection `v` plus a MAVSDK instance on the vehicle's other telemetry port. Waits pump
    our link (so it never backs up) and are bounded in wall time (MAVSDK works on wall time)."""

    def __init__(self, v, mav_port: int):
        self.v = v
        self.rec: Recorder | None = None
        self.cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        self.sdk = Mavsdk(self.cfg)
        assert self.sdk.add_any_connection(f"udpin://127.0.0.1:{mav_port}") == ConnectionResult.SUCCESS

    def close(self) -> None:
        self.sdk.destroy()
        self.cfg.destroy()

    def until(self, cond, wall_s: float, what: str) -> None:
        end = time.monotonic() + wall_s
        while not cond():
            if time.monotonic() > end:
                rec = self.rec
                seen = (f"MAVSDK saw modes {dedup(rec.modes)}, landed {dedup(rec.landed)}, texts {rec.texts}"
                        if rec else "no MAVSDK telemetry recorder yet")
                pytest.fail(f"{what} (not within {wall_s:g} s); {seen}; vehicle texts {self.v.texts}")
            self.v.pump(0.02)

    def call(self, start, what: str, wall_s: float = 10.0) -> tuple:
        """Run a MAVSDK *_async request; the (result, [data]) its callback gave (user_data dropped)."""
        answers: list = []
        start(lambda *a: answers.append(a[:-1]))
        self.until(lambda: answers, wall_s, f"MAVSDK {what} gave no answer")
        return answers[0]

    def discover(self):
        """The first autopilot MAVSDK finds, checked to be our system 1, a PX4 multicopter."""
        found: list = []
        handle = self.sdk.first_autopilot_async(15.0, lambda s: found.append(s))
        self.until(lambda: found, 20.0, "MAVSDK: first_autopilot gave no answer")
        self.sdk.cancel_first_autopilot(handle)
        system = found[0]
        assert system is not None, "MAVSDK discovered no autopilot within 15 s"
        assert system.get_system_id() == 1 and 1 in system.component_ids(), system.component_ids()
        assert system.has_autopilot() and system.is_connected()
        assert system.autopilot_type() == Autopilot.PX4, system.autopilot_type()
        assert system.vehicle_type() == Vehicle.MULTICOPTER, system.vehicle_type()
        return system


@contextmanager
def mavsdk_vehicle(sitl):
    """A ground-start SITL at real time, our connection to it and a MAVSDK session on its other
    telemetry port, the autopilot discovered: (v, session, system)."""
    mav_port, my_port = free_port("udp"), free_port("udp")
    vehicle = sitl(scenario="ground", speed=1.0, gcs_ports=[mav_port, my_port], name="sitl")
    with vehicle.connection(my_port) as v:
        assert v.wait_heartbeat(20.0), vehicle.dead() or "no heartbeat from the autopilot"
        ses = Session(v, mav_port)
        ses.vehicle = vehicle
        try:
            yield v, ses, ses.discover()
        finally:
            ses.close()


def test_mavsdk_discovers_uploads_arms_takes_off_flies_the_mission_and_lands(sitl, capsys):
    wall0 = time.monotonic()
    mav_port, my_port = free_port("udp"), free_port("udp")
    vehicle = sitl(scenario="ground", speed=1.0, gcs_ports=[mav_port, my_port], name="sitl")

    with vehicle.connection(my_port) as v:
        assert v.wait_heartbeat(20.0), vehicle.dead() or "no heartbeat from the autopilot"

        # what the vehicle itself says, on its clock
        ours = {"modes": [], "armed": [], "landed": [], "track": []}

        def record(m):
            kind = m.get_type()
            if kind == "HEARTBEAT":
                ours["modes"].append(modes.decode(m.custom_mode))
                ours["armed"].append(bool(m.base_mode & 128))
            elif kind == "EXTENDED_SYS_STATE":
                ours["landed"].append(m.landed_state)
            elif kind == "LOCAL_POSITION_NED":
                ours["track"].append((m.time_boot_ms * 1e-3, m.x, m.y, m.z))
        v._listeners.append(record)

        ses = Session(v, mav_port)
        until, call = ses.until, ses.call
        try:
            # ---- connect and discover
            system = ses.discover()

            telemetry, action, mission, param = Telemetry(system), Action(system), MissionRaw(system), Param(system)
            rec = ses.rec = Recorder(telemetry)
            progress: list = []
            mission.subscribe_mission_progress(lambda p, _: progress.append((p.current, p.total)))

            # ---- telemetry on the ground, against ours
            until(lambda: rec.position and rec.attitude and rec.home and rec.modes and rec.landed
                  and rec.armed and "GLOBAL_POSITION_INT" in v.latest and "HOME_POSITION" in v.latest,
                  10.0, "MAVSDK: no position/attitude/home/mode/landed/armed telemetry")
            until(lambda: rec.health is not None and rec.health.is_armable, 10.0,
                  f"MAVSDK: vehicle not armable ({rec.health})")
            h = rec.health
            assert h.is_local_position_ok and h.is_global_position_ok and h.is_home_position_ok, h
            assert h.is_gyrometer_calibration_ok and h.is_accelerometer_calibration_ok, h
            gp, lp, att = v.latest["GLOBAL_POSITION_INT"], v.latest["LOCAL_POSITION_NED"], v.latest["ATTITUDE"]
            pos = rec.position
            assert abs(pos.relative_altitude_m) < 0.15 and abs(-lp.z) < 0.15, (pos, lp)      # on the ground
            assert abs(pos.relative_altitude_m - gp.relative_alt * 1e-3) < 0.01, (pos, gp)
            assert abs(pos.absolute_altitude_m - gp.alt * 1e-3) < 0.01, (pos, gp)
            assert abs(pos.latitude_deg - gp.lat * 1e-7) < 2e-7, (pos, gp)
            assert abs(pos.longitude_deg - gp.lon * 1e-7) < 2e-7, (pos, gp)
            hp, home = v.latest["HOME_POSITION"], rec.home
            assert abs(home.latitude_deg - hp.latitude * 1e-7) < 2e-7, (home, hp)
            assert abs(home.longitude_deg - hp.longitude * 1e-7) < 2e-7, (home, hp)
            assert abs(home.absolute_altitude_m - hp.altitude * 1e-3) < 0.01, (home, hp)
            a = rec.attitude
            assert abs(a.roll_deg) < 3.0 and abs(a.pitch_deg) < 3.0, a
            assert angle_diff_deg(a.yaw_deg, math.degrees(att.yaw)) < 1.0, (a, att)
            assert rec.last("armed") is False and not v.armed
            assert rec.last("modes") == FlightMode.HOLD, rec.modes          # our HOLD = PX4 AUTO.LOITER
            assert modes.decode(v.heartbeat.custom_mode) == Mode.HOLD
            assert rec.last("landed") == LandedState.ON_GROUND and v.latest["EXTENDED_SYS_STATE"].landed_state == 1
            assert telemetry.in_air() is False

            # ---- a parameter, both ways
            k1 = param.get_param_float("ISMC_ATT_K1_R")
            mine = v.read_param("ISMC_ATT_K1_R")
            assert mine is not None and k1 == pytest.approx(mine.value) and k1 > 0, (k1, mine)
            assert param.get_param_int("EST_ORDER") == v.read_param("EST_ORDER").value

            # ---- MissionRaw: upload, download, and what the vehicle stores
            x0, y0 = lp.x, lp.y
            lat0, lon0 = pos.latitude_deg, pos.longitude_deg
            plan = [
                RawItem(seq=0, frame=mi.MAV_FRAME_LOCAL_NED, command=mi.MAV_CMD_NAV_TAKEOFF, current=1,
                        autocontinue=1, param4=math.nan, z=-ALT),
                RawItem(seq=1, frame=mi.MAV_FRAME_LOCAL_NED, command=mi.MAV_CMD_NAV_WAYPOINT, autocontinue=1,
                        param4=math.nan, x=round((x0 + LEG) * 1e4), y=round(y0 * 1e4), z=-ALT),
                RawItem(seq=2, frame=mi.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command=mi.MAV_CMD_NAV_WAYPOINT,
                        autocontinue=1, param4=math.nan, x=round(lat0 * 1e7), y=round(lon0 * 1e7), z=ALT),
            ]
            (result,) = call(lambda cb: mission.upload_mission_async(plan, cb), "upload_mission")
            assert result == MissionRawResult.SUCCESS, result
            result, down = call(mission.download_mission_async, "download_mission")
            assert result == MissionRawResult.SUCCESS, result
            assert len(down) == len(plan), [str(d) for d in down]
            for got, want in zip(down, plan):
                assert same_items(got, want), (str(got), str(want))
            stored = v.download_mission(timeout_s=10.0)
            assert len(stored) == len(plan)
            for got, want in zip(stored, plan):
                assert same_items(got, want), (got, str(want))
            until(lambda: progress and progress[-1] == (0, 3), 5.0, f"MAVSDK mission progress {progress}")

            # ---- arm
            (result,) = call(action.arm_async, "arm")
            assert result == ActionResult.SUCCESS, result
            until(lambda: rec.last("armed") is True and v.armed, 5.0, "armed: MAVSDK and ours")
            assert rec.last("landed") == LandedState.ON_GROUND and rec.last("modes") == FlightMode.HOLD

            # ---- take off (MAVSDK sends NAV_TAKEOFF without an altitude for PX4: the vehicle's default)
            (result,) = call(action.takeoff_async, "takeoff")
            assert result == ActionResult.SUCCESS, result
            until(lambda: FlightMode.TAKEOFF in rec.modes, 5.0, "MAVSDK: no TAKEOFF mode")
            until(lambda: rec.last("landed") == LandedState.IN_AIR and rec.last("modes") == FlightMode.HOLD,
                  25.0, "MAVSDK: takeoff did not end in HOLD, IN_AIR")
            assert telemetry.in_air() is True
            until(lambda: "takeoff complete" in rec.texts, 3.0, "MAVSDK: no 'takeoff complete' text")
            lp = v.latest["LOCAL_POSITION_NED"]
            alt_mavsdk = rec.position.relative_altitude_m
            assert abs(-lp.z - ALT) < 0.1, lp
            assert abs(alt_mavsdk - ALT) < 0.1 and abs(alt_mavsdk - (-lp.z)) < 0.05, (alt_mavsdk, lp)
            assert math.hypot(lp.x - x0, lp.y - y0) < 0.1, "the takeoff was not vertical"
            gp, pos = v.latest["GLOBAL_POSITION_INT"], rec.position
            assert abs(pos.latitude_deg - gp.lat * 1e-7) < 3e-7 and abs(pos.longitude_deg - gp.lon * 1e-7) < 3e-7

            # ---- start the mission (MAVSDK: DO_SET_MODE AUTO.MISSION)
            n_reached = len(v.reached)
            mission_from = len(ours["track"])
            lat_track_from = len(rec.positions)
            (result,) = call(mission.start_mission_async, "start_mission")
            assert result == MissionRawResult.SUCCESS, result
            until(lambda: FlightMode.MISSION in rec.modes, 5.0, "MAVSDK: no MISSION mode")
            until(lambda: modes.decode(v.heartbeat.custom_mode) == Mode.MISSION, 2.0, "ours: not in MISSION")
            until(lambda: "mission complete" in rec.texts and rec.last("modes") == FlightMode.HOLD, 20.0,
                  "MAVSDK: the mission did not complete into HOLD")
            until(lambda: v.reached[n_reached:] == [0, 1, 2], 3.0, f"items reached {v.reached}")
            until(lambda: progress and progress[-1] == (3, 3), 3.0, f"MAVSDK mission progress {progress}")
            assert {0, 1, 2} <= {c for c, _ in progress}, progress
            # where it went: 1 m north and back (ours in NED; MAVSDK's in latitude)
            leg = ours["track"][mission_from:]
            north = max(s[1] for s in leg) - x0
            assert abs(north - LEG) < 0.05, f"went {north:.3f} m north, not {LEG}"
            assert max(abs(s[2] - y0) for s in leg) < 0.05 and max(abs(-s[3] - ALT) for s in leg) < 0.1
            end = leg[-1]
            assert math.hypot(end[1] - x0, end[2] - y0) < 0.05, f"not back over the start: {end}"
            lat_max = max(p.latitude_deg for p in rec.positions[lat_track_from:])
            north_sdk = ned_from_global(lat_max, lon0, (lat0, lon0))[0]     # the vehicle's map
            assert abs(north_sdk - north) < 0.05, (north_sdk, north)
            assert rec.last("armed") is True and rec.last("landed") == LandedState.IN_AIR

            # ---- land; the vehicle disarms on touchdown
            (result,) = call(action.land_async, "land")
            assert result == ActionResult.SUCCESS, result
            until(lambda: FlightMode.LAND in rec.modes, 5.0, "MAVSDK: no LAND mode")
            until(lambda: rec.last("landed") == LandedState.ON_GROUND and rec.last("armed") is False, 25.0,
                  "MAVSDK: not landed and disarmed")
            until(lambda: not v.armed and v.latest["EXTENDED_SYS_STATE"].landed_state == 1, 3.0,
                  "ours: not landed and disarmed")
            assert telemetry.in_air() is False
            assert abs(rec.position.relative_altitude_m) < 0.15 and abs(v.latest["LOCAL_POSITION_NED"].z) < 0.15

            # ---- the whole flight as both sides saw it
            assert dedup(rec.armed) == [False, True, False], rec.armed
            assert dedup(ours["armed"]) == [False, True, False], ours["armed"]
            want_landed = [LandedState.ON_GROUND, LandedState.TAKING_OFF, LandedState.IN_AIR,
                           LandedState.LANDING, LandedState.ON_GROUND]
            assert dedup(rec.landed) == want_landed, dedup(rec.landed)
            # before its first state sample the vehicle rightly says UNDEFINED (0); whether our listener
            # hears that depends on when it starts, so the sequence is compared from the first known state
            known = list(ours["landed"])
            while known and known[0] == 0:
                known.pop(0)
            assert dedup(known) == [int(x) for x in want_landed], dedup(ours["landed"])
            sdk_modes = dedup(rec.modes)
            our_modes = dedup(ours["modes"])
            as_px4 = {Mode.HOLD: FlightMode.HOLD, Mode.TAKEOFF: FlightMode.TAKEOFF,
                      Mode.MISSION: FlightMode.MISSION, Mode.LAND: FlightMode.LAND}
            assert sdk_modes == [as_px4[m] for m in our_modes], (sdk_modes, our_modes)
            assert sdk_modes == [FlightMode.HOLD, FlightMode.TAKEOFF, FlightMode.HOLD, FlightMode.MISSION,
                                 FlightMode.HOLD, FlightMode.LAND, FlightMode.HOLD], sdk_modes
            assert not [t for t in v.texts if t[1] <= 4], v.texts          # no warnings or errors
            assert not rec.warnings, rec.warnings
            sdk_texts = list(rec.texts)
        finally:
            ses.close()

    codes = vehicle.stop()
    assert codes == {"autopilot": 0, "plant": 0}, codes
    gcs = (vehicle.autopilot_stats() or {}).get("gcs", {})
    assert gcs.get("handler_errors", 0) == 0, gcs.get("last_error")
    with capsys.disabled():
        print(f"\n[mavsdk e2e] wall {time.monotonic() - wall0:.1f} s; MAVSDK {mavsdk.__version__}; "
              f"north leg {north:.3f} m (MAVSDK {north_sdk:.3f} m); vehicle GCS link: commands "
              f"{gcs.get('commands')}, unknown {gcs.get('unknown_types')}; MAVSDK texts {sdk_texts}")


def test_mavsdk_calibrates_the_gyro_then_reads_and_sets_the_takeoff_and_rtl_altitudes(sitl):
    """Action.get_takeoff_altitude / get_return_to_launch_altitude / set_takeoff_altitude: MAVSDK reads
    and writes PX4's parameters MIS_TAKEOFF_ALT and RTL_RETURN_ALT (PARAM_REQUEST_READ / PARAM_SET by
    name), and for PX4 sends NAV_TAKEOFF without an altitude (param7 NaN), so the vehicle's own takeoff
    altitude is the one MAVSDK set. It must read the vehicle's values (MIS_TAKEOFF_ALT, RTL_RETURN_ALT), and a
    takeoff after set_takeoff_altitude(1.5) must climb to 1.5 m. Before the flight, MAVSDK's
    Calibration.calibrate_gyro runs the vehicle's long-running PREFLIGHT_CALIBRATION: progress (from the
    IN_PROGRESS acks and PX4's "[cal]" texts) and then SUCCESS; then Telemetry.set_rate_imu turns the
    HIGHRES_IMU stream on and subscribe_imu reads a still vehicle's IMU."""
    with mavsdk_vehicle(sitl) as (v, ses, system):
        action, telemetry = Action(system), Telemetry(system)
        rec = ses.rec = Recorder(telemetry)
        tko, rtl = v.read_param("MIS_TAKEOFF_ALT"), v.read_param("RTL_RETURN_ALT")
        assert tko is not None and rtl is not None
        problems = []

        for what, start, want in (("get_takeoff_altitude", action.get_takeoff_altitude_async, tko),
                                  ("get_return_to_launch_altitude",
                                   action.get_return_to_launch_altitude_async, rtl)):
            result, value = ses.call(start, what, wall_s=15.0)
            if result != ActionResult.SUCCESS or abs(value - want.value) > 1e-4:
                problems.append(f"Action.{what}() -> {result.name} {value:g}; the vehicle's value is "
                                f"{want.name} = {want.value:g}")
        # ---- a long-running command: gyro calibration (IN_PROGRESS acks and PX4's [cal] texts)
        from mavsdk.plugins.calibration.calibration import Calibration, CalibrationResult
        cal = Calibration(system)
        answers: list = []
        cal.calibrate_gyro_async(lambda r, p, _: answers.append((r, p.progress if p.has_progress else None)))
        ses.until(lambda: answers and answers[-1][0] != CalibrationResult.NEXT, 20.0,
                  f"MAVSDK: gyro calibration did not end ({answers})")
        steps = [pr for r, pr in answers[:-1]]
        assert answers[-1][0] == CalibrationResult.SUCCESS, answers
        assert all(r == CalibrationResult.NEXT for r, _ in answers[:-1]) and len(steps) >= 4, answers
        shown = [x for x in steps if x is not None]
        assert shown == sorted(shown) and shown[-1] >= 0.9, answers    # MAVSDK's progress is 0..1
        # our own watcher reads its socket only while pumped: MAVSDK may report SUCCESS before it has read
        # the text that came with the final ack, so wait for it (vehicle time) rather than race it
        assert v.wait(lambda: any(t == "[cal] calibration done: gyro" for _, _, t in v.texts), 1.0), v.texts
        offsets = [v.read_param(f"CAL_GYRO0_{a}OFF").value for a in "XYZ"]
        assert max(abs(x) for x in offsets) < 1e-3, offsets      # the default plant's gyro has no bias
        # ---- and its IMU as MAVSDK reads it (HIGHRES_IMU, off until MAVSDK asks for a rate)
        imus: list = []
        assert ses.call(lambda cb: telemetry.set_rate_imu_async(20.0, cb), "set_rate_imu")[0].name == "SUCCESS"
        telemetry.subscribe_imu(lambda x, _: imus.append(x))
        ses.until(lambda: len(imus) >= 5, 10.0, "MAVSDK: no IMU telemetry after set_rate_imu")
        imu = imus[-1]
        assert abs(imu.acceleration_frd.down_m_s2 + 9.81) < 0.05 and abs(imu.acceleration_frd.forward_m_s2) < 0.05, imu
        assert max(abs(imu.angular_velocity_frd.forward_rad_s), abs(imu.angular_velocity_frd.down_rad_s)) < 1e-3, imu

        new_alt = 1.5
        (result,) = ses.call(lambda cb: action.set_takeoff_altitude_async(new_alt, cb),
                             "set_takeoff_altitude", wall_s=15.0)
        if result != ActionResult.SUCCESS:
            problems.append(f"Action.set_takeoff_altitude({new_alt}) -> {result.name}")
        else:
            ses.until(lambda: rec.health is not None and rec.health.is_armable, 10.0, "not armable")
            assert ses.call(action.arm_async, "arm") == (ActionResult.SUCCESS,)
            assert ses.call(action.takeoff_async, "takeoff") == (ActionResult.SUCCESS,)
            ses.until(lambda: FlightMode.TAKEOFF in rec.modes, 5.0, "MAVSDK: no TAKEOFF mode")
            ses.until(lambda: rec.last("modes") == FlightMode.HOLD, 20.0, "MAVSDK: takeoff did not end")
            alt = -v.latest["LOCAL_POSITION_NED"].z
            if abs(alt - new_alt) > 0.1:
                problems.append(f"after set_takeoff_altitude({new_alt}) the takeoff climbed to {alt:.2f} m")
        assert not problems, ("MAVSDK's takeoff/RTL altitude API does not work on this vehicle:\n  "
                              + "\n  ".join(problems)
                              + f"\n  (the vehicle's texts to MAVSDK: {sorted(set(rec.texts))})")


def test_mavsdk_gets_the_gps_global_origin_and_uploads_a_geofence(sitl):
    """Telemetry.get_gps_global_origin(): MAVSDK sends REQUEST_MESSAGE (512) for GPS_GLOBAL_ORIGIN (49)
    and waits for that message, as PX4 sends it. The origin is the geodetic position of local NED
    (0, 0, 0): from HOME_POSITION (its lat/lon/alt and its local x/y/z), in the vehicle's map (quav_wire.geodesy).
    Then Geofence.upload_geofence (an inclusion square, an exclusion circle) goes up as a FENCE plan the
    vehicle flies: SYS_STATUS shows the fence, and arming inside the square but in the circle is refused."""
    from quav_autopilot.link.gcs import ned_to_lla
    from mavsdk.plugins.telemetry.telemetry import TelemetryResult

    with mavsdk_vehicle(sitl) as (v, ses, system):
        telemetry = Telemetry(system)
        ses.until(lambda: "HOME_POSITION" in v.latest, 10.0, "no HOME_POSITION")
        hp = v.latest["HOME_POSITION"]
        lat, lon, alt = ned_to_lla((hp.latitude * 1e-7, hp.longitude * 1e-7, hp.altitude * 1e-3),
                                   (hp.x, hp.y, hp.z), (0.0, 0.0, 0.0))
        result, origin = ses.call(telemetry.get_gps_global_origin_async, "get_gps_global_origin", 15.0)
        assert result == TelemetryResult.SUCCESS, (
            f"Telemetry.get_gps_global_origin() -> {result.name}: MAVSDK asked for GPS_GLOBAL_ORIGIN "
            f"(REQUEST_MESSAGE 512, param1 49) and got no such message (PX4 sends it); expected "
            f"lat {lat:.7f}, lon {lon:.7f}, alt {alt:.2f} m")
        assert abs(origin.latitude_deg - lat) < 2e-7 and abs(origin.longitude_deg - lon) < 2e-7, origin
        assert abs(origin.altitude_m - alt) < 0.01, origin

        # ---- a geofence from MAVSDK's Geofence plugin: the vehicle, at home, inside a 40 m square but in a
        #      3 m exclusion circle. (Keep the plugin object alive until its callback: a temporary one is
        #      destroyed with its callback, and the answer then lands on freed memory.)
        from mavsdk.plugins.geofence.geofence import (Circle, FenceType, Geofence, GeofenceData,
                                                      GeofenceResult, Point, Polygon)
        hlat, hlon = hp.latitude * 1e-7, hp.longitude * 1e-7
        d = 20.0 / 111_320.0
        square = Polygon([Point(hlat - d, hlon - d), Point(hlat - d, hlon + d), Point(hlat + d, hlon + d),
                          Point(hlat + d, hlon - d)], FenceType.INCLUSION)
        keep_out = Circle(Point(hlat, hlon), 3.0, FenceType.EXCLUSION)
        geofence = Geofence(system)
        (result,) = ses.call(lambda cb: geofence.upload_geofence_async(GeofenceData([square], [keep_out]), cb),
                             "upload_geofence", 15.0)
        assert result == GeofenceResult.SUCCESS, result
        stored = v.download_mission(mission_type=1)
        assert [it.command for it in stored] == [5001] * 4 + [5004] and stored[0].param1 == 4, stored
        GEOFENCE = 0x100000
        ses.until(lambda: v.latest["SYS_STATUS"].onboard_control_sensors_present & GEOFENCE
                  and not v.latest["SYS_STATUS"].onboard_control_sensors_health & GEOFENCE, 5.0,
                  "SYS_STATUS: no fence present and breached (the vehicle sits in the exclusion circle)")
        before = len(v.texts)
        assert v.command(400, (1.0,)) == 2                                  # arm: DENIED
        v.wait(lambda: len(v.texts) > before, 1.0)
        assert any("pre-arm: geofence: inside an exclusion circle" in t for _, _, t in v.texts[before:]), v.texts


def test_mavsdk_failure_plugin_injects_through_the_vehicle_into_the_plant(sitl):
    """MAVSDK's Failure plugin: with SYS_FAILURE_EN = 0 it is refused (DISABLED, or DENIED); set to 1
    through the Param plugin, Failure.inject sends MAV_CMD_INJECT_FAILURE, which the vehicle forwards to
    the plant: GPS off and back (OK) succeed, a battery failure is UNSUPPORTED and motor 7 DENIED, with
    the plant's reasons as STATUSTEXT. The plant's own count of what it was asked says the same."""
    from mavsdk.plugins.failure.failure import Failure, FailureError, FailureResult, FailureType, FailureUnit

    with mavsdk_vehicle(sitl) as (v, ses, system):
        failure, param = Failure(system), Param(system)
        rec = ses.rec = Recorder(Telemetry(system))

        def inject(unit, kind, instance=0):
            try:
                return failure.inject(unit, kind, instance)
            except FailureError as exc:
                return exc.result
        # refused: by MAVSDK itself if it has read the parameter by now, else by the vehicle, naming it
        first = inject(FailureUnit.SENSOR_GPS, FailureType.OFF)
        assert first in (FailureResult.DISABLED, FailureResult.DENIED), first
        if first == FailureResult.DENIED:
            ses.until(lambda: any("SYS_FAILURE_EN" in t for t in rec.texts), 5.0, "no reason for the refusal")
        # the plugin reads SYS_FAILURE_EN when it starts (and races a change made meanwhile): set it
        # through the Param plugin, then start a fresh Failure plugin
        failure.destroy()
        param.set_param_int("SYS_FAILURE_EN", 1)
        v.pump(0.05)                      # what queued up for us meanwhile (the broadcast echoes of 0)
        assert v.read_param("SYS_FAILURE_EN").value == 1
        failure = Failure(system)
        assert inject(FailureUnit.SENSOR_GPS, FailureType.OFF) == FailureResult.SUCCESS
        assert inject(FailureUnit.SYSTEM_SERVO, FailureType.OFF) == FailureResult.UNSUPPORTED
        assert inject(FailureUnit.SYSTEM_MOTOR, FailureType.OFF, 7) == FailureResult.DENIED
        assert inject(FailureUnit.SENSOR_GPS, FailureType.OK) == FailureResult.SUCCESS
        ses.until(lambda: any("not 7" in t for t in rec.texts), 5.0, "MAVSDK got no reason for motor 7")
        assert any("SYSTEM_SERVO is not simulated" in t for t in rec.texts), rec.texts
    ses.vehicle.stop()
    stats = ses.vehicle.plant.tagged("PLANT STATS")
    assert stats["faults"]["mavlink"] == {"accepted": 2, "refused": 2} and stats["faults"]["active"] == [], stats
