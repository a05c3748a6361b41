"""Failsafes (runtime/failsafe.py) and what they fly on (estimation/imu_only.py, control/level_descent.py):
the filters and the descent as pure numbers, the state machines on a real Supervisor. Times are
simulated; nothing reads a clock."""
import math
from types import SimpleNamespace

import pytest

from quav_autopilot.config import autopilot_config
from quav_autopilot.control.cascade import FlightController
from quav_autopilot.control.config import controller_config
from quav_autopilot.control.level_descent import LevelDescent
from quav_autopilot.control.mixer import allocate
from quav_autopilot.estimation.imu_only import AttitudeFilter, BaroVertical
from quav_autopilot.estimation.inertial import _integrate
from quav_autopilot.estimation.state import VehicleState
from quav_autopilot.link.mavlink_ids import SENSOR_3D_GYRO, SENSOR_GPS
from quav_autopilot.link.snapshot import ImuOffsets
from quav_autopilot.runtime.failsafe import FailsafeConfig, Failsafes, Presence, imu_sample
from quav_autopilot.runtime.supervisor import Landed, Mode, Supervisor, SupervisorConfig
from quav_config import ConfigError

G = 9.81
DT = 1e-3


def quat(roll=0.0, pitch=0.0, yaw=0.0):
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def tilt(q):
    w, x, y, z = q
    return math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (x * x + y * y))))


def body_down(q):
    """-g R^T e3: what an accelerometer at rest reads in attitude q."""
    w, x, y, z = q
    return (-G * 2.0 * (x * z - w * y), -G * 2.0 * (y * z + w * x), -G * (1.0 - 2.0 * (x * x + y * y)))


# ---------------------------------------------------------------------------------------- filters

def test_attitude_filter_pulls_a_wrong_tilt_to_the_accelerometers_down_and_keeps_yaw():
    truth = quat(yaw=0.7)                              # at rest, level, yawed
    f = AttitudeFilter(quat(roll=0.1, pitch=-0.08, yaw=0.7), 0.0, k_acc=0.5)
    for k in range(1, 10001):                         # 10 s, five time constants (1 / k_acc = 2 s)
        q = f.update(k * DT, (0.0, 0.0, 0.0), body_down(truth))
    assert tilt(q) < 0.128 * math.exp(-4.5)           # from 0.128 rad
    assert math.atan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] ** 2 + q[3] ** 2)) == pytest.approx(0.7, abs=0.01)


def test_attitude_filter_is_the_gyro_alone_when_the_specific_force_is_not_1_g():
    f = AttitudeFilter(quat(roll=0.1), 0.0)
    q_gyro = quat(roll=0.1)
    for k in range(1, 1001):
        q = f.update(k * DT, (0.2, 0.0, 0.0), (0.0, 0.0, -1.5 * G))     # accelerating: accel not trusted
        q_gyro = _integrate(q_gyro, (0.2, 0.0, 0.0), DT)
    assert q == pytest.approx(q_gyro, abs=1e-12)
    assert tilt(q) == pytest.approx(0.3, abs=1e-6)


def test_baro_vertical_follows_a_descent_from_the_last_state_and_its_speed():
    # the last state says z = -2 m at rest; the vehicle in fact descends at 0.5 m/s from there
    est = BaroVertical(-2.0, 0.0, None, 0.0, omega=2.0)
    level = quat()
    for k in range(1, 4001):
        t = k * DT
        z = -2.0 + 0.5 * t
        baro = 488.0 - z + 0.3 if k % 20 == 0 else None       # 50 Hz, any offset (taken at the first)
        zf, vz = est.update(t, level, body_down(level), baro)
    assert vz == pytest.approx(0.5, abs=0.01)
    assert zf == pytest.approx(-2.0 + 0.5 * 4.0, abs=0.05)


# ---------------------------------------------------------------------------------------- the descent

