"""Rotor failure detection and isolation from the wrench residual (quav_autopilot/estimation/rotor_fault.py),
on residuals built from first principles: the wrench a weakened rotor fails to deliver."""
import itertools
import math
import random

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from quav_autopilot.control.config import controller_config
from quav_autopilot.estimation.rotor_fault import RotorFaultConfig, RotorFaultDetector, body_residual
from quav_sitl_plant.wrench import body_torque_from_euler_torque, euler_rate_matrix

CFG = controller_config()
HOVER_W = math.sqrt(CFG.mass * CFG.g / 4 / CFG.c_t)


def missing_wrench(rotor: int, loss: float, w=(HOVER_W,) * 4):
    """Body force and torque that rotor (1..4) no longer delivers, as an *external* wrench (mixer.py's
    layout: 1 +x, 2 +y, 3 -x, 4 -y; tau_x = l cT (w4^2 - w2^2), tau_y = l cT (w1^2 - w3^2),
    tau_z = cQ (-w1^2 + w2^2 - w3^2 + w4^2); thrust along -z)."""
    w2 = [0.0] * 4
    w2[rotor - 1] = loss * w[rotor - 1] ** 2
    a, b, c, d = w2
    lct = CFG.arm * CFG.c_t
    delivered_less = (CFG.c_t * (a + b + c + d), (lct * (d - b), lct * (a - c), CFG.c_q * (-a + b - c + d)))
    thrust, tau = delivered_less
    return (0.0, 0.0, thrust), tuple(-x for x in tau)


def as_estimates(f_b, tau_b, eta):
    """What the estimator reports for a body wrench: world force and generalised Euler torque."""
    R = Rotation.from_euler("ZYX", [eta[2], eta[1], eta[0]]).as_matrix()
    f_w = tuple(R @ np.array(f_b))
    Q = np.array(euler_rate_matrix(eta[0], eta[1]))
    tau_e = tuple(Q.T @ np.array(tau_b))
    return f_w, tau_e


ATTITUDES = [(0.0, 0.0, 0.0), (0.2, -0.15, 1.0), (-0.3, 0.25, -2.5)]


@pytest.mark.parametrize("eta", ATTITUDES)
def test_the_body_residual_undoes_the_estimators_frames(eta):
    f_b, tau_b = (0.3, -0.2, 1.1), (0.05, -0.02, 0.01)
    f_w, tau_e = as_estimates(f_b, tau_b, eta)
    got_f, got_tau = body_residual(f_w, tau_e, eta)
    assert got_f == pytest.approx(f_b, abs=1e-12) and got_tau == pytest.approx(tau_b, abs=1e-12)
    assert got_tau == pytest.approx(body_torque_from_euler_torque(tau_e, eta[0], eta[1]), abs=1e-12)


@pytest.mark.parametrize("rotor,loss,eta", list(itertools.product([1, 2, 3, 4], [0.3, 0.5, 0.8, 1.0], ATTITUDES)))
def test_each_rotors_loss_names_that_rotor_with_its_loss(rotor, loss, eta):
    det = RotorFaultDetector(CFG.c_t, CFG.c_q, CFG.arm)
    f_w, tau_e = as_estimates(*missing_wrench(rotor, loss), eta)
    fits = det.fit(*body_residual(f_w, tau_e, eta), (HOVER_W,) * 4)
    assert fits[rotor - 1][1] == pytest.approx(loss, rel=1e-9) and fits[rotor - 1][2] < 1e-9
    assert all(fits[i][2] > 0.5 for i in range(4) if i != rotor - 1)
    out = [det.update(k * 0.002, f_w, tau_e, eta, (HOVER_W,) * 4) for k in range(12)]
    named = [d for d in out if d is not None]
    assert len(named) == 1 and named[0].rotor == rotor and named[0].loss == pytest.approx(loss)
    assert named[0].t == pytest.approx(0.02)        # persist_s after the first step that fitted


@pytest.mark.parametrize("name,f_w,tau_e", [
    ("S4/S5 disturbance", (0.0, 0.0, 2.0), (0.05, 0.05, 0.05)),
    ("a payload (vertical force only)", (0.0, 0.0, 1.5), (0.0, 0.0, 0.0)),
    ("a payload dropped", (0.0, 0.0, -1.5), (0.0, 0.0, 0.0)),
    ("wind drag", (0.6, -0.4, 0.05), (0.002, -0.003, 0.0)),
    ("a pitch torque alone", (0.0, 0.0, 0.0), (0.0, 0.3, 0.0)),
])
def test_wrenches_that_are_no_rotor_loss_raise_no_alarm(name, f_w, tau_e):
    det = RotorFaultDetector(CFG.c_t, CFG.c_q, CFG.arm)
    assert all(det.update(k * 0.002, f_w, tau_e, (0.0, 0.0, 0.0), (HOVER_W,) * 4) is None for k in range(500))
    assert det.diagnosis is None


def test_noise_on_a_healthy_vehicle_raises_no_alarm_and_a_noisy_loss_is_still_named():
    rng = random.Random(2)
    det = RotorFaultDetector(CFG.c_t, CFG.c_q, CFG.arm)

    def noisy(f, tau):
        return (tuple(x + rng.gauss(0, 0.05) for x in f), tuple(x + rng.gauss(0, 0.005) for x in tau))
    for k in range(5000):
        assert det.update(k * 0.002, *noisy((0, 0, 0), (0, 0, 0)), (0, 0, 0), (HOVER_W,) * 4) is None
    f_w, tau_e = as_estimates(*missing_wrench(2, 0.5), (0, 0, 0))
    got = [det.update(10 + k * 0.002, *noisy(f_w, tau_e), (0, 0, 0), (HOVER_W,) * 4) for k in range(50)]
    named = [d for d in got if d is not None]
    assert [d.rotor for d in named] == [2] and named[0].loss == pytest.approx(0.5, abs=0.1)


def test_a_fit_that_breaks_off_restarts_the_persistence_time():
    det = RotorFaultDetector(CFG.c_t, CFG.c_q, CFG.arm, RotorFaultConfig(persist_s=0.01))
    f_w, tau_e = as_estimates(*missing_wrench(3, 0.6), (0, 0, 0))
    hover = (HOVER_W,) * 4
    assert det.update(0.000, f_w, tau_e, (0, 0, 0), hover) is None
    assert det.update(0.008, (0, 0, 0), (0, 0, 0), (0, 0, 0), hover) is None     # gone: reset
    assert det.update(0.010, f_w, tau_e, (0, 0, 0), hover) is None
    assert det.update(0.018, f_w, tau_e, (0, 0, 0), hover) is None
    assert det.update(0.020, f_w, tau_e, (0, 0, 0), hover).rotor == 3
