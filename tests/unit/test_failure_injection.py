"""MAV_CMD_INJECT_FAILURE without sockets: the HIL-link messages (against pymavlink), the vehicle's state
machine (quav_autopilot/runtime/failure_injection.py), the plant's side (quav_sitl_plant/hil.py with
faults/mavlink_commands.py), and the two wired together in one process: GCS -> vehicle -> plant -> GCS."""
from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

import pytest
from pymavlink.dialects.v20 import common as m

from quav_autopilot.app import Autopilot
from quav_autopilot.config import autopilot_config
from quav_autopilot.control.config import controller_config
from quav_autopilot.link.gcs import GcsLink
from quav_autopilot.runtime.failure_injection import (ANSWERED, DISABLED_TEXT, IDLE, QUEUED, SENT,
                                                      FailureInjection)
from quav_sitl_plant.dynamics import Plant
from quav_sitl_plant.hil import HilLink
from quav_sitl_plant.vehicle import load_vehicle
from quav_wire import Encoder, FrameParser
from quav_wire import hil_commands as hc

INJECT = m.MAV_CMD_INJECT_FAILURE
MOTOR, GYRO, GPS, BATTERY = (m.FAILURE_UNIT_SYSTEM_MOTOR, m.FAILURE_UNIT_SENSOR_GYRO, m.FAILURE_UNIT_SENSOR_GPS,
                             m.FAILURE_UNIT_SYSTEM_BATTERY)
OK, OFF, WRONG, INTERMITTENT = m.FAILURE_TYPE_OK, m.FAILURE_TYPE_OFF, m.FAILURE_TYPE_WRONG, m.FAILURE_TYPE_INTERMITTENT
ACCEPTED, DENIED, UNSUPPORTED, FAILED, IN_PROGRESS, TEMP = 0, 2, 3, 4, 5, 1
AP = Encoder(1, 1)          # the autopilot's frames, as the plant receives them


def pym():
    mav = m.MAVLink(None, srcSystem=1, srcComponent=1)
    mav.robust_parsing = False
    return mav


def decode(data: bytes) -> list:
    mav = m.MAVLink(None)
    mav.robust_parsing = False
    return mav.parse_buffer(data) or []


# ---- the HIL-link messages ------------------------------------------------------------------------

def test_command_long_ack_and_statustext_pack_as_pymavlink_packs_them():
    mav = pym()
    frame = Encoder(1, 1).frame(76, hc.pack_command_long(INJECT, (101, 1, 2), 1, 200, 7), 152)
    assert frame == m.MAVLink_command_long_message(1, 200, INJECT, 7, 101, 1, 2, 0, 0, 0, 0).pack(mav)
    ack = Encoder(1, 1).frame(77, hc.pack_command_ack(INJECT, DENIED, 1, 1, 7), 143)
    assert ack == m.MAVLink_command_ack_message(INJECT, DENIED, 0, 7, 1, 1).pack(pym())
    back = hc.unpack_command_ack(ack[10:-2])
    assert (back.command, back.result, back.result_param2) == (INJECT, DENIED, 7)
    cl = hc.unpack_command_long(frame[10:-2])
    assert cl.command == INJECT and cl.params[:3] == (101.0, 1.0, 2.0) and cl.confirmation == 7
    # a long reason goes as MAVLink 2 chunks, in order, the last one shorter (its NUL)
    text = "x" * 60 + "y" * 45
    chunks = hc.pack_statustext(4, text)
    msgs = decode(b"".join(Encoder(1, 200).frame(253, c, 83) for c in chunks))
    assert [t.chunk_seq for t in msgs] == [0, 1, 2] and len({t.id for t in msgs}) == 1
    assert "".join(hc.unpack_statustext(c)[1] for c in chunks) == text
    assert hc.pack_statustext(6, "short")[0][:6] == b"\x06short"


# ---- the vehicle's state machine ------------------------------------------------------------------

class Said(list):
    def __call__(self, text, severity):
        self.append((text, severity))


def machine(enabled=True, **kw):
    said = Said()
    fi = FailureInjection(lambda: enabled, said, plant=(1, 200), **kw)
    return fi, said


def plant_answer(fi, result, text="", seq=None, now=0.0):
    for p in (hc.pack_statustext(4, text) if text else []):
        fi.from_plant(hc.MSG_ID_STATUSTEXT, p, now)
    fi.from_plant(hc.MSG_ID_COMMAND_ACK, hc.pack_command_ack(INJECT, result, 1, 1, fi._seq if seq is None else seq), now)


