"""The in-process closed loop: the autopilot's controller and the plant's dynamics wired directly.

The very classes the two-process SITL runs (FlightController, Mission, Plant), stepped together at
the control rate with a zero-order hold of the rotor commands, as lockstep SITL does. Optionally
`actuation_delay` whole steps of extra latency (the paper's published runs had one).

Physical faults of the scenario's timeline (rotors, wrenches, wind, payload: quav_sitl_plant.faults)
act on the plant as in the plant process; sensor and link faults need the two-process SITL (here the
controller reads the plant's state directly).

With ``fdi=True`` (`quav-sitl offline` sets it) the vehicle's rotor failure detection runs as in the
autopilot (quav_autopilot/runtime/rotor_fdi.py, the controller's [fault_detection], at its rate) and the
summary's "rotor_failure" is its diagnosis (None: no alarm); of its actions only "continue" (the
estimator fed back) exists here, the others need the supervisor.

The plant's state is the truth here (the summary's "truth" block is therefore the estimate-based
numbers themselves, said so in it): an OutcomeMonitor (quav_config.outcomes) judges it every step
against the mission's reference, and the run ends at the first outcome that trips (lost, over-speed,
non-finite, ground impact); the summary's "outcome" says which, or "completed".
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Any, Callable, Mapping

from quav_config.outcomes import OutcomeMonitor, RunOutcome

from quav_autopilot.api import (ControllerConfig, FdiConfig, FlightController, Mission, RotorFdi, TrackingStats,
                                VehicleState, controller_config, paper_mission)
from quav_sitl_plant.dynamics import Plant
from quav_sitl_plant.faults import FaultSchedule
from quav_sitl_plant.faults.apply import PlantFaults
from quav_sitl_plant.scenario import Scenario, load_scenario
from quav_sitl_plant.vehicle import VehicleParams, load_vehicle


@dataclass
class OfflineRun:
    """Everything one offline run is made of, built from a scenario."""

    scenario: Scenario
    inertia: str
    controller_cfg: ControllerConfig
    vehicle: VehicleParams
    mission: Mission
    actuation_delay: int = 0
    seed: int = 0                  # of the faults' random streams (gusts)


def build_run(scenario: str | Scenario = "S1", inertia: str = "as-simulated",
              controller_overrides: Mapping[str, Any] | None = None, actuation_delay: int = 0,
              mission: Mission | None = None) -> OfflineRun:
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    if sc.start != "paper":
        raise ValueError(f"scenario {sc.name!r} starts on the ground: the offline loop flies paper starts only "
                         "(the two-process SITL flies take-off and landing)")
    overrides = {"model.inertia": inertia, **sc.autopilot, **dict(controller_overrides or {})}
    cfg = controller_config(overrides=overrides)
    vehicle = load_vehicle(inertia=inertia, overrides=sc.vehicle_overrides())
    return OfflineRun(sc, inertia, cfg, vehicle, mission or paper_mission(), actuation_delay)


StepHook = Callable[[float, VehicleState, Any, FlightController, Plant], None]


def fly(run: OfflineRun, duration: float | None = None, on_step: StepHook | None = None, fdi: bool = False) -> dict:
    """Fly the run's mission; returns the summary (see quav_autopilot.telemetry.tracking_stats)."""
    cfg, mission = run.controller_cfg, run.mission
    dt = cfg.dt
    ctrl = FlightController(cfg)
    plant = Plant(run.vehicle, dt, position=mission.start,
                  quaternion=_yaw_quaternion(mission.start_yaw), wrench=run.scenario.wrench)
    stats = TrackingStats()
    steps = int(round((mission.duration if duration is None else duration) / dt))
    to_omega = plant.rotors.omegas_from_commands   # the wire map u -> omega, as the plant process does
    delay = deque([(0.0, 0.0, 0.0, 0.0)] * run.actuation_delay) if run.actuation_delay else None
    hover = (run.vehicle.mass * run.vehicle.g / (4.0 * run.vehicle.c_t)) ** 0.5
    if delay is not None:
        delay = deque([(hover, hover, hover, hover)] * run.actuation_delay)
    outer, inner = ctrl.outer, ctrl.inner
    monitor = OutcomeMonitor(run.scenario.outcome, run.vehicle.omega_max)
    judge, judge_cmd = monitor.step, monitor.command
    physical = [f for f in run.scenario.faults if f.group in ("rotor", "wrench")]
    faults = PlantFaults(FaultSchedule(physical, seed=run.seed, dt=plant.dt), run.vehicle) if physical else None
    fdi_cfg = FdiConfig.of(cfg.raw["fault_detection"]) if fdi else None
    detector = RotorFdi(fdi_cfg, cfg.c_t, cfg.c_q, cfg.arm) if fdi_cfg is not None and fdi_cfg.enabled else None
    found = None
    k = 0
    for k in range(steps):
        t = k * dt
        x = plant.state
        ref = mission.sample(t)
        if judge(t, x[0:3], x[6:10], x[5], plant.rotor_speeds, plant.on_ground, ref.p) is not None:
            break
        s = VehicleState(t, x[0:3], x[3:6], x[6:10], x[10:13])
        u = ctrl.step(s, ref)
        omega = to_omega(u)
        if judge_cmd(t, omega) is not None:
            break
        stats.add(t, outer.error, outer.error_rate, inner.error, ctrl.thrust, ctrl.omega_cmd)
        if on_step is not None:
            on_step(t, s, ref, ctrl, plant)
        if detector is not None and found is None:
            found = detector.step(t, ctrl)
            if found is not None and fdi_cfg.action == 1:
                ctrl.feedback = True
        if delay is not None:
            delay.append(omega)
            omega = delay.popleft()
        if faults is not None:
            faults.before_step(plant)
        plant.step(omega)
    else:
        k = steps
    outcome = monitor.outcome or monitor.trip(RunOutcome.COMPLETED, k * dt, f"completed: {k * dt:g} s flown")
    est = ctrl.estimator
    stats.set_final(est.f_hat, est.tau_hat, est.mass_hat)
    out = {"scenario": run.scenario.name, "inertia": run.inertia, "duration_s": k * dt}
    out.update(stats.result())
    out["actuation_delay_steps"] = run.actuation_delay
    out["outcome"] = outcome.as_dict()
    out["truth"] = {"judged": True, "what": "plant truth position - the reference [m]", "source": "offline",
                    "note": "the controller reads the plant's exact state: the same numbers as peak / rms",
                    "rate_hz": round(1.0 / dt, 3), "samples": out["samples"],
                    "peak": {"pos": out["peak"]["pos"]}, "rms": {"pos": out["rms"]["pos"]}}
    if fdi:
        out["rotor_failure"] = None if found is None else {
            "rotor": found.rotor, "loss": found.loss, "t": found.t,
            "action": {0: "announce", 1: "continue", 2: "land", 3: "terminate"}[fdi_cfg.action]}
    return out


