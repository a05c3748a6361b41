"""The autopilot app and the plant in one process, exchanging real MAVLink bytes; a GCS on ap.gcs.

No sockets, no processes, no clocks: the loop below is lockstep SITL with the UDP hops replaced by
function calls. Per step k:

    plant (HilLink.sample) --HIL_SENSOR + ODOMETRY (+ HIL_GPS, HIL_STATE_QUATERNION), float32-->
    Autopilot.on_hil --HIL_ACTUATOR_CONTROLS--> decoded here: w = u * omega_max --> Plant.step

with the plant's rules applied by this harness: disarmed => rotors at 0, a held plant (the paper
start) released by the first actuator message with SAFETY_ARMED and AUTO_ENABLED, a sample nobody
answered sent again. Every 4 ms of simulated time (as the runner does) the GCS side is served: a
pymavlink GCS (sysid 255) packs COMMAND_LONG / mission protocol messages, the vehicle parses them
and `ap.gcs.handle`s them; what `handle`/`tick` return is packed with `ap.gcs.encode` and parsed
again at the GCS. The mission is uploaded with gcs_tools' MissionClient.

The tracking summaries are compared with gcs_tools.offline.fly (the same controller and plant wired
directly, double precision, no smoother). The last test corrupts the link mid-flight (garbage, bad
CRCs, truncation, replays, non-finite ODOMETRY) and flies a clean twin alongside for comparison.
"""
import math
import os
import random
import sys

os.environ.setdefault("MAVLINK20", "1")

import pytest
from pymavlink.dialects.v20 import common as mavlink

from gcs_tools import offline
from gcs_tools.mission_client import MissionClient
from gcs_tools.mission_files import ground_items, paper_items
from quav_autopilot.app import Autopilot
from quav_autopilot.config import autopilot_config
from quav_autopilot.control.config import controller_config
from quav_autopilot.guidance import paper_mission
from quav_autopilot.link.gcs import GcsLink
from quav_autopilot.runtime.supervisor import Landed, Mode
from quav_sitl_plant.dynamics import Plant
from quav_sitl_plant.hil import HilLink
from quav_sitl_plant.runner import PAPER_START
from quav_sitl_plant.scenario import load_scenario
from quav_sitl_plant.vehicle import load_vehicle
from quav_wire import MSG_ID_HIL_ACTUATOR_CONTROLS, MSG_ID_HIL_GPS, MSG_ID_HIL_SENSOR, MSG_ID_ODOMETRY, FrameParser
from quav_wire.codec import Encoder

GCS = (255, 190)
SAFETY_ARMED, AUTO_ENABLED, LOCKSTEP = 128, 4, 1
GCS_PERIOD_US = 4000
INERTIA = "as-simulated"
MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_MISSION_START, MAV_CMD_SET_MESSAGE_INTERVAL = 400, 300, 511
MAV_LANDED_STATE_ON_GROUND = 1
PAPER = paper_mission()
ZERO4 = (0.0, 0.0, 0.0, 0.0)