def test_level_descent_levels_a_tilted_vehicle_and_holds_the_rate():
    J = (7.5e-3, 7.5e-2, 1.3e-2)
    m = 0.65
    c = LevelDescent(J, m, G, yaw=0.3, rate=0.5)
    q, w, vz = quat(roll=0.15, pitch=-0.1, yaw=0.25), (0.3, -0.2, 0.0), 0.0
    for _ in range(4000):
        thrust, tau = c.step(q, w, vz)
        w = tuple(w[i] + DT * tau[i] / J[i] for i in range(3))
        q = _integrate(q, w, DT)
        vz += DT * (G - thrust * (1.0 - 2.0 * (q[1] ** 2 + q[2] ** 2)) / m)
    assert tilt(q) < 1e-3
    assert math.atan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] ** 2 + q[3] ** 2)) == pytest.approx(0.3, abs=1e-3)
    assert vz == pytest.approx(0.5, abs=1e-3)


# ---------------------------------------------------------------------------------------- state machines

def test_presence_is_armed_by_the_first_heartbeat_and_lost_once_after_the_timeout():
    p = Presence(2.0)
    assert p.due == math.inf and not p.check(100.0)        # never heard: never lost
    p.heard(1.0)
    assert p.due == 3.0 and not p.check(3.0) and p.check(3.0 + DT) and not p.check(4.0)
    assert p.due == math.inf and p.heard(5.0) and p.due == 7.0


def supervisor(**cfg) -> Supervisor:
    return Supervisor(SupervisorConfig(**cfg), lambda items, start, yaw: None)


def hovering(sup: Supervisor, t=0.0, z=-2.0) -> VehicleState:
    s = VehicleState(t, (0.0, 0.0, z), (0.0, 0.0, 0.0), quat(), (0.0, 0.0, 0.0))
    sup.observe(s)
    assert sup.arm(t, s)[0] == 0 and sup.mode == Mode.HOLD
    sup.observe(s)
    assert sup.landed == Landed.IN_AIR
    return s


def hil_sensor(q, z, imu=True, baro=True, vz_down_accel=0.0):
    f = body_down(q)
    f = (f[0], f[1], f[2] + vz_down_accel)       # specific force = a - g (NED)
    return SimpleNamespace(xacc=f[0], yacc=f[1], zacc=f[2], xgyro=0.0, ygyro=0.0, zgyro=0.0,
                           pressure_alt=488.0 - z, fields_updated=(0x3F if imu else 0) | (0x1A00 if baro else 0))


def events(sup, kind="failsafe"):
    return [e.value for e in sup.events if e.kind == kind]


def texts(sup):
    return [(e.severity, e.value) for e in sup.events if e.kind == "text"]


def fly_state_loss(fs, sup, s, ctrl, until, imu=True, fresh_from=None):
    """The autopilot's periods after the state stopped at s.t: a 1-D vertical plant under the rotor
    commands, level (the IMU reads 1 g less the vertical acceleration); the ground at z = 0."""
    z, vz, t, u = s.p[2], 0.0, s.t, None
    m, to = ctrl.cfg.mass, sup.cfg.state_timeout_s
    off = ImuOffsets()
    cmds = []
    while t < until:
        t = round(t + DT, 9)
        thrust = 0.0 if u is None else allocate(ctrl.cfg.c_t, ctrl.cfg.c_q, ctrl.cfg.arm,
                                                tuple((ui * ctrl.cfg.omega_max) ** 2 for ui in u))[0]
        acc = G - thrust / m if sup.armed else G
        vz0 = vz
        vz += DT * acc
        z += DT * vz
        if z >= 0.0:                  # the ground stops it (the accelerometer feels the impulse)
            z, vz = 0.0, 0.0
            acc = (vz - vz0) / DT
        sample = imu_sample(hil_sensor(quat(), z, imu=imu, vz_down_accel=acc), off)
        if fresh_from is not None and t >= fresh_from:
            fs.state_fresh(t)
        if t - s.t <= to and not fs.descending:
            fs.state_missing(t, s, sample)
            u = u or tuple(math.sqrt(m * G / (4 * ctrl.cfg.c_t)) / ctrl.cfg.omega_max for _ in range(4))
        else:
            u = fs.state_lost(t, s, sample, to, ctrl) if sup.armed else None
        cmds.append((t, u, z, vz))
        if not sup.armed and z >= 0.0:
            break
    return cmds


