"""Rotor failure detection wired into the vehicle (quav_autopilot/runtime/rotor_fdi.py, app.py): the detector
at its own rate on a fake estimator feed, the announcement, and each FD_ROTOR_ACT action."""
import math
from types import SimpleNamespace

import pytest

from quav_autopilot.app import Autopilot
from quav_autopilot.config import autopilot_config
from quav_autopilot.control.config import controller_config
from quav_autopilot.estimation.state import VehicleState
from quav_autopilot.runtime.rotor_fdi import FdiConfig, RotorFdi
from quav_autopilot.runtime.supervisor import Mode

CFG = controller_config()
HOVER_W = math.sqrt(CFG.mass * CFG.g / 4 / CFG.c_t)


def missing_wrench(rotor: int, loss: float):
    """The external wrench (level attitude: world = body, Euler torque = body torque) of a rotor (1..4,
    mixer.py's "+" layout) that delivers `loss` less of its thrust and drag torque at hover."""
    d = [0.0] * 4
    d[rotor - 1] = loss * CFG.c_t * HOVER_W ** 2            # thrust withheld [N]
    a, b, c, e = d
    k = CFG.c_q / CFG.c_t
    return (0.0, 0.0, a + b + c + e), (-CFG.arm * (e - b), -CFG.arm * (a - c), -k * (-a + b - c + e))


class Log:
    def __init__(self):
        self.events = []

    def event(self, topic, t, rec):
        self.events.append((topic, t, rec))


def flying_autopilot(**ctrl_overrides):
    """An Autopilot holding in the air at 2 m (armed, state fresh), its log captured."""
    ap = Autopilot(autopilot_config(), controller_config(overrides=ctrl_overrides))
    ap.log = Log()
    s = VehicleState(1.0, (0.0, 0.0, -2.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    ap.state = s
    ap.supervisor.observe(s)
    assert ap.supervisor.arm(1.0, s)[0] == 0
    ap.supervisor.observe(s)
    ap.vehicle.take_events()
    return ap


class FakeController:
    """What the detector reads of the flight controller: f_hat, tau_hat, eta, omega_cmd (and feedback)."""

    def __init__(self):
        self.estimator = SimpleNamespace(f_hat=(0.0, 0.0, 0.0), tau_hat=(0.0, 0.0, 0.0))
        self.eta = (0.0, 0.0, 0.0)
        self.omega_cmd = (HOVER_W,) * 4
        self.feedback = False

    def retune(self, cfg):                  # EST_FEEDBACK is a live parameter
        self.feedback = cfg.estimator_feedback

    def fail(self, rotor, loss):
        self.estimator.f_hat, self.estimator.tau_hat = missing_wrench(rotor, loss)


def test_the_detector_runs_at_its_rate_and_names_the_rotor_after_its_persistence():
    fdi = RotorFdi(FdiConfig(rate_hz=100.0), CFG.c_t, CFG.c_q, CFG.arm)
    c = FakeController()
    for k in range(1000):                               # 1 s of 1 kHz steps, healthy
        assert fdi.step(k * 1e-3, c) is None
    assert fdi.updates == 100
    c.fail(3, 0.6)
    onset = 1.0
    got = [(k, fdi.step(onset + k * 1e-3, c)) for k in range(100)]
    named = [(k, d) for k, d in got if d is not None]
    assert len(named) == 1 and named[0][1].rotor == 3 and named[0][1].loss == pytest.approx(0.6)
    # fitted from the first update at or after the onset, 20 ms of persistence: at most 10 ms more at 100 Hz
    assert 20 <= named[0][0] <= 30
    assert RotorFdi.announcement(named[0][1]) == "rotor 3 failure: loss 60 %"
    fdi.restart()                                       # the controller restarted: the diagnosis stays
    assert fdi.diagnosis.rotor == 3 and fdi.step(2.0, c) is None


def feed(ap, c, t0, n, dt=1e-3):
    ap.controller = c
    ap.running_control = True
    for k in range(n):
        ap._new_sample = True
        ap.after_step(t0 + k * dt)


def rotor_events(ap):
    return [r for _, _, r in ap.log.events if r["kind"] == "rotor_failure"]


@pytest.mark.parametrize("action", [0, 1, 2, 3])
def test_a_rotor_failure_is_announced_and_answered_as_fd_rotor_act_says(action):
    ap = flying_autopilot(**{"fault_detection.action": action})
    c = FakeController()
    feed(ap, c, 1.0, 500)                               # healthy: nothing
    assert rotor_events(ap) == [] and ap.supervisor.mode == Mode.HOLD
    c.fail(2, 0.5)
    feed(ap, c, 1.5, 100)
    (ev,) = rotor_events(ap)
    assert ev["rotor"] == 2 and ev["loss"] == pytest.approx(0.5) and 1.52 <= ev["t_detected"] <= 1.53
    texts = [e.value for e in ap.vehicle.take_events() if e.kind == "text"]
    assert texts[0] == "rotor 2 failure: loss 50 %"
    sup = ap.supervisor
    if action == 0:
        assert ev["action"] is None and sup.mode == Mode.HOLD and sup.armed and ap.params.values["EST_FEEDBACK"] == 0
    elif action == 1:
        assert ev["action"] == "continue" and ev["taken"] == "estimator fed back" and sup.mode == Mode.HOLD
        assert ap.params.values["EST_FEEDBACK"] == 1 and ap.controller.feedback
    elif action == 2:
        assert ev["action"] == "land" and sup.mode == Mode.LAND and sup.armed
    else:
        assert ev["action"] == "terminate" and not sup.armed and "rotor failure: flight termination, motors off" in texts
    feed(ap, c, 1.6, 100)
    assert len(rotor_events(ap)) == 1                   # latched: announced once
    assert ap.stats_dict()["rotor_failure"]["rotor"] == 2


def test_the_detector_is_off_with_fd_rotor_en_0_and_sees_nothing_on_the_ground():
    ap = flying_autopilot()
    assert ap.param_service.set_local({"FD_ROTOR_EN": 0}, 1.0) is None and ap.fdi is None
    c = FakeController()
    c.fail(1, 0.8)
    feed(ap, c, 1.0, 100)
    assert rotor_events(ap) == []
    ap = flying_autopilot()
    ap.supervisor.disarm(1.0, force=True)
    feed(ap, c, 1.0, 100)
    assert rotor_events(ap) == [] and ap.fdi.updates == 0
    assert math.isfinite(ap.fdi.cfg.rate_hz)