def test_disabled_is_denied_naming_sys_failure_en_and_nothing_goes_to_the_plant():
    fi, said = machine(enabled=False)
    assert fi.request((MOTOR, OFF, 1, 0, 0, 0, 0), 1.0) == (DENIED, DISABLED_TEXT)
    assert "SYS_FAILURE_EN" in DISABLED_TEXT and fi.outbox == [] and fi.state == IDLE
    assert fi.take_events()[0]["stage"] == "refused"


def test_forwarded_to_the_plant_then_answered_with_its_verdict():
    fi, said = machine()
    assert fi.request((MOTOR, OFF, 2, 0, 0, 0, 0), 1.0) == (IN_PROGRESS, "")
    assert fi.state == QUEUED and len(fi.outbox) == 1
    cl = hc.unpack_command_long(fi.outbox[0])
    assert (cl.command, cl.params[:3], cl.target_system, cl.target_component) == (INJECT, (MOTOR, OFF, 2), 1, 200)
    assert fi.poll(1.1) == (None, 0)                      # still waiting
    fi.sent(1.001)
    assert fi.state == SENT and fi.outbox == []
    plant_answer(fi, ACCEPTED, now=1.002)
    assert fi.state == ANSWERED and fi.poll(1.004) == (ACCEPTED, 100) and fi.state == IDLE
    assert said == [] and [e["stage"] for e in fi.take_events()] == ["requested", "forwarded", "answered"]
    # a refusal: the plant's reason reaches the ground stations (before the final ACK)
    fi.request((MOTOR, OFF, 7, 0, 0, 0, 0), 2.0)
    fi.sent(2.001)
    plant_answer(fi, DENIED, "param3: the vehicle has motors 1-4 (0: all), not 7")
    assert fi.poll(2.004) == (DENIED, 100)
    assert "motors 1-4" in said[-1][0] and "not 7" in said[-1][0]


def test_no_answer_within_the_timeout_of_vehicle_time_fails_saying_so():
    fi, said = machine(timeout_s=0.5)
    fi.request((GYRO, OFF, 0, 0, 0, 0, 0), 10.0)
    fi.sent(10.001)
    assert fi.poll(10.499) == (None, 0)
    assert fi.poll(10.5) == (FAILED, 0) and fi.state == IDLE
    assert "plant did not answer in 0.5 s" in said[-1][0]
    plant_answer(fi, ACCEPTED)                            # too late: not taken for anything
    assert fi.counts["stray_answers"] == 1 and fi.state == IDLE


def test_one_at_a_time_bad_parameters_and_answers_to_another_request():
    fi, _ = machine()
    assert fi.request((GYRO, OFF, float("nan"), 0, 0, 0, 0), 0.0)[0] == DENIED
    assert fi.request((GYRO, 1.5, 0, 0, 0, 0, 0), 0.0)[1].startswith("INJECT_FAILURE: param2")
    assert fi.outbox == [] and fi.state == IDLE
    fi.request((GYRO, OFF, 0, 0, 0, 0, 0), 0.0)
    assert fi.request((GPS, OFF, 0, 0, 0, 0, 0), 0.0)[0] == TEMP
    fi.sent(0.001)
    plant_answer(fi, ACCEPTED, seq=fi._seq + 1)           # the answer to some other request
    assert fi.state == SENT and fi.counts["stray_answers"] == 1
    plant_answer(fi, ACCEPTED)
    assert fi.poll(0.002) == (ACCEPTED, 100)


# ---- the plant's side -----------------------------------------------------------------------------

HOVER = 0.5


def plant_link():
    plant = Plant(load_vehicle(), 0.001, position=(0.0, 0.0, -2.0))
    return plant, HilLink(plant)


def reply(t_us: int, *commands, u=HOVER) -> bytes:
    out = AP.hil_actuator_controls(t_us, (u,) * 4, 128, 1)
    for unit, type_, inst, *rest in commands:
        target = rest[0] if rest else (1, 200)
        out += AP.frame(76, hc.pack_command_long(INJECT, (unit, type_, inst), *target, 3), 152)
    return out


def step(link, *commands, **kw) -> bytes:
    """The plant's lockstep step: the reply to the current sample (with commands), advance, next sample."""
    t = link.time_us
    assert link.feed(reply(t, *commands, **kw), None, t)
    link.advance()
    return link.sample()


def answers(data: bytes) -> tuple[list, list]:
    msgs = decode(data)
    return ([(a.command, a.result, a.result_param2) for a in msgs if a.get_type() == "COMMAND_ACK"],
            [t.text for t in msgs if t.get_type() == "STATUSTEXT"])