def test_state_loss_in_flight_descends_level_at_the_set_rate_and_disarms_at_touchdown():
    sup = supervisor(descent_speed=0.5)
    s = hovering(sup)
    fs = Failsafes(FailsafeConfig(), sup, G)
    ctrl = FlightController(controller_config())
    cmds = fly_state_loss(fs, sup, s, ctrl, until=12.0)
    entry = events(sup)[0]
    assert entry["name"] == "state_loss" and entry["action"] == "descend"
    assert sup.cfg.state_timeout_s < entry["t"] - entry["since"] <= sup.cfg.state_timeout_s + DT + 1e-9
    assert (2, "state estimate lost for 0.101 s: failsafe DESCEND") in texts(sup)
    modes = [e.value for e in sup.events if e.kind == "mode"]
    landed = [e.value for e in sup.events if e.kind == "landed"]
    assert modes[-2:] == [Mode.LAND, Mode.HOLD] and landed[-2:] == [Landed.LANDING, Landed.ON_GROUND]
    speeds = [vz for t, u, z, vz in cmds if -1.5 < z < -0.2]
    assert speeds and max(abs(v - 0.5) for v in speeds) < 0.05         # the set rate, not a fall
    assert not sup.armed and events(sup)[-1]["phase"] == "touchdown"
    t_touch = next(t for t, u, z, vz in cmds if z >= 0.0)
    assert events(sup)[-1]["t"] - t_touch == pytest.approx(sup.cfg.land_detect_s, abs=0.1)


def test_state_loss_with_no_imu_left_terminates_and_fs_state_act_1_terminates_anyway():
    for imu, action in ((False, 0), (True, 1)):
        sup = supervisor()
        s = hovering(sup)
        fs = Failsafes(FailsafeConfig(state_action=action), sup, G)
        cmds = fly_state_loss(fs, sup, s, FlightController(controller_config()), until=0.5, imu=imu)
        entry = events(sup)[0]
        assert entry["action"] == "terminate" and not sup.armed and sup.failsafe is None
        assert sup.cfg.state_timeout_s < entry["t"] - s.t <= sup.cfg.state_timeout_s + DT + 1e-9
        assert any("flight termination, motors off" in txt for _, txt in texts(sup))
        assert all(u is None for t, u, z, vz in cmds if t > entry["t"])


def test_the_descent_goes_on_when_the_state_comes_back_until_a_gcs_changes_the_mode():
    sup = supervisor()
    s = hovering(sup)
    fs = Failsafes(FailsafeConfig(), sup, G)
    took_over = []
    fs.on_takeover = lambda: took_over.append(True)
    fly_state_loss(fs, sup, s, FlightController(controller_config()), until=1.0, fresh_from=0.6)
    assert fs.descending and sup.mode == Mode.LAND and sup.armed and sup.status().failsafe == "state_loss"
    assert [e["phase"] for e in events(sup)] == ["entry", "state_back"]      # said once
    assert fs.takeover(1.0, state_fresh=False) == "failsafe: no state estimate, mode change refused"
    assert fs.descending
    assert fs.takeover(1.0, state_fresh=True) is None and not fs.descending and took_over
    assert events(sup)[-1]["phase"] == "exit" and sup.sensors == (0, 0) and sup.status().failsafe is None


def test_a_descent_disarmed_by_a_gcs_ends():
    sup = supervisor()
    s = hovering(sup)
    fs = Failsafes(FailsafeConfig(), sup, G)
    ctrl = FlightController(controller_config())
    fly_state_loss(fs, sup, s, ctrl, until=0.5)
    assert fs.descending and sup.disarm(0.5, force=True)[0] == 0
    sample = imu_sample(hil_sensor(quat(), -1.8), ImuOffsets())
    assert fs.state_lost(0.501, s, sample, 0.1, ctrl) is None and not fs.descending and fs.blind is None
    assert sup.sensors == (0, 0)