class InProcessSitl:
    """Plant + autopilot + GCS in one process (see the module doc); sensors: the plant's SensorSuite;
    start: where a paper-start plant is held (default PAPER_START)."""

    def __init__(self, scenario: str, log=None, sensors=None, start=PAPER_START):
        sc = self.scenario = load_scenario(scenario)
        cfg = autopilot_config()
        ctrl = controller_config(overrides={"model.inertia": INERTIA, **sc.autopilot})
        self.ap = Autopilot(cfg, ctrl, log)
        self.ap.attach_gcs(GcsLink(self.ap.vehicle, sysid=cfg.sysid, compid=cfg.compid, params=self.ap.param_service))
        self.sysid = cfg.sysid
        vehicle = load_vehicle(inertia=INERTIA, overrides=sc.vehicle_overrides())
        if sc.start == "paper":      # as quav_sitl_plant.runner.make_plant
            self.plant = Plant(vehicle, ctrl.dt, position=start, held=True, wrench=sc.wrench)
        else:
            self.plant = Plant(vehicle, ctrl.dt, position=(0.0, 0.0, 0.0), wrench=sc.wrench)
        self.hil = HilLink(self.plant, sensors, sysid=cfg.sysid)
        self.omega_max = self.plant.rotors.omega_max
        self._sample, self._sample_us = b"", -1
        self.act_parser = FrameParser()
        self.omega = ZERO4
        self.last_mode = 0
        self.last_u = ZERO4
        self.released_at_us = None
        self.resends = 0
        self.steps = 0
        # the GCS
        self.g = mavlink.MAVLink(None, *GCS)
        self.vparse = mavlink.MAVLink(None)         # vehicle side: parses what the GCS sends
        self.gparse = mavlink.MAVLink(None)         # GCS side: parses what the vehicle sends
        self.to_vehicle: list[bytes] = []
        self.rx: list = []                          # everything the GCS received, parsed
        self.client: MissionClient | None = None
        self.next_gcs_us = 0

    # ------------------------------------------------------------------ HIL

    @property
    def t_us(self) -> int:
        return self.hil.time_us

    def sample(self) -> bytes:
        """The plant's datagram of this step (built once: a re-sent sample is the same bytes)."""
        if self._sample_us != self.t_us:
            self._sample, self._sample_us = self.hil.sample(), self.t_us
        return self._sample

    def step(self, datagrams=None) -> None:
        """One lockstep step: the sample (or `datagrams`, e.g. corrupted ones) to the autopilot, its
        reply to the plant, the GCS side if due, one physics step."""
        t_us = self.t_us
        answer = None
        for d in (datagrams if datagrams is not None else (self.sample(),)):
            reply = self.ap.on_hil(d)
            if reply is not None:
                answer = self._actuator(reply, t_us) or answer
        if answer is None:                          # nobody answered sample k: send it again
            self.resends += 1
            answer = self._actuator(self.ap.on_hil(self.sample()), t_us)
            assert answer is not None, f"no actuator reply to the sample at {t_us} us"
        self._apply(answer)
        now = self.ap.clock.now
        self.ap.after_step(now)
        if self.ap.clock.now_us >= self.next_gcs_us:
            self.next_gcs_us = self.ap.clock.now_us + GCS_PERIOD_US
            self._serve_gcs(now)
        if self.plant.held and self.last_mode & SAFETY_ARMED and self.last_mode & AUTO_ENABLED:
            self.plant.release()
            self.released_at_us = t_us
        self.plant.step(self.omega if self.last_mode & SAFETY_ARMED else ZERO4)
        self.steps += 1

    def _actuator(self, reply: bytes, t_us: int):
        frames = self.act_parser.feed(reply)
        assert [f.msgid for f in frames] == [MSG_ID_HIL_ACTUATOR_CONTROLS], frames
        f = frames[0]
        assert f.sysid == self.sysid and f.msg.flags & LOCKSTEP
        return f.msg if f.msg.time_usec == t_us else None

    def _apply(self, m) -> None:
        u = m.controls[:4]
        assert all(0.0 <= x <= 1.0 for x in u), u
        self.last_u = tuple(u)
        self.omega = tuple(x * self.omega_max for x in u)     # the wire map w = u * omega_max
        self.last_mode = m.mode

    # ------------------------------------------------------------------ GCS

    def send(self, msg) -> None:
        buf = msg.pack(self.g)
        self.g.seq = (self.g.seq + 1) % 256
        self.to_vehicle.append(buf)

    def _serve_gcs(self, now: float) -> None:
        gcs = self.ap.gcs
        out = []
        inbox, self.to_vehicle = self.to_vehicle, []
        for buf in inbox:
            for m in self.vparse.parse_buffer(buf) or []:
                out += gcs.handle(m, now)
        out += gcs.tick(now)
        got = []
        for m in out:
            got += self.gparse.parse_buffer(gcs.encode(m)) or []
        assert gcs.handler_errors == 0, gcs.last_error
        self.rx += got
        if self.client is not None and self.client.busy:
            for m in got:
                for r in self.client.handle(m, now):
                    self.send(r)
            for r in self.client.tick(now):
                self.send(r)

    def run(self, seconds: float, until=None) -> bool:
        for _ in range(int(round(seconds / self.plant.dt))):
            self.step()
            if until is not None and until():
                return True
        return until is None

    def command(self, cmd: int, *params, timeout: float = 1.0):
        """COMMAND_LONG from the GCS; runs until its COMMAND_ACK is back and returns it."""
        p = list(params) + [0.0] * (7 - len(params))
        mark = len(self.rx)
        self.send(self.g.command_long_encode(self.sysid, 1, cmd, 0, *p))
        acks = lambda: [m for m in self.rx[mark:] if m.get_type() == "COMMAND_ACK" and m.command == cmd]  # noqa: E731
        assert self.run(timeout, until=lambda: bool(acks())), f"no COMMAND_ACK for {cmd}"
        return acks()[0]

    def upload(self, items) -> None:
        self.client = MissionClient(*GCS)
        for m in self.client.start_upload(items, (self.sysid, 1), self.ap.clock.now):
            self.send(m)
        assert self.run(3.0, until=lambda: self.client.done)
        assert self.client.ok, self.client.error

    def of_type(self, name: str) -> list:
        return [m for m in self.rx if m.get_type() == name]

    def texts(self) -> list[str]:
        return [m.text for m in self.of_type("STATUSTEXT")]

    def reached(self) -> list[int]:
        return [m.seq for m in self.of_type("MISSION_ITEM_REACHED")]

    # ------------------------------------------------------------------ the usual flight

    def prepare(self, items) -> None:
        """Plant and autopilot up, streams slowed down, mission uploaded, armed."""
        self.run(0.05)
        for msgid in (30, 32, 33):      # ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT at 2 Hz
            assert self.command(MAV_CMD_SET_MESSAGE_INTERVAL, msgid, 500000).result == 0
        self.upload(items)
        ack = self.command(MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        assert ack.result == 0, self.texts()
        assert self.ap.supervisor.armed

    def start(self) -> float:
        assert self.command(MAV_CMD_MISSION_START, 0.0, 0.0).result == 0, self.texts()
        return self.ap.clock.now


def compare_peaks(ours: dict, ref: dict, floor: float = 1e-5) -> tuple[list, list]:
    """Rows (quantity, ours, reference, ours/ref - 1) of the position and attitude peaks; the second
    list holds the rows whose reference is above `floor`."""
    rows = []
    for block in ("peak", "after_2s_peak"):
        for key, names in (("pos", "xyz"), ("att", ("roll", "pitch", "yaw"))):
            for i, name in enumerate(names):
                a, b = ours[block][key][i], ref[block][key][i]
                rows.append((f"{block} {key} {name}", a, b, a / b - 1.0 if b else math.inf))
    return rows, [r for r in rows if r[2] > floor]


_offline: dict = {}


def offline_summary(scenario: str) -> dict:
    if scenario not in _offline:
        _offline[scenario] = offline.fly(offline.build_run(scenario, INERTIA))
    return _offline[scenario]


def fly_paper(scenario: str) -> tuple[InProcessSitl, dict]:
    sim = InProcessSitl(scenario)
    sim.prepare(paper_items())
    assert sim.plant.held and sim.ap.supervisor.mode == Mode.HOLD
    t0 = sim.start()
    sup = sim.ap.supervisor
    assert sim.run(PAPER.duration + 1.0, until=lambda: sup.mission_done)
    t_done = sim.ap.clock.now
    sim.run(0.1)                                    # the GCS side gets the last events
    # released by the first actuator message with AUTO_ENABLED: the one answering the next sample
    assert sim.released_at_us == int(round(t0 * 1e6)) + 1000
    assert t_done - t0 == pytest.approx(PAPER.duration, abs=0.0015)
    return sim, sim.ap.mission_summary()


@pytest.mark.parametrize("scenario", ["S1", "S5"])
def test_paper_mission_in_process_matches_the_offline_loop(scenario):
    sim, ours = fly_paper(scenario)
    sup = sim.ap.supervisor
    # the mission as the GCS saw it
    assert sim.reached() == [0, 1, 2]
    assert sim.texts().count("mission complete") == 1
    assert sup.mode == Mode.HOLD and sup.armed and sup.landed == Landed.IN_AIR
    final = sim.of_type("MISSION_CURRENT")[-1]
    assert (final.seq, final.total, final.mission_state) == (2, 3, 5)      # MISSION_STATE_COMPLETE
    assert math.dist(sim.plant.position, (4.0, 1.0, -4.5)) < 1e-4
    # a clean link: nothing dropped, no control step missed
    st = sim.ap.stats_dict()
    assert st["stale_samples"] == st["backwards_samples"] == st["control_errors"] == 0
    assert sim.resends == 0 and sim.ap.source_stats.accepted == sim.steps
    assert sim.ap.parser.stats.bad_crc == sim.ap.parser.stats.truncated == sim.ap.parser.stats.garbage_bytes == 0
    assert ours["samples"] == pytest.approx(PAPER.duration * 1000, abs=2)
    assert st["rotor_failure"] is None and st["fdi_updates"] > 100 * (PAPER.duration - 1)   # on, and silent
    ref = offline_summary(scenario)
    rows, compared = compare_peaks(ours, ref)
    table = "\n".join(f"{q:28s} ours {a:.3e} offline {b:.3e} ({d:+.2%})" for q, a, b, d in rows)
    for q, a, b, d in compared:
        assert abs(d) <= 0.05, f"{q}: {a:.4e} vs offline {b:.4e}\n{table}"
    if scenario == "S1":
        # no peak above 1e-5: float32 positions through the smoother, both far under the paper's
        assert not compared, table
        assert max(ours["peak"]["pos"]) < 1e-6 and max(ref["peak"]["pos"]) < 1e-6, table
        assert max(ours["peak"]["att"]) < 1e-5 and ours["peak"]["att"][2] < 1e-6, table
        for i in (0, 1):    # roll and pitch: the controller's own transient, not wire noise
            assert ours["peak"]["att"][i] == pytest.approx(ref["peak"]["att"][i], rel=0.25), table
    else:
        assert len(compared) >= 4, table    # z, and roll, pitch, yaw peaks
        assert sim.plant.wrench_active
        f_e, tau_e = ours["final"]["f_e"], ours["final"]["tau_e"]
        assert math.dist(f_e, (0.0, 0.0, 2.0)) < 0.02, f_e
        assert max(abs(x - 0.05) for x in tau_e) < 5e-4, tau_e


def test_ground_start_takes_off_flies_lands_and_disarms():
    sim = InProcessSitl("ground")
    assert sim.plant.on_ground
    items = ground_items()
    sim.prepare(items)
    sup = sim.ap.supervisor
    sim.run(0.5)
    # armed on the ground: idle, still on it
    assert sup.landed == Landed.ON_GROUND and sim.ap.ref is None
    assert sim.last_mode & SAFETY_ARMED and not sim.last_mode & AUTO_ENABLED
    assert sim.last_u == pytest.approx((sim.ap.idle,) * 4)
    assert sim.plant.on_ground and sim.plant.position == (0.0, 0.0, 0.0)
    t0 = sim.start()
    seen = set()
    done = sim.run(PAPER.duration + 60.0, until=lambda: seen.add(sup.landed) or not sup.armed)
    assert done, (sup.mode, sup.landed, sim.plant.position)
    t_end = sim.ap.clock.now
    sim.run(1.0)
    # the climb, the paper mission and the descent: 8.75 s + 150 s + 19.6875 s, then touchdown
    assert t_end - t0 == pytest.approx(2.1875 * 2 / 0.5 + PAPER.duration + 2.1875 * 4.5 / 0.5, abs=0.6)
    assert {Landed.TAKEOFF, Landed.IN_AIR, Landed.LANDING} <= seen
    assert sup.landed == Landed.ON_GROUND and not sup.armed and sup.mode == Mode.HOLD
    assert sim.of_type("EXTENDED_SYS_STATE")[-1].landed_state == MAV_LANDED_STATE_ON_GROUND
    assert not sim.of_type("HEARTBEAT")[-1].base_mode & SAFETY_ARMED
    assert not sim.last_mode & SAFETY_ARMED and sim.last_u == ZERO4
    texts = sim.texts()
    assert "landed: disarming" in texts and "disarmed" in texts and texts.count("mission complete") == 1
    assert sim.reached() == list(range(len(items)))
    # the truth: on the ground below the paper mission's end, motors off
    assert sim.plant.on_ground and sim.plant.position[2] == 0.0
    assert math.hypot(sim.plant.position[0] - 4.0, sim.plant.position[1] - 1.0) < 1e-3
    summary = sim.ap.mission_summary()
    assert summary["duration_s"] == pytest.approx(t_end - t0, abs=0.01)
    assert max(summary["peak"]["pos"]) < 1e-4 and max(summary["peak"]["att"]) < 1e-3, summary["peak"]
    # the rotor failure detector ran through the take-off, the mission and the landing, and stayed silent
    st = sim.ap.stats_dict()
    assert st["rotor_failure"] is None and st["fdi_updates"] > 100 * PAPER.duration


# ---------------------------------------------------------------------------------------- bad input

class Corruptor:
    """Builds broken datagrams from the plant's real sample of the step."""

    def __init__(self, sim: InProcessSitl, seed: int = 7):
        self.sim = sim
        self.rng = random.Random(seed)
        self.parser = FrameParser()

    def frames(self, data: bytes):
        fs = self.parser.feed(data)
        assert [f.msgid for f in fs[:2]] == [MSG_ID_HIL_SENSOR, MSG_ID_ODOMETRY]
        return fs

    def garbage(self) -> bytes:
        """Random bytes without a MAVLink magic byte: all of it is garbage, no frame candidate."""
        return bytes(b for b in self.rng.randbytes(self.rng.randint(1, 300)) if b not in (0xFD, 0xFE)) or b"x"

    def noise(self) -> bytes:
        """Random bytes, magic bytes included."""
        return self.rng.randbytes(self.rng.randint(1, 400))

    @staticmethod
    def flip(raw: bytes, at: int) -> bytes:
        return raw[:at] + bytes((raw[at] ^ 0x5A,)) + raw[at + 1:]

    def odometry(self, data: bytes, **changes) -> bytes:
        """The sample with its ODOMETRY re-encoded with `changes` (same sender and sequence number)."""
        fs = self.frames(data)
        odo = fs[1]
        rec = odo.msg._replace(**changes)
        enc = Encoder(odo.sysid, odo.compid, odo.seq)
        return b"".join(f.raw if f is not odo else enc.encode(rec) for f in fs)


def snapshot(sim):
    return {**sim.ap.parser.stats.as_dict(), **{"src_" + k: v for k, v in sim.ap.source_stats.as_dict().items()},
            "samples": sim.ap.sensor_samples, "backwards": sim.ap.backwards_samples}


def delta(a, b):
    return {k: b[k] - a[k] for k in b if b[k] != a[k]}


def test_garbage_truncated_bad_crc_and_nan_odometry_are_dropped_and_counted():
    nan, inf = math.nan, math.inf
    twin = InProcessSitl("S1")                # the same flight over a clean link
    sim = InProcessSitl("S1")
    for s in (twin, sim):
        s.prepare(paper_items())
        s.start()
        s.run(2.0)
    assert sim.steps == twin.steps and sim.plant.state == twin.plant.state
    bad = Corruptor(sim)
    expect = {"bad_crc": 0, "truncated": 0, "src_nonfinite": 0, "src_bad_quaternion": 0, "backwards": 0}
    old_sample = None
    worst = att_err_bad = 0.0
    for k in range(3000):                    # 3 s of flight (mid helix) with bad input in 2 of them
        if k:
            worst = max(worst, math.dist(sim.plant.position, twin.plant.position))
        twin.step()
        if k >= 2000 or k % 100 not in range(0, 40):
            sample = sim.sample()
            if k == 50:
                old_sample = sample
            sim.step([sample])
            continue
        j = k % 100
        sample = sim.sample()
        fs = bad.frames(sample)
        hs, odo = fs[0].raw, fs[1].raw
        before = snapshot(sim)
        if j == 0:                           # garbage, then the sample
            g = bad.garbage()
            assert sim.ap.on_hil(g) is None
            d = delta(before, snapshot(sim))
            assert d == {"bytes_in": len(g), "garbage_bytes": len(g)}, d
            sim.step([sample])
        elif j == 1:                         # random noise (may hold frame candidates), then the sample
            n = bad.noise()
            assert sim.ap.on_hil(n) is None
            d = delta(before, snapshot(sim))
            # (random bytes can frame as an unknown message id, which passes without a CRC check)
            assert d.get("frames", 0) == d.get("unknown_msgid", 0) and d["bytes_in"] == len(n), d
            assert not {"samples", "src_accepted", "decode_errors"} & set(d), d
            sim.step([sample])
        elif j == 2:                         # bad CRC in HIL_SENSOR: no sample; the plant sends it again
            resends = sim.resends
            sim.step([bad.flip(hs, len(hs) - 1) + sample[len(hs):]])
            assert sim.resends == resends + 1
            d = delta(before, snapshot(sim))
            assert d["bad_crc"] >= 1 and d["samples"] == 1 and d["src_accepted"] >= 1, d
        elif j == 3:                         # bad CRC in ODOMETRY's payload: the sample is used, the state not
            sim.step([hs + bad.flip(odo, 20) + sample[len(hs) + len(odo):]])
            d = delta(before, snapshot(sim))
            assert d["bad_crc"] >= 1 and d["samples"] == 1 and "src_accepted" not in d, d
        elif j == 4:                         # truncated inside ODOMETRY
            sim.step([sample[:len(hs) + len(odo) // 2]])
            d = delta(before, snapshot(sim))
            assert d["truncated"] >= 1 and d["samples"] == 1 and "src_accepted" not in d, d
        elif j == 5:                         # truncated inside HIL_SENSOR: nothing; sent again
            resends = sim.resends
            sim.step([sample[:len(hs) - 5]])
            assert sim.resends == resends + 1
            d = delta(before, snapshot(sim))
            assert d["truncated"] >= 1 and d["samples"] == 1, d
        elif j == 6 and old_sample is not None:     # a replayed old sample: time went backwards
            resends = sim.resends
            sim.step([old_sample])
            assert sim.resends == resends + 1
            d = delta(before, snapshot(sim))
            assert d["backwards"] == 1 and d["samples"] == 1 and d["src_accepted"] == 1, d
            expect["backwards"] += 1
        elif 10 <= j < 30:                   # 20 ms of NaN / inf ODOMETRY (under the 0.1 s state timeout)
            change = [dict(x=nan), dict(q=(nan, 0.0, 0.0, 0.0)), dict(vz=inf), dict(yawspeed=nan)][j % 4]
            sim.step([bad.odometry(sample, **change)])
            d = delta(before, snapshot(sim))
            assert d.get("src_nonfinite") == 1 and d["samples"] == 1 and "src_accepted" not in d, d
            expect["src_nonfinite"] += 1
        elif 30 <= j < 33:                   # a non-unit quaternion
            sim.step([bad.odometry(sample, q=(2.0, 0.0, 0.0, 0.0))])
            expect["src_bad_quaternion"] += 1
        else:
            sim.step([sample])
        # a rejected candidate is counted by reason; scanning resumes after its magic byte and may
        # find more candidates in the same bytes (counted too): keep the totals exact
        d = delta(before, snapshot(sim))
        for key in ("bad_crc", "truncated"):
            expect[key] += d.get(key, 0)
        att_err_bad = max(att_err_bad, max(map(abs, sim.ap.controller.inner.error)))
    assert sim.steps == twin.steps
    st = sim.ap.parser.stats
    assert (st.bad_crc, st.truncated) == (expect["bad_crc"], expect["truncated"])
    assert st.bad_crc >= 2 * 20 and st.truncated >= 2 * 20
    assert st.decode_errors == 0
    assert sim.ap.source_stats.nonfinite == expect["src_nonfinite"] == 20 * 20
    assert sim.ap.source_stats.bad_quaternion == expect["src_bad_quaternion"] == 20 * 3
    assert sim.ap.backwards_samples == expect["backwards"] > 0
    assert sim.ap.control_errors == 0 and sim.ap.stale_samples == 0
    assert sim.ap.stats_dict()["state_source"]["nonfinite"] == expect["src_nonfinite"]
    # nothing else was disturbed
    sup = sim.ap.supervisor
    assert sup.armed and sup.mode == Mode.MISSION and not sup.mission_done
    assert sim.ap.gcs.handler_errors == 0
    # every sample without a usable state kept the last command instead of re-running the cascade on
    # the old state: bad ODOMETRY CRC, ODOMETRY truncated, 20 non-finite, 3 bad quaternions per burst
    assert sim.ap.held_commands == 20 * (1 + 1 + 20 + 3)
    assert twin.ap.held_commands == 0
    # the flight went on: a 20 ms blind spot every 0.1 s for 2 s (the harshest part) moves the vehicle
    # by micrometres off its twin's path; the errors decay again (slowly: the -K2/K1 pole, 2 s) once
    # the link is clean, and the vehicle ends within a micrometre of its twin
    assert worst < 2e-5, worst
    assert math.dist(sim.plant.position, twin.plant.position) < 1e-6
    ours = sim.ap.mission_summary()
    assert max(ours["peak"]["pos"]) < 1e-4 and max(ours["peak"]["att"]) < 1e-3, ours["peak"]
    assert max(map(abs, sim.ap.controller.inner.error)) < 0.3 * att_err_bad
    assert sim.ap.gcs.sent_types.get("HEARTBEAT", 0) >= 5    # and the GCS side kept being served


def test_a_parameter_set_in_flight_changes_the_next_control_step_and_is_logged(tmp_path):
    """PARAM_SET over MAVLink mid-mission, against a twin that gets none: a refused set (out of range,
    unknown name, a disarmed-only parameter) changes nothing at all; an accepted gain changes the very
    next control step, is echoed as PARAM_VALUE and lands in the log."""
    from quav_telemetry import LogWriter, read_log

    log = LogWriter(tmp_path / "autopilot.mcap")
    sim, twin = InProcessSitl("S1", log=log), InProcessSitl("S1")
    for s in (sim, twin):
        s.prepare(paper_items())
        s.start()

    def both(seconds: float) -> None:
        for _ in range(int(round(seconds * 1000))):
            sim.step()
            twin.step()
            assert sim.last_u == twin.last_u

    def values(name: str) -> list:
        return [m for m in sim.rx if m.get_type() == "PARAM_VALUE" and m.param_id == name]

    both(1.0)
    for name, value in ((b"ISMC_ATT_K1_R", -3.0), (b"NO_SUCH_PARAM", 1.0), (b"CTRL_RATE_HZ", 500.0)):
        sim.send(sim.g.param_set_encode(sim.sysid, 1, name, value, 9))
    both(0.05)                                   # served within 4 ms: nothing changed, to the last bit
    assert [m.param_value for m in values("ISMC_ATT_K1_R")] == [220.0]
    assert [m.param_value for m in values("CTRL_RATE_HZ")] == [1000.0]
    texts = "".join(sim.texts())                 # long texts come in 50-byte chunks
    assert "outside" in texts and "unknown parameter 'NO_SUCH_PARAM'" in texts and "disarmed" in texts
    assert sim.ap.params.changes == 0

    sim.send(sim.g.param_set_encode(sim.sysid, 1, b"ISMC_ATT_K1_R", 150.0, 9))
    for _ in range(10):
        sim.step()
        twin.step()
        if sim.ap.controller.inner.gains.k1[0] == 150.0:
            break
        assert sim.last_u == twin.last_u
    else:
        raise AssertionError("the set was not served within 10 steps")
    # this step was computed before the set arrived; the next one flies the new gain (seen in the
    # double-precision torque: S1's attitude errors are micro-radians, below the float32 wire's step)
    assert sim.ap.controller.tau == twin.ap.controller.tau
    sim.step()
    twin.step()
    assert sim.ap.controller.tau[0] != twin.ap.controller.tau[0]
    assert sim.ap.controller.tau[1:] == twin.ap.controller.tau[1:]      # roll's gain, roll's torque
    assert [m.param_value for m in values("ISMC_ATT_K1_R")] == [220.0, 150.0]
    assert sim.ap.ctrl_cfg.inner.k1 == (150.0, 200.0, 250.0)
    assert sim.ap.running_control                 # retuned in flight: no reset of the integrals
    t_set = sim.ap.clock.now
    sim.run(1.0)
    assert sim.ap.supervisor.mode == Mode.MISSION and max(map(abs, sim.ap.controller.inner.error)) < 1e-4
    log.close()
    logged = [m for _, m in read_log(tmp_path / "autopilot.mcap").messages("/autopilot/events")]
    events = [m for m in logged if m.get("kind") == "param"]
    assert len(events) == 1
    # the supervisor's events are in the log too: armed, the mode change, the refusals' texts
    assert {"kind": "armed", "value": True} in logged and {"kind": "mode", "value": "MISSION"} in logged
    assert any(m["kind"] == "text" and "param set refused" in m["value"] for m in logged)
    assert events[0]["name"] == "ISMC_ATT_K1_R" and events[0]["old"] == 220.0 and events[0]["new"] == 150.0


def test_ground_truth_with_the_imu_flies_the_paper_mission(monkeypatch):
    """PX4's simulator messages alone (HIL_SENSOR + HIL_STATE_QUATERNION, no ODOMETRY): the IMU-aided
    ground-truth source ("ground_truth_imu") flies the whole paper mission with the robust gains. The
    raw ground truth (1.1 cm, 1 cm/s, 200 Hz) would throw the vehicle off within seconds."""
    import dataclasses
    from quav_autopilot.control.config import load_profile

    base_ap, base_ctrl = autopilot_config, controller_config
    monkeypatch.setattr(sys.modules[__name__], "autopilot_config",
                        lambda: dataclasses.replace(base_ap(), state_source="ground_truth_imu"))
    monkeypatch.setattr(sys.modules[__name__], "controller_config",
                        lambda overrides=None: base_ctrl(overrides={**(overrides or {}), **load_profile("robust")}))
    sim = InProcessSitl("S1")
    assert sim.ap.inertial is not None
    sim.prepare(paper_items())
    sim.start()
    sup = sim.ap.supervisor
    assert sim.run(PAPER.duration + 1.0, until=lambda: sup.mission_done)
    s = sim.ap.mission_summary()
    assert s["duration_s"] == pytest.approx(PAPER.duration, abs=0.01)
    # measured: peaks 2.2 / 3.2 / 30 mm, 0.016 rad; RMS under 7 mm
    assert max(s["peak"]["pos"]) < 0.05 and max(s["peak"]["att"]) < 0.05, s["peak"]
    assert max(s["rms"]["pos"]) < 0.01
    # and the estimate stayed within the ground truth's resolution of the truth
    assert math.dist(sim.ap.state.p, sim.plant.position) < 0.01
    assert sim.ap.held_commands == 0 and sim.ap.control_errors == 0


# ---------------------------------------------------------------------------------------- calibration

def test_imu_calibration_measures_the_plants_biases_and_the_imu_source_then_flies(monkeypatch):
    """The plant's IMU has biases (gyro 0.02 / -0.015 / 0.03 rad/s, accel 0.3 / -0.2 / 0.15 m/s^2) and
    noise; the autopilot's state comes from HIL_SENSOR + HIL_STATE_QUATERNION ("ground_truth_imu").
    Uncalibrated, the take-off diverges; MAV_CMD_PREFLIGHT_CALIBRATION (gyro, then simple accel) over
    the GCS link finds the biases, broadcasts the CAL_* parameters, and the same take-off then holds
    within the bias-free run's centimetre. Measured: offsets within 2e-4 of the biases; hover error
    after 12 s 1.1 cm (bias-free 0.8 cm), uncalibrated kilometres."""
    import dataclasses
    from quav_autopilot.control.config import load_profile
    from quav_sitl_plant.sensors import SensorSuite, sensor_config

    gyro_bias, accel_bias = (0.02, -0.015, 0.03), (0.3, -0.2, 0.15)
    base_ap, base_ctrl = autopilot_config, controller_config
    monkeypatch.setattr(sys.modules[__name__], "autopilot_config",
                        lambda: dataclasses.replace(base_ap(), state_source="ground_truth_imu"))
    monkeypatch.setattr(sys.modules[__name__], "controller_config",
                        lambda overrides=None: base_ctrl(overrides={**(overrides or {}), **load_profile("robust")}))

    def vehicle(biased: bool) -> InProcessSitl:
        imu = {"gyro_noise": 0.005, "accel_noise": 0.05}
        if biased:
            imu.update(gyro_bias=list(gyro_bias), accel_bias=list(accel_bias))
        sim = InProcessSitl("ground", sensors=SensorSuite(sensor_config({"imu": imu})))
        sim.run(0.2)
        return sim

    def hover_error(sim: InProcessSitl) -> float:
        assert sim.command(MAV_CMD_COMPONENT_ARM_DISARM, 1.0).result == 0, sim.texts()
        assert sim.command(22, 0, 0, 0, 0, 0, 0, 2.0).result == 0, sim.texts()
        sim.run(12.0)
        return math.dist(sim.plant.position, sim.ap.ref.p)

    def calibrate(sim: InProcessSitl, *params) -> list:
        mark = len(sim.rx)
        first = sim.command(241, *params)
        assert first.result == 5 and first.progress == 0          # IN_PROGRESS
        acks = lambda: [m for m in sim.rx[mark:] if m.get_type() == "COMMAND_ACK" and m.command == 241]  # noqa: E731
        assert sim.run(5.0, until=lambda: acks()[-1].result != 5)
        return acks()

    def imu_mean(sim: InProcessSitl, seconds: float = 0.5):
        """Mean (accel, gyro) of the vehicle's HIGHRES_IMU over `seconds` (enabled at 100 Hz)."""
        mark = len(sim.rx)
        sim.run(seconds)
        got = [m for m in sim.rx[mark:] if m.get_type() == "HIGHRES_IMU"]
        assert len(got) >= 0.8 * seconds * 100, len(got)
        mean = lambda names: [sum(getattr(m, n) for m in got) / len(got) for n in names]  # noqa: E731
        return mean(("xacc", "yacc", "zacc")), mean(("xgyro", "ygyro", "zgyro"))

    sim = vehicle(biased=True)
    assert sim.command(MAV_CMD_SET_MESSAGE_INTERVAL, 105, 10000).result == 0          # HIGHRES_IMU
    acc, gyro = imu_mean(sim)                                # the biases show, uncalibrated
    assert gyro == pytest.approx(gyro_bias, abs=3e-3) and acc[0] == pytest.approx(accel_bias[0], abs=0.03)
    mark = len(sim.rx)
    gyro_acks = calibrate(sim, 1.0)
    # IN_PROGRESS at once and every 0.5 s of the 2 s run (progress rising), then ACCEPTED
    assert {a.result for a in gyro_acks[:-1]} == {5} and 5 <= len(gyro_acks) <= 6, gyro_acks
    assert [a.progress for a in gyro_acks] == sorted(a.progress for a in gyro_acks)
    assert (gyro_acks[-1].result, gyro_acks[-1].progress) == (0, 100)
    accel_acks = calibrate(sim, 0, 0, 0, 0, 4.0)
    assert accel_acks[-1].result == 0
    values = sim.ap.params.values
    assert [values[f"CAL_GYRO0_{a}OFF"] for a in "XYZ"] == pytest.approx(gyro_bias, abs=5e-4)
    assert [values[f"CAL_ACC0_{a}OFF"] for a in "XYZ"] == pytest.approx(accel_bias, abs=5e-3)
    # every GCS's copy follows: the six parameters were broadcast with their new values
    sent = {m.param_id: m.param_value for m in sim.rx[mark:] if m.get_type() == "PARAM_VALUE"}
    assert sent == pytest.approx({k: v for k, v in values.items() if k.startswith("CAL_")}, abs=1e-6)
    texts = sim.texts()
    assert "[cal] calibration done: gyro" in texts and "[cal] calibration done: accel" in texts
    sim.run(5.0)                       # the estimate settles onto the corrected accelerometer
    acc, gyro = imu_mean(sim)          # and the vehicle's IMU now reads a still vehicle
    assert gyro == pytest.approx((0.0, 0.0, 0.0), abs=3e-3) and acc == pytest.approx((0.0, 0.0, -9.81), abs=0.03)
    calibrated = hover_error(sim)

    clean = hover_error(vehicle(biased=False))
    uncalibrated = hover_error(vehicle(biased=True))
    assert calibrated < 0.02 and clean < 0.02, (calibrated, clean)
    assert uncalibrated > 1.0, uncalibrated


# ---------------------------------------------------------------------------------------- geofence

def test_a_fence_uploaded_over_the_link_stops_the_mission_at_its_edge():
    """A FENCE plan (an inclusion circle of 1 m about home, in lat/lon as QGC sends it) goes up over the
    mission protocol. The ground mission would leave it: its start is refused, naming the item. Started
    without the fence, with the fence uploaded in flight, the vehicle holds at the edge (GF_ACTION 2) and
    says so, SYS_STATUS shows the fence present, enabled and breached, and the mission pauses.
    Measured: the breach 21.6 s in, the vehicle at rest 1.04 m from home."""
    from quav_autopilot.link import mission_items as mi
    from quav_autopilot.link.mission_items import MissionItem

    sim = InProcessSitl("ground")
    lat, lon = sim.ap.cfg.home_lla[:2]
    fence = [MissionItem(0, mi.MAV_FRAME_GLOBAL_INT, mi.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, param1=1.0,
                         x=round(lat * 1e7), y=round(lon * 1e7), mission_type=mi.MAV_MISSION_TYPE_FENCE)]

    def upload_fence(items) -> None:
        sim.client = MissionClient(*GCS)
        for m in sim.client.start_upload(items, (sim.sysid, 1), sim.ap.clock.now, mi.MAV_MISSION_TYPE_FENCE):
            sim.send(m)
        assert sim.run(3.0, until=lambda: sim.client.done) and sim.client.ok, sim.client.error

    sim.run(0.05)
    upload_fence(fence)
    sup = sim.ap.supervisor
    assert sup.fence_active and len(sup.fence.zones) == 1
    sim.prepare(ground_items())
    mark = len(sim.rx)
    assert sim.command(MAV_CMD_MISSION_START, 0.0, 0.0).result == 2                 # DENIED
    assert any("leaves the geofence" in m.text for m in sim.rx[mark:] if m.get_type() == "STATUSTEXT")
    upload_fence([])                                                                # cleared
    assert not sup.fence_active
    sim.start()
    sim.run(5.0)
    upload_fence(fence)                                                             # in flight
    worst = [0.0]

    def watch():
        worst[0] = max(worst[0], math.hypot(*sim.plant.position[:2]))
        return sup.fence_breach is not None and sup.mode == Mode.HOLD
    assert sim.run(60.0, until=watch), (sup.mode, sim.plant.position)
    t_breach = sim.ap.clock.now
    sim.run(8.0, until=lambda: watch() and False)
    # braked to rest just past the edge (the reference brakes from mission speed), and stays there
    assert 1.0 < worst[0] < 1.2, worst[0]        # measured 1.04 m
    assert sup.mode == Mode.HOLD and sup.armed and not sup.mission_done
    assert any(t.startswith("geofence breached: outside every inclusion zone") for t in sim.texts())
    ss = sim.of_type("SYS_STATUS")[-1]
    GEOFENCE = 0x100000
    assert ss.onboard_control_sensors_present & GEOFENCE and ss.onboard_control_sensors_enabled & GEOFENCE
    assert not ss.onboard_control_sensors_health & GEOFENCE
    assert sim.of_type("MISSION_CURRENT")[-1].mission_state == 4        # PAUSED
    assert sim.ap.clock.now - t_breach >= 7.9


# ---------------------------------------------------------------------------------------- geodesy

def test_a_waypoint_1_km_away_in_lat_lon_is_flown_to_where_the_plant_and_the_vehicle_say_it_is(monkeypatch):
    """One map (quav_wire.geodesy) for the plant, the vehicle's telemetry and its missions. A NAV_WAYPOINT
    uploaded as lat/lon 1 km from home at bearing 60° (computed here by the spherical destination-point
    formula, not by the module) is decoded by the vehicle into local NED and flown; then the plant's
    HIL_GPS (from the truth) and the vehicle's GLOBAL_POSITION_INT and GPS_RAW_INT (from its estimate)
    each put the vehicle at that lat/lon within one unit of the 1e-7 deg encoding. Measured: 0 units;
    before the one map, HIL_GPS (flat map) was (+6, -10) units off in (lat, lon) and the telemetry (flat,
    6378 km) (-45, -139), about 1 m. To stay cheap, the plant starts held 5 m short of the target (where
    the azimuthal map puts 1 km at 60°: (500, 866) m). The robust gains: with the paper's the vehicle
    diverges there (seen 8 s in; the likely cause: ODOMETRY's float32 positions step by 6.1e-5 m beyond
    512 m, 128-256x coarser than at the paper mission's 2-4 m)."""
    from quav_autopilot.control.config import load_profile
    from quav_autopilot.link import mission_items as mi
    from quav_autopilot.link.mission_items import MissionItem
    from quav_wire.geodesy import EARTH_RADIUS_M

    base_ctrl = controller_config
    monkeypatch.setattr(sys.modules[__name__], "controller_config",
                        lambda overrides=None: base_ctrl(overrides={**(overrides or {}), **load_profile("robust")}))
    lat0, lon0, alt0 = autopilot_config().home_lla
    dist, bearing, alt = 1000.0, math.radians(60.0), 2.0
    d, p1 = dist / EARTH_RADIUS_M, math.radians(lat0)
    p2 = math.asin(math.sin(p1) * math.cos(d) + math.cos(p1) * math.sin(d) * math.cos(bearing))
    l2 = math.radians(lon0) + math.atan2(math.sin(bearing) * math.sin(d) * math.cos(p1),
                                         math.cos(d) - math.sin(p1) * math.sin(p2))
    target = (round(math.degrees(p2) * 1e7), round(math.degrees(l2) * 1e7))
    near = (dist * math.cos(bearing) - 3.0, dist * math.sin(bearing) - 4.0, -alt)

    sim = InProcessSitl("S1", start=near)
    sim.prepare([MissionItem(0, mi.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mi.MAV_CMD_NAV_WAYPOINT,
                             param4=math.nan, x=target[0], y=target[1], z=alt)])
    sim.start()
    sup = sim.ap.supervisor
    assert sim.run(15.0, until=lambda: sup.mission_done), (sup.mode, sim.plant.position)
    sim.run(3.0)                                    # held there; the 2 Hz GLOBAL_POSITION_INT follows
    assert sim.reached() == [0] and math.dist(sim.plant.position, near) > 4.9
    gps = []
    while not gps:                                  # the plant's next HIL_GPS (10 Hz), of the truth
        gps = [f.msg for f in FrameParser().feed(sim.sample()) if f.msgid == MSG_ID_HIL_GPS]
        sim.step()
    gpi, raw = sim.of_type("GLOBAL_POSITION_INT")[-1], sim.of_type("GPS_RAW_INT")[-1]
    for name, m in (("HIL_GPS", gps[0]), ("GLOBAL_POSITION_INT", gpi), ("GPS_RAW_INT", raw)):
        assert abs(m.lat - target[0]) <= 1 and abs(m.lon - target[1]) <= 1, (name, m.lat, m.lon, target)
    assert gpi.relative_alt == pytest.approx(alt * 1000, abs=1)
    assert gpi.alt == pytest.approx((alt0 + alt) * 1000, abs=1)
    home = sim.of_type("HOME_POSITION")[-1]
    assert (home.latitude, home.longitude) == (round(lat0 * 1e7), round(lon0 * 1e7))