def _yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    from math import cos, sin
    return (cos(0.5 * yaw), 0.0, 0.0, sin(0.5 * yaw))


class record_to:
    """Context manager: an MCAP log of a run, full rate, in simulated time. Yields the step hook."""

    def __init__(self, path: str, run: OfflineRun):
        self.path, self.run = path, run

    def __enter__(self) -> StepHook:
        from quav_autopilot.api import ControlRecorder
        from quav_sitl_plant.truth_log import TruthRecorder
        from quav_telemetry import LogWriter

        run = self.run
        self.log = LogWriter(self.path)
        self.log.metadata("run", {"kind": "offline", "scenario": run.scenario.name, "inertia": run.inertia,
                                  "actuation_delay_steps": run.actuation_delay})
        self.log.metadata("controller", run.controller_cfg.raw)
        self.log.metadata("vehicle", run.vehicle.as_dict())
        self.log.metadata("mission", run.mission.to_dict())
        ctl, truth = ControlRecorder(self.log), TruthRecorder(self.log)

        truth_add, ref_add = truth.positions.add, ctl.reference.add

        def hook(t, s, ref, ctrl, plant):
            ctl.record(t, s, ref, ctrl)
            truth.record(plant)
            x, r = plant.position, ref.p
            truth_add(t, x[0], x[1], x[2])
            ref_add(t, r[0], r[1], r[2])
        return hook

    def __exit__(self, *exc) -> None:
        self.log.close()