def test_state_loss_on_the_ground_disarms():
    sup = supervisor()
    s = VehicleState(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), quat(), (0.0, 0.0, 0.0))
    sup.observe(s)
    sup.arm(0.0, s)
    fs = Failsafes(FailsafeConfig(), sup, G)
    assert fs.state_lost(0.2, s, imu_sample(hil_sensor(quat(), 0.0), ImuOffsets()), 0.1, None) is None
    assert not sup.armed and events(sup)[0]["action"] == "disarm" and sup.failsafe is None and fs.blind is None


class Mission(Supervisor):
    """A supervisor whose hold/RTL/land only record themselves (the plans are the supervisor's tests')."""

    def __init__(self):
        super().__init__(SupervisorConfig(), lambda *a: None)
        self.calls = []

    def hold(self, t, s):
        self.calls.append(("hold", t))
        self._set_mode(Mode.HOLD)

    def rtl(self, t, s):
        self.calls.append(("rtl", t))
        self._set_mode(Mode.RTL)

    def land(self, t, s):
        self.calls.append(("land", t))
        self._set_mode(Mode.LAND)


def flying_mission():
    sup = Mission()
    s = hovering(sup)
    sup._set_mode(Mode.MISSION)
    return sup, s


@pytest.mark.parametrize("act, mode", [(1, Mode.HOLD), (2, Mode.RTL), (3, Mode.LAND)])
def test_gcs_link_loss_acts_after_com_dl_loss_t_and_keeps_its_action_when_the_link_returns(act, mode):
    sup, s = flying_mission()
    fs = Failsafes(FailsafeConfig(dl_loss_t=2.0, dll_action=act), sup, G)
    assert fs.due == math.inf                     # no GCS heard yet: never acts
    fs.gcs_heartbeat(1.0)
    fs.gcs_heartbeat(1.5)
    t = 1.5
    while t < 10.0 and not sup.calls:
        t = round(t + DT, 9)
        if t >= fs.due:
            fs.tick(t, s)
    assert sup.mode == mode and sup.calls == [(mode.name.lower(), t)]
    assert 2.0 < t - 1.5 <= 2.0 + DT + 1e-9
    e = events(sup)[0]
    assert (e["name"], e["action"], e["since"]) == ("gcs_link_loss", mode.name.lower(), 1.5)
    fs.gcs_heartbeat(5.0)                         # the link returns: the action goes on
    assert sup.mode == mode and sup.status().failsafe == "gcs_link_loss" and events(sup)[-1]["phase"] == "exit"
    assert (6, "GCS link regained: the failsafe goes on until a GCS changes the mode") in texts(sup)
    assert fs.takeover(5.1, True) is None and sup.status().failsafe is None


def test_gcs_link_loss_terminates_with_nav_dll_act_5_and_only_announces_with_0():
    sup, s = flying_mission()
    fs = Failsafes(FailsafeConfig(dl_loss_t=1.0, dll_action=5), sup, G)
    fs.gcs_heartbeat(0.0)
    fs.tick(1.0 + DT, s)
    assert not sup.armed and any("flight termination" in txt for _, txt in texts(sup))
    sup, s = flying_mission()
    fs = Failsafes(FailsafeConfig(dl_loss_t=1.0, dll_action=0), sup, G)
    fs.gcs_heartbeat(0.0)
    fs.tick(1.0 + DT, s)
    assert sup.armed and sup.mode == Mode.MISSION and events(sup)[0]["action"] is None
    assert (4, "GCS link lost") in texts(sup)
    sup = supervisor()                            # disarmed: logged, not said
    fs = Failsafes(FailsafeConfig(dl_loss_t=1.0, dll_action=1), sup, G)
    fs.gcs_heartbeat(0.0)
    fs.tick(1.0 + DT, None)
    fs.gcs_heartbeat(2.0)
    assert [e["phase"] for e in events(sup)] == ["entry", "exit"] and texts(sup) == []