def test_a_motor_command_acts_from_the_step_it_arrived_at_and_ok_clears_it():
    plant, link = plant_link()
    for _ in range(3):
        step(link)
    t0 = plant.t
    data = step(link, (MOTOR, OFF, 2))
    sch = link.faults.schedule
    assert set(sch.active) == {"mavlink.motor.2"} and sch.active["mavlink.motor.2"].t_on == pytest.approx(t0)
    assert plant.rotor_faults_active                                          # on the step from t0 on
    for _ in range(50):
        step(link)
    assert plant.rotor_speeds[1] < 0.2 * plant.rotor_speeds[0]
    assert answers(data) == ([(INJECT, ACCEPTED, 3)], [])                      # in the very next sample
    assert [e["event"] for e in link.fault_events] == ["injected"] and link.fault_events[0]["t"] == pytest.approx(t0)
    rec = link.command_events[-1]
    assert rec["unit"] == "SYSTEM_MOTOR" and rec["type"] == "OFF" and rec["injected"] == ["mavlink.motor.2"]
    # another type on the same unit replaces it; OK clears it, from the step it arrives at
    step(link, (MOTOR, WRONG, 2))
    assert sch.active["mavlink.motor.2"].fault.kind == "rotor_loss"
    data = step(link, (MOTOR, OK, 2))
    assert sch.active == {} and answers(data)[0] == [(INJECT, ACCEPTED, 3)]
    assert not plant.rotor_faults_active
    assert [e["event"] for e in link.fault_events] == ["injected", "cleared", "injected", "cleared"]


def test_a_sensor_command_changes_the_next_samples():
    plant, link = plant_link()
    step(link)
    before = [x.get_type() for x in decode(link.sample())]
    data = step(link, (GPS, OFF, 0))
    assert answers(data)[0] == [(INJECT, ACCEPTED, 3)]
    sent = [x.get_type() for x in decode(b"".join(step(link) for _ in range(200)))]
    assert "HIL_GPS" not in sent and "HIL_SENSOR" in sent and "HIL_SENSOR" in before


@pytest.mark.parametrize("command,result,words", [
    ((MOTOR, OFF, 7), DENIED, "motors 1-4 (0: all), not 7"),
    ((57, OFF, 0), DENIED, "unknown failure unit 57"),
    ((GYRO, 99, 0), DENIED, "unknown failure type 99"),
    ((BATTERY, OFF, 0), UNSUPPORTED, "SYSTEM_BATTERY is not simulated"),
    ((GYRO, INTERMITTENT, 0), UNSUPPORTED, "INTERMITTENT of gyro"),
    ((GYRO, OFF, 2), DENIED, "one gyro"),
])
def test_what_cannot_be_done_is_refused_naming_it_and_the_flight_is_unaffected(command, result, words):
    plant, link = plant_link()
    twin_plant, twin = plant_link()
    samples = []
    for k in range(30):
        samples.append(step(link, command) if k == 10 else step(link))
        step(twin)
    acks, texts = answers(samples[10])
    assert acks == [(INJECT, result, 3)] and any(words in t for t in texts), (acks, texts)
    assert link.faults.schedule.active == {} and link.faults.schedule.pending == [] and link.fault_events == []
    assert link.command_events[0]["result"] in ("DENIED", "UNSUPPORTED") and words in link.command_events[0]["reason"]
    assert plant.state == twin_plant.state                                 # nothing applied: the same flight


def test_commands_not_for_this_plant_or_not_inject_failure():
    plant, link = plant_link()
    step(link, (MOTOR, OFF, 1, (9, 200)))                                 # another system
    step(link, (MOTOR, OFF, 1, (1, 1)))                                   # another component
    assert link.faults is None and link.counts()["dropped"]["ignored_msgid"] == 2
    t = link.time_us
    other = AP.frame(76, hc.pack_command_long(400, (1.0,), 1, 200), 152)  # ARM: not the plant's
    link.feed(AP.hil_actuator_controls(t, (HOVER,) * 4, 128, 1) + other, None, t)
    link.advance()
    acks, texts = answers(link.sample())
    assert acks == [(400, UNSUPPORTED, 0)] and "INJECT_FAILURE (420) only" in texts[0]
    bad = bytearray(AP.frame(76, hc.pack_command_long(INJECT, (MOTOR, OFF, 1), 1, 200), 152))
    bad[-1] ^= 0xFF                                                       # a bad CRC is never read
    t = link.time_us
    link.feed(AP.hil_actuator_controls(t, (HOVER,) * 4, 128, 1) + bytes(bad), None, t)
    assert link.faults.schedule.active == {} and link.counts()["dropped"]["bad_crc"] == 1


# ---- GCS -> vehicle -> plant -> GCS, in one process -----------------------------------------------

