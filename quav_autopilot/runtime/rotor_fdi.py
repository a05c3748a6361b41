"""Rotor failure detection in the vehicle: estimation/rotor_fault.py run on the flight controller's f_hat,
tau_hat, attitude and rotor commands, at its own rate of vehicle time; pure, no I/O.

The detector costs about 35 us per update in Python, so it does not run every control step: at
``rate_hz`` (100 Hz by default) after the actuator reply has gone out (app.py's after_step). Its
diagnosis must hold for persist_s (20 ms), so the rate adds at most one period to the detection time
(benchmarks/rotor_fdi_matrix.py measures it). A diagnosis is latched for the run: announced once
("rotor N failure: loss X %") and answered by ``action`` (FD_ROTOR_ACT; beyond PX4, whose failure
detector has no rotor isolation):

    0  announce only (the controller.toml default: the paper profile)
    1  continue: the estimator's wrench is fed back (EST_FEEDBACK = 1) so the ISMC loops compensate the
       lost thrust and torque, and the mission goes on (the default and robust profiles)
    2  land where the vehicle is
    3  terminate: motors off (the geofence's termination path)
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

from ..estimation.rotor_fault import RotorDiagnosis, RotorFaultDetector

ACTIONS = {0: None, 1: "continue", 2: "land", 3: "terminate"}


@dataclass(frozen=True)
class FdiConfig:
    enabled: bool = True           # FD_ROTOR_EN
    action: int = 0                # FD_ROTOR_ACT
    rate_hz: float = 100.0         # updates per second of vehicle time

    @classmethod
    def of(cls, section: Mapping) -> FdiConfig:
        """From the controller's [fault_detection] section."""
        return cls(bool(section["enabled"]), int(section["action"]), float(section["rate_hz"]))


class RotorFdi:
    """`step(t, controller)` at every step it may run: the RotorDiagnosis the step it is made, else None."""

    def __init__(self, cfg: FdiConfig, c_t: float, c_q: float, arm: float):
        self.cfg = cfg
        self.detector = RotorFaultDetector(c_t, c_q, arm)
        self._period = 1.0 / cfg.rate_hz
        self.due = float("-inf")        # vehicle time of the next update (the owner may check it first)
        self.updates = 0

    @property
    def diagnosis(self) -> RotorDiagnosis | None:
        return self.detector.diagnosis

    def step(self, t: float, controller) -> RotorDiagnosis | None:
        if t < self.due - 1e-9:
            return None
        if self.detector.diagnosis is not None:      # latched: nothing more to do this run
            self.due = float("inf")
            return None
        self.due = t + self._period if t >= self.due + self._period else self.due + self._period
        self.updates += 1
        est = controller.estimator
        return self.detector.update(t, est.f_hat, est.tau_hat, controller.eta, controller.omega_cmd)

    def restart(self) -> None:
        """The controller restarted (its estimator starts from zero): the persistence starts again; a
        diagnosis already made stays."""
        d = self.detector.diagnosis
        self.detector.reset()
        self.detector.diagnosis = d
        self.due = float("-inf")

    @staticmethod
    def announcement(d: RotorDiagnosis) -> str:
        return f"rotor {d.rotor} failure: loss {100.0 * d.loss:.0f} %"