def test_gps_loss_is_announced_and_shown_in_the_health_bits_and_changes_nothing_else():
    sup, s = flying_mission()
    fs = Failsafes(FailsafeConfig(gps_timeout_s=1.0), sup, G)
    fs.gps_fix(0.0, False)
    assert fs.due == math.inf                     # no fix seen yet: nothing to lose
    fs.gps_fix(0.1, True)
    fs.gps_fix(0.2, True)
    fs.gps_fix(0.3, False)                        # fix_type below 3D does not count
    assert fs.due == pytest.approx(1.2)
    fs.tick(1.2 + DT, s)
    assert sup.sensors[1] & SENSOR_GPS and not sup.sensors[1] & SENSOR_3D_GYRO
    assert sup.mode == Mode.MISSION and sup.armed and sup.calls == []
    assert texts(sup)[-1][0] == 4 and texts(sup)[-1][1].startswith("GPS lost")
    fs.gps_fix(2.0, True)
    assert sup.sensors == (0, 0) and texts(sup)[-1] == (6, "GPS regained")


def test_nav_dll_act_4_is_refused_by_the_configuration():
    with pytest.raises(ConfigError, match="NAV_DLL_ACT"):
        autopilot_config(overrides={"failsafe.dll_action": 4})
    assert autopilot_config(overrides={"failsafe.dll_action": 5}).failsafe["dll_action"] == 5


# ---------------------------------------------------------------------------------------- the GCS side

def test_only_a_gcs_heartbeat_arms_the_link_loss_failsafe_and_a_mode_change_without_state_is_refused():
    from pymavlink.dialects.v20 import common as mavlink
    from test_gcs_link import Rig, ack_of, texts as link_texts
    from quav_autopilot.link import gcs
    rig = Rig()
    fs = Failsafes(FailsafeConfig(dl_loss_t=1.0, dll_action=1), rig.sup, G)
    fresh = {"now": True}
    rig.vehicle.attach_failsafe(fs, lambda now: fresh["now"])
    rig.send(rig.g.heartbeat_encode(mavlink.MAV_TYPE_ONBOARD_CONTROLLER, 8, 0, 0, 4))   # a companion: not a GCS
    assert fs.gcs.last is None and fs.due == math.inf
    rig.now = 2.0
    rig.send(rig.g.heartbeat_encode(mavlink.MAV_TYPE_GCS, 8, 0, 0, 4))
    assert fs.gcs.last == 2.0 and fs.due == 3.0
    # armed in the air, the state-loss descent flying: DO_SET_MODE(HOLD) refused while the state is gone
    s = hovering(rig.sup, t=2.0)
    rig.vehicle.publish_state(s)
    fly_state_loss(fs, rig.sup, s, FlightController(controller_config()), until=2.3)
    assert fs.descending and rig.sup.mode == Mode.LAND
    fresh["now"] = False
    out = rig.command(gcs.MAV_CMD_DO_SET_MODE, *set_mode_hold())
    assert ack_of(out).result == mavlink.MAV_RESULT_DENIED
    assert "failsafe: no state estimate, mode change refused" in link_texts(out)
    fresh["now"] = True                          # the state is back: the GCS takes over
    out = rig.command(gcs.MAV_CMD_DO_SET_MODE, *set_mode_hold())
    assert ack_of(out).result == mavlink.MAV_RESULT_ACCEPTED and rig.sup.mode == Mode.HOLD and not fs.descending


def set_mode_hold():
    from quav_autopilot.link import modes
    base, custom = modes.encode(Mode.HOLD)
    return (base, *modes.unpack(custom))


def test_the_autopilot_announces_a_gps_fix_loss_from_hil_gps_and_its_health_bit_follows():
    from quav_autopilot.app import Autopilot
    from quav_wire import Encoder
    ap = Autopilot(autopilot_config(), controller_config())
    enc = Encoder(1, 200)

    def step(k, fix):
        t = k * 1000
        d = enc.hil_sensor(t, 0.0, 0.0, -9.81, 0.0, 0.0, 0.0, 0.2, 0.0, 0.4, 1013.0, 0.0, 0.0, 25.0, 0x1FFF, 0)
        if k % 100 == 0:
            d += enc.hil_gps(t, fix, 473977420, 85455940, 488000, 50, 50, 0, 0, 0, 0, 65535, 12)
        assert ap.on_hil(d) is not None
        ap.after_step(ap.clock.now)

    for k in range(1, 1001):                      # 1 s with a 3D fix
        step(k, 3)
    assert ap.supervisor.sensors == (0, 0)
    for k in range(1001, 2500):                   # then fix type 0 (gps_fix_loss): lost 1 s after the last fix
        step(k, 0)
    lost = [e.value for e in ap.vehicle.take_events() if e.kind == "failsafe"]
    assert [e["name"] for e in lost] == ["gps_loss"] and lost[0]["since"] == pytest.approx(1.0, abs=0.005)
    assert 1.0 < lost[0]["t"] - lost[0]["since"] <= 1.0 + DT + 1e-9
    assert ap.supervisor.sensors[1] == SENSOR_GPS