class Loop:
    """The autopilot app and the plant's HilLink in lockstep, datagrams handed over by calls; a GCS
    (pymavlink, sysid 255) on ap.gcs, served every 4 ms of vehicle time as the runner does."""

    def __init__(self, enabled: bool, lockstep: bool = True):
        self.lockstep = lockstep
        self.ap = Autopilot(autopilot_config(overrides={"failure_injection.enabled": enabled,
                                                        "hil.lockstep": lockstep}), controller_config())
        self.ap.attach_gcs(GcsLink(self.ap.vehicle, params=self.ap.param_service))
        self.plant = Plant(load_vehicle(), 0.001, position=(0.0, 0.0, -2.0), held=True)
        self.hil = HilLink(self.plant)
        self.gcs = m.MAVLink(None, srcSystem=255, srcComponent=190)
        self.to_gcs: list = []
        self.hil_frames: list = []
        self.parser = FrameParser(extra_messages=hc.EXTRA_MESSAGES)

    def run(self, steps: int, command=None) -> None:
        for _ in range(steps):
            t = self.hil.time_us
            if self.lockstep:
                reply = self.ap.on_hil(self.hil.sample())
                now = self.ap.clock.now
            else:                       # free-running: the runner's clock (here: the plant's, no lag)
                self.ap.on_hil(self.hil.sample(), t)
                now = t * 1e-6
                self.ap.control_tick(now)
                reply = self.ap.actuator_message(t)
            self.hil_frames += [f.msgid for f in self.parser.feed(reply)]
            self.hil.feed(reply, None, t if self.lockstep else None)
            self.hil.advance()
            if t % 4000 == 0:
                if command is not None:
                    self.handled_at = now
                    self.to_gcs += self.ap.gcs.handle(command, now)
                    command = None
                self.to_gcs += self.ap.gcs.tick(now)

    def acks(self) -> list:
        return [(a.command, a.result) for a in self.to_gcs if a.get_type() == "COMMAND_ACK"]

    def texts(self) -> list:
        return [t.text for t in self.to_gcs if t.get_type() == "STATUSTEXT"]


def inject(unit, type_, instance):
    return m.MAVLink_command_long_message(1, 1, INJECT, 0, unit, type_, instance, 0, 0, 0, 0)


def test_with_sys_failure_en_0_the_vehicle_denies_and_nothing_reaches_the_plant():
    lp = Loop(enabled=False)
    lp.run(20, inject(MOTOR, OFF, 1))
    lp.run(600)
    assert lp.acks() == [(INJECT, DENIED)]
    assert any("SYS_FAILURE_EN" in t for t in lp.texts())
    assert 76 not in lp.hil_frames and lp.hil.faults is None              # never forwarded


def test_the_gcs_gets_the_plants_verdict_and_the_fault_acts_a_step_after_the_vehicle_took_it():
    lp = Loop(enabled=True)
    lp.run(3)
    lp.run(10, inject(MOTOR, OFF, 1))           # handled on the GCS side's next 4 ms boundary
    lp.run(10)
    assert lp.acks() == [(INJECT, IN_PROGRESS), (INJECT, ACCEPTED)]
    sch = lp.hil.faults.schedule
    assert list(sch.active) == ["mavlink.motor.1"]
    # with the next actuator reply to the plant, which applies it from the step that begins then
    assert lp.handled_at == pytest.approx(0.004) and lp.hil_frames.count(76) == 1
    assert sch.active["mavlink.motor.1"].t_on == pytest.approx(lp.handled_at + 0.001)
    lp.run(10, inject(MOTOR, OFF, 7))
    lp.run(10)
    assert lp.acks()[-2:] == [(INJECT, IN_PROGRESS), (INJECT, DENIED)]
    assert any("not 7" in t for t in lp.texts()) and list(sch.active) == ["mavlink.motor.1"]
    events = lp.ap.failure.take_events()
    assert [e["stage"] for e in events] == ["requested", "forwarded", "answered"] * 2
    # forwarded with the next reply (1 ms), answered in the plant's sample after that one (2 ms)
    assert events[1]["t"] - events[0]["t"] == pytest.approx(0.001)
    assert events[2]["t"] - events[0]["t"] == pytest.approx(0.002)


def test_free_running_the_same_exchange_works_on_the_runners_clock():
    lp = Loop(enabled=True, lockstep=False)
    lp.run(3)
    lp.run(10, inject(GPS, WRONG, 0))
    lp.run(10, inject(GPS, OK, 0))
    lp.run(10)
    assert lp.acks() == [(INJECT, IN_PROGRESS), (INJECT, ACCEPTED)] * 2
    events = [e["event"] for e in lp.hil.fault_events]
    assert events == ["injected", "cleared"] and lp.hil.faults.schedule.active == {}
    stages = lp.ap.failure.take_events()
    assert [e["stage"] for e in stages] == ["requested", "forwarded", "answered"] * 2
    assert stages[1]["t"] - stages[0]["t"] == pytest.approx(0.001)      # one control period later