def test_the_imu_aided_source_counts_as_lost_fs_state_to_after_its_last_ground_truth_fix():
    import dataclasses
    from quav_autopilot.app import Autopilot
    from quav_wire import Encoder
    ap = Autopilot(dataclasses.replace(autopilot_config(), state_source="ground_truth_imu"), controller_config())
    enc = Encoder(1, 200)

    def step(k, truth):
        t = k * 1000
        d = enc.hil_sensor(t, 0.0, 0.0, -9.81, 0.0, 0.0, 0.0, 0.2, 0.0, 0.4, 960.0, 0.0, 490.0, 25.0, 0x1FFF, 0)
        if truth and k % 5 == 0:                  # 200 Hz, hovering 2 m above home
            d += enc.hil_state_quaternion(t, (1.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0, 473977420, 85455940, 490000,
                                          0, 0, 0, 0, 0, 0, 0, -1000)
        assert ap.on_hil(d) is not None
        ap.after_step(ap.clock.now)

    for k in range(1, 301):
        step(k, True)
    assert ap.supervisor.arm(ap.clock.now, ap.state)[0] == 0 and ap.supervisor.mode == Mode.HOLD
    for k in range(301, 600):                     # the IMU goes on, the ground truth stops after 300 ms
        step(k, False)
    entry, = [e.value for e in ap.vehicle.take_events() if e.kind == "failsafe"]
    assert entry["action"] == "descend" and entry["since"] == pytest.approx(0.3)
    assert 0.1 < entry["t"] - 0.3 <= 0.1 + DT + 1e-9
    assert ap.supervisor.mode == Mode.LAND and ap.failsafe.descending


def test_imu_samples_without_their_flags_or_broken_are_not_used():
    off = ImuOffsets(accel=(0.1, 0.0, 0.0), gyro=(0.0, 0.01, 0.0))
    f, w, b = imu_sample(hil_sensor(quat(), -2.0), off)
    assert f == pytest.approx((-0.1, 0.0, -G)) and w == pytest.approx((0.0, -0.01, 0.0)) and b == 490.0
    assert imu_sample(hil_sensor(quat(), -2.0, imu=False, baro=False), off) == (None, None, None)
    bad = hil_sensor(quat(), -2.0)
    bad.xacc, bad.zgyro = float("nan"), 1e6
    assert imu_sample(bad, off) == (None, None, 490.0)
    assert imu_sample(None, off) == (None, None, None)


def test_heartbeat_says_critical_while_a_failsafe_is_in_force():
    from quav_autopilot.link.mavlink_ids import MAV_STATE_ACTIVE, MAV_STATE_CRITICAL
    from test_gcs_link import Rig
    rig = Rig()
    rig.set_state(p=(0.0, 0.0, -2.0))
    assert rig.sup.arm(0.0, rig.vehicle.state)[0] == 0
    fs = Failsafes(FailsafeConfig(dl_loss_t=1.0, dll_action=1), rig.sup, G)
    assert rig.heartbeat().system_status == MAV_STATE_ACTIVE
    rig.sup._set_mode(Mode.MISSION)
    fs.gcs_heartbeat(0.0)
    rig.now = 1.0 + DT
    rig.set_state(p=(0.0, 0.0, -2.0))
    fs.tick(rig.now, rig.vehicle.state)
    assert rig.sup.mode == Mode.HOLD and rig.heartbeat().system_status == MAV_STATE_CRITICAL
